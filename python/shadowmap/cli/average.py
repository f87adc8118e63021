"""``shadowmap average``: one run whose weights are the mean of several runs' weights.

Runs of one architecture fine-tuned from one another (a training cycle and the
next, or one run's epoch checkpoints) often score better averaged than alone,
at no cost at inference. The result is a run folder: evaluate, export or
``--init`` from it like any other.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "average", help="average the weights of runs of one architecture", description=__doc__
    )
    p.add_argument("runs", type=Path, nargs="+", help="run folders (or .pt checkpoints in them)")
    p.add_argument("--out", type=Path, required=True, help="new run folder for the average")
    p.add_argument(
        "--weights", type=float, nargs="+", default=None,
        help="one non-negative weight per run (normalised; default equal)",
    )  # fmt: skip
    p.add_argument(
        "--which", choices=("best.pt", "last.pt"), default="best.pt",
        help="which checkpoint of a run folder (default best.pt)",
    )  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import need_extra, need_writable

    need_extra("train", "torch")
    from shadowmap.learning.average import average_runs

    need_writable(args.out, "--out")
    done = average_runs(args.runs, args.out, args.weights, args.which)
    for src, w in zip(done["runs"], done["weights"], strict=True):
        print(f"  {w:.3f} x {src}")
    print(f"wrote {args.out}")
    return 0
