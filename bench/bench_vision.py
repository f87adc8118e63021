"""The teleop loop's crop stage: `python bench/bench_vision.py [--frames N] [--rounds R]`.

Per frame of a synthetic 30 Hz clip (640x480, structured-light noise):
``HandTracker.crop`` tracking (window of 1.5 cubes around the last centre,
as the loop runs), the same tracker with tracking off, and the bare
whole-frame path (``locate_hand`` + ``hand_crop``, as dataset builds cut
BigHand frames) that the untracked tracker wraps. The three run interleaved,
``--rounds`` times; each line gives the range of the per-round means.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from shadowmap.data.synthetic import SyntheticHands
from shadowmap.vision import HandTracker, hand_crop, locate_hand


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=90, help="clip length (frames)")
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    gen = SyntheticHands(seed=11, subjects=3)
    clip = gen.sequence(a.frames / 30.0, subject=1, seed=2).depth
    k = gen.intrinsics

    def tracked() -> None:
        t = HandTracker(k)
        for d in clip:
            t.crop(d)

    def untracked() -> None:
        t = HandTracker(k, track_scale=0.0)
        for d in clip:
            t.crop(d)

    def bare() -> None:
        for d in clip:
            c = locate_hand(d, k)
            if c is not None:
                hand_crop(d, c, k)

    runs = {"HandTracker.crop, tracking": tracked, "HandTracker.crop, whole frame": untracked,
            "locate_hand + hand_crop": bare}  # fmt: skip
    ms: dict[str, list[float]] = {name: [] for name in runs}
    tracked()  # warm-up
    for _ in range(a.rounds):
        for name, fn in runs.items():
            t = time.perf_counter()
            fn()
            ms[name].append(1e3 * (time.perf_counter() - t) / len(clip))
    print(f"{len(clip)} frames x {a.rounds} rounds, ms per frame (min-max of round means):")
    for name, v in ms.items():
        print(f"  {name:<32} {min(v):6.2f} - {max(v):6.2f}  (median {np.median(v):.2f})")


if __name__ == "__main__":
    main()
