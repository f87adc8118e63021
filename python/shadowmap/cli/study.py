"""``shadowmap study``: the paper's comparison, all six variants and HandIK on one dataset.

Same data, same model size, same epochs and time budget for every run; runs
already finished are kept, interrupted ones resume. Ends with `evaluate`.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    from shadowmap.learning.choices import ALL_VARIANTS

    p = sub.add_parser(
        "study",
        help="train and compare every variant on one dataset",
        description=__doc__,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--data", required=True, help="dataset folder (or fake:N)")
    p.add_argument("--out", type=Path, required=True, help="study folder (runs/<variant>, eval/)")
    p.add_argument("--variants", nargs="+", default=list(ALL_VARIANTS), choices=ALL_VARIANTS)
    p.add_argument("--model", default="light", help="light or faithful")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--max-minutes", type=float, default=0.0, help="per-run time budget (0 = none)")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument(
        "--lr-schedule", default="cosine", choices=("cosine", "step"),
        help="cosine anneals to 0 at --epochs: with --max-minutes, give epochs that fit",
    )  # fmt: skip
    p.add_argument(
        "--upright", action=argparse.BooleanOptionalAction, default=True,
        help="human branches turn their crops hand-up (default on)",
    )  # fmt: skip
    p.add_argument(
        "--teacher", default="", choices=("", "auto"),
        help="'' (default): both branches train together, the paper's protocol; "
        "auto: a frozen single-robot teacher first, as `shadowmap train` does",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--device", default="auto")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import need_extra, need_writable

    need_extra("train", "torch", "matplotlib")
    from shadowmap.learning.study import run_study

    common = {
        k: getattr(args, k)
        for k in (
            "model",
            "epochs",
            "max_minutes",
            "batch_size",
            "lr",
            "lr_schedule",
            "upright",
            "teacher",
            "seed",
            "workers",
            "threads",
            "device",
        )
    }
    need_writable(args.out, "--out")
    run_study(args.data, args.out, args.variants, **common)  # errors: shadowmap.cli.main
    print((args.out / "eval" / "table.md").read_text(), end="")
    return 0
