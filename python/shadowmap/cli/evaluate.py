"""``shadowmap evaluate``: the paper's metrics for one or more runs, one table per dataset.

Each table names its dataset's protocol (``subject``: held-out subjects,
with every subject's scores and their spread; ``sequence``: random frames of
30 Hz sequences, easier; ``frame``: random i.i.d. frames). Recipe decisions
on ``--split val`` only; score the test split once per reported figure
(docs/protocols.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from shadowmap.cli import ROLLS_HELP, roll_angles

SPLITS = ("train", "val", "test")  # shadowmap.dataset.splits.SPLITS, without loading zarr


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="compare trained runs: curves, per-joint errors, table",
        description=__doc__,
    )
    p.add_argument(
        "runs",
        nargs="+",
        type=Path,
        help="run folders, or exported models (policy.onnx or its export folder)",
    )
    p.add_argument(
        "--data",
        required=True,
        action="append",
        help="dataset folder (or fake:N); repeat for one table per dataset",
    )
    p.add_argument(
        "--split", default="test", choices=SPLITS, help="which split to score (default test)"
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="folder for PNG figures, table.md, metrics.json (several --data: a folder each)",
    )
    p.add_argument(
        "--exclude-subjects",
        type=int,
        nargs="+",
        default=[],
        metavar="ID",
        help="leave these subjects out of the split (e.g. 0, the average hand every synthetic "
        "build holds, where it fell in a test split)",
    )
    p.add_argument("--batch-size", type=int, default=256, help="crops per batch (default 256)")
    p.add_argument("--rolls", type=roll_angles, default=[], help=ROLLS_HELP)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import need_extra, need_writable

    need_extra("train", "torch", "matplotlib")
    from shadowmap.learning.study import evaluate_datasets

    need_writable(args.out, "--out")
    scored = evaluate_datasets(
        args.runs,
        args.data,
        args.out,
        split=args.split,
        batch_size=args.batch_size,
        exclude_subjects=args.exclude_subjects,
        rolls=args.rolls,
    )
    print((args.out / "table.md").read_text(), end="")
    runs = len(next(iter(scored.values())))
    print(f"{runs} runs evaluated on {len(scored)} datasets; figures in {args.out}")
    if args.split == "test":
        print("test split: score it once per reported figure; decide recipes on --split val")
    return 0
