"""``shadowmap evaluate``: the paper's metrics for one or more runs on the same test split."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    from shadowmap.dataset.splits import SPLITS

    p = sub.add_parser(
        "evaluate",
        help="compare trained runs: curves, per-joint errors, table",
        description=__doc__,
    )
    p.add_argument("runs", nargs="+", type=Path, help="run folders")
    p.add_argument("--data", required=True, help="dataset folder (or fake:N)")
    p.add_argument("--split", default="test", choices=SPLITS)
    p.add_argument(
        "--out", type=Path, required=True, help="folder for PNG figures, table.md, metrics.json"
    )
    p.add_argument("--batch-size", type=int, default=256)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import need_writable
    from shadowmap.learning.study import evaluate_runs

    need_writable(args.out, "--out")
    results = evaluate_runs(
        args.runs, args.data, args.out, split=args.split, batch_size=args.batch_size
    )
    print((args.out / "table.md").read_text(), end="")
    print(f"{len(results)} runs evaluated; figures in {args.out}")
    return 0
