"""``shadowmap synth``: writes synthetic human hands as a BigHand2.2M folder."""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="write synthetic human hand frames in BigHand layout")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--subjects", type=int, default=8)
    p.add_argument("--layout", choices=("subjects", "single"), default="subjects")
    p.add_argument(
        "--noise", choices=("structured_light", "active_stereo", "none"), default="structured_light"
    )
    p.add_argument("--clutter", type=float, default=0.0, help="probability of body/table planes")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import UsageError
    from shadowmap.data.noise import DepthNoise
    from shadowmap.data.synthetic import SyntheticHands

    if args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    noise = None if args.noise == "none" else getattr(DepthNoise, args.noise)()
    gen = SyntheticHands(args.seed, args.subjects, noise=noise, clutter=args.clutter)
    t = time.perf_counter()
    gen.write(args.out, args.frames, layout=args.layout)
    dt = time.perf_counter() - t
    print(f"wrote {args.frames} frames to {args.out} in {dt:.1f} s ({args.layout} layout)")
    return 0
