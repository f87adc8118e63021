"""Batch FK of the 20 keypoints from Python: `python bench/bench_fk.py`."""

import os
import time

import numpy as np

from shadowmap import ShadowHand


def main() -> None:
    hand = ShadowHand()
    rng = np.random.default_rng(0)
    n = 1_000_000
    q = rng.uniform(hand.lower, hand.upper, size=(n, hand.dof))
    hand.keypoints(q[:1000])
    best = np.inf
    for _ in range(5):
        t = time.perf_counter()
        hand.keypoints(q, frame="palm")
        best = min(best, time.perf_counter() - t)
    print(
        f"batch FK, 20 keypoints in the palm frame, {n:,} configurations, "
        f"{os.cpu_count()} cores: {n / best:,.0f} configurations/s (best of 5)"
    )


if __name__ == "__main__":
    main()
