"""``shadowmap demo``: the whole pipeline on the bundled defaults.

A small synthetic dataset, the light Teach Hard-Late model trained on it,
its evaluation (table and figures), the exported human branch, and the
teleop loop with the bundled model on synthetic depth clips, with a
preview, all under one folder.
Every step resumes or skips what an earlier run of the demo finished.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the whole pipeline on the bundled defaults (about 10 min on 2 cores)",
        description=__doc__,
        formatter_class=_Formatter,
    )
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    p.add_argument("--pairs", type=int, default=6000, help="synthetic dataset size")
    p.add_argument("--minutes", type=float, default=9.0, help="training time budget")
    p.add_argument(
        "--epochs", type=int, default=26, help="student epochs, after a 12-epoch teacher"
    )
    p.add_argument("--frames", type=int, default=600, help="teleop frames (30 Hz sequence)")
    p.add_argument("--threads", type=int, default=1, help="torch threads for training")
    p.set_defaults(func=run)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults after each option's help, the description's lines as written."""


def _step(title: str) -> float:
    print(f"\n=== {title}", flush=True)
    return time.perf_counter()


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import main, need_extra

    need_extra("train", "torch", "matplotlib", "onnx", "onnxruntime")
    from shadowmap.learning.runs import DONE_FILE, run_started

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    data, run_dir = out / "dataset", out / "run-hard-late"
    evaluation, export, teleop = out / "eval", out / "export", out / "teleop"
    started = time.perf_counter()

    t = _step(f"1/5 dataset: {args.pairs} synthetic pairs -> {data}")
    rc = main(["build-dataset", "--source", "synthetic", "--n", str(args.pairs),
               "--out", str(data), "--chunk", "500"])  # fmt: skip
    if rc:
        return rc
    print(f"    {time.perf_counter() - t:.0f} s")

    title = f"light Teach Hard-Late (teacher first), {args.epochs} epochs -> {run_dir}"
    t = _step(f"2/5 train: {title}")
    if (run_dir / DONE_FILE).is_file():
        print("    already trained, kept")
    else:
        resume = ["--resume"] if run_started(run_dir) else []
        rc = main(["train", "--data", str(data), "--out", str(run_dir), "--variant", "hard-late",
                   "--model", "light", "--epochs", str(args.epochs),
                   "--max-minutes", str(args.minutes), "--threads", str(args.threads),
                   *resume])  # fmt: skip
        if rc:
            return rc
    print(f"    {time.perf_counter() - t:.0f} s")

    t = _step(f"3/5 evaluate on the held-out subject -> {evaluation}")
    rc = main(["evaluate", str(run_dir), "--data", str(data), "--out", str(evaluation)])
    if rc:
        return rc
    print(f"    {time.perf_counter() - t:.0f} s")

    t = _step(f"4/5 export the human branch (ONNX, TorchScript) -> {export}")
    rc = main(["export", str(run_dir), "--out", str(export)])
    if rc:
        return rc

    # The demo's own model trains for minutes; teleop runs the bundled one, trained for
    # longer by the command in docs/teachnet.md (bench/teleop_accuracy.py: unseen hands).
    t = _step(f"5/5 teleop with the bundled model: synthetic depth clips -> safe commands, "
              f"preview -> {teleop}")  # fmt: skip
    teleop.mkdir(exist_ok=True)
    rc = main(["teleop", "--source", "synthetic:901",
               "--frames", str(args.frames), "--no-display",
               "--sink", f"jsonl:{teleop / 'commands.jsonl'}",
               "--sink", f"video:{teleop}",
               "--summary", str(teleop / "summary.json")])  # fmt: skip
    if rc:
        return rc
    print(f"    {time.perf_counter() - t:.0f} s")

    print(f"\nDone in {(time.perf_counter() - started) / 60:.1f} min. Look at:")
    for path, what in [
        (data / "contact_sheet.png", "human crops beside their nine robot views"),
        (data / "joint_histograms.png", "the retargeted joint distribution"),
        (evaluation / "table.md", "the paper's high-precision table"),
        (evaluation, "accuracy curves and per-joint errors (PNG)"),
        (teleop, "teleop preview video, commands.jsonl, summary.json"),
    ]:
        print(f"  {path}  ({what})")
    return 0
