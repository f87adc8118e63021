"""``shadowmap demo``: the main job on the bundled defaults."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the pipeline on the bundled defaults")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap import ShadowHand
    from shadowmap.cli.info import describe

    args.out.mkdir(parents=True, exist_ok=True)
    hand = ShadowHand()
    print(describe(hand))
    rng = np.random.default_rng(0)
    q = rng.uniform(hand.lower, hand.upper, size=(200_000, hand.dof))
    hand.keypoints(q[:10])
    t = time.perf_counter()
    kp = hand.keypoints(q)
    dt = time.perf_counter() - t
    print(
        f"\nbatch FK: {len(q)} configurations x 20 keypoints in {dt * 1e3:.1f} ms "
        f"({len(q) / dt:,.0f} configurations/s)"
    )
    np.save(args.out / "keypoints_sample.npy", kp[:100])
    print(f"wrote {args.out / 'keypoints_sample.npy'}")
    return 0
