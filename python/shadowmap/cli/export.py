"""``shadowmap export``: a trained run's human branch as ONNX and TorchScript, output-checked."""

from __future__ import annotations

import argparse
from pathlib import Path

from shadowmap.learning.choices import ONNX_WEIGHTS


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="export a trained branch to ONNX and TorchScript", description=__doc__
    )
    p.add_argument("run", type=Path, help="run folder (or a .pt checkpoint in one)")
    p.add_argument(
        "--out", type=Path, required=True, help="folder for policy.onnx, policy.pt, policy.json"
    )
    p.add_argument(
        "--side", choices=("human", "robot"), default="human", help="which branch (default human)"
    )
    p.add_argument(
        "--weights", choices=ONNX_WEIGHTS, default="float32",
        help="ONNX weight storage: int8 keeps the large matrices as int8 with a scale per "
        "column (a file about a third the size; the bundled model is stored so)",
    )  # fmt: skip
    p.add_argument("--no-onnx", action="store_true")
    p.add_argument("--no-torchscript", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import need_extra, need_writable

    need_extra("train", "torch", *(() if args.no_onnx else ("onnx", "onnxruntime")))
    from shadowmap.learning.export import export_run
    from shadowmap.learning.runs import load_run

    need_writable(args.out, "--out")
    meta = export_run(
        load_run(args.run),
        args.out,
        args.side,
        not args.no_onnx,
        not args.no_torchscript,
        weights=args.weights,
    )
    for kind, diff in meta["max_abs_diff"].items():
        print(f"{kind}: matches PyTorch within {diff:.2e} rad")
    if "int8_vs_float32_random_crops" in meta:
        moved = meta["int8_vs_float32_random_crops"]
        print(f"int8 weights: within {moved:.2e} rad of the float32 model on random crops")
    print(f"wrote {args.out}")
    return 0
