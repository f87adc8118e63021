"""Accuracy against training compute: the high-precision table of runs, by pairs seen.

    PYTHONPATH=python python studies/scaling_curve.py --data DATASET RUN [RUN ...] [--out DIR]

Evaluates each run's best checkpoint on DATASET's test split (as
``shadowmap evaluate`` does) and plots the fractions under 0.1 / 0.15 / 0.2
rad max joint error against the pairs its student saw in training (epochs
logged x its own training split), with the student's wall time. Not a speed
benchmark: it shows how far more data and epochs carry a model
(docs/study.md, third pass).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from shadowmap.learning.data import open_split
from shadowmap.learning.evaluate import predict, score
from shadowmap.learning.metrics import HIGH_PRECISION, below_key
from shadowmap.learning.runs import LOG_FILE, load_run, read_log

# The paper's Hard-Late high-precision table (docs/reference.md section 7): the accuracy goal.
PAPER_HARD_LATE = {0.1: 24.63, 0.15: 50.11, 0.2: 72.04}


def pairs_seen(run_dir: Path, data: str) -> tuple[int, int, float]:
    """(training pairs, pairs seen, student seconds) of a run, from its config and log."""
    log = read_log(run_dir / LOG_FILE)
    if not log:
        raise ValueError(f"{run_dir}: no epochs in {LOG_FILE}")
    n = len(open_split(data, "train", train=False))
    return n, n * len(log), float(log[-1]["elapsed_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", required=True, help="dataset whose test split scores every run")
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("scaling"))
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    test = open_split(args.data, "test", train=False)
    rows = []
    for path in args.runs:
        run = load_run(path)
        s = score(predict(run, test), None)
        n, seen, secs = pairs_seen(path, str(run.config["data"]))
        rows.append((run.name, n, seen, secs, s))
    rows.sort(key=lambda r: r[2])
    args.out.mkdir(parents=True, exist_ok=True)
    lines = [
        "| run | training pairs | pairs seen | student time | "
        + " | ".join(f"< {t:g} rad" for t in HIGH_PRECISION)
        + " | mean abs err (rad) |",
        "|---|---|---|---|" + "---|" * len(HIGH_PRECISION) + "---|",
    ]
    for name, n, seen, secs, s in rows:
        fracs = " | ".join(f"{100 * s[below_key(t)]:.2f} %" for t in HIGH_PRECISION)
        lines.append(
            f"| {name} | {n:,} | {seen:,} | {secs / 60:.1f} min | {fracs} "
            f"| {s['mean_abs_err']:.4f} |"
        )
    table = "\n".join(lines) + "\n"
    (args.out / "scaling.md").write_text(table)
    print(table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    seen = [r[2] for r in rows]
    for t in HIGH_PRECISION:
        frac = [100 * r[4][below_key(t)] for r in rows]
        (line,) = ax.plot(seen, frac, "o-", label=f"< {t:g} rad")
        ax.axhline(PAPER_HARD_LATE[t], color=line.get_color(), ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_xlabel("pairs seen by the student in training")
    ax.set_ylabel(f"% of test frames, max joint error (n={len(test)})")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title("dashed: the paper's Hard-Late", fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "scaling.png", dpi=120)
    print(f"figure: {args.out / 'scaling.png'}")


if __name__ == "__main__":
    main()
