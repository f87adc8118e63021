"""Synthetic human hand throughput: `python bench/bench_synthetic.py [--frames N]`.

Full frames (pose, keypoints, 640x480 uint16 depth with structured-light
noise), the same with clutter, and the 100x100 crop fast path (centred on
the keypoints, and from depth alone, with how far that centre lands from
the keypoints'); plus the time split (sampling+FK, rendering, noise) of the
full path.
"""

import argparse
import os
import time

import numpy as np

from shadowmap.data.synthetic import SyntheticHands
from shadowmap.vision import keypoint_center, locate_hand


def rate(fn, n_items: int, repeats: int = 3) -> float:
    fn()  # warm-up (subject libraries, first blocks, thread pool)
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return n_items / best


def hand_centre_error(gen: SyntheticHands, f) -> np.ndarray:
    """Distance (mm) from each depth-located crop centre to the keypoints' centre."""
    k = gen.intrinsics
    located = k.back_project(f.center)
    truth = keypoint_center(f.keypoints)
    e = np.linalg.norm(located - truth, axis=1)
    return np.where(np.isfinite(e), e, np.inf)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=512)
    ap.add_argument("--chunk", type=int, default=128)
    args = ap.parse_args()
    cores = os.cpu_count()
    gen = SyntheticHands(seed=0, subjects=8)
    n, c = args.frames, args.chunk

    def full(g=gen):
        for s in range(0, n, c):
            g.frames(s, c)

    clutter = SyntheticHands(seed=0, subjects=8, clutter=1.0)
    crops = 4 * n

    def crop():
        for s in range(0, crops, 4 * c):
            gen.crops(s, 4 * c)

    print(f"{cores} cores, {n} frames in chunks of {c}")
    print(f"full frames 640x480 + noise: {rate(full, n):8.1f} frames/s")
    print(f"  with clutter (body+table):  {rate(lambda: full(clutter), n):8.1f} frames/s")
    print(f"100x100 crops + noise:       {rate(crop, crops):8.1f} crops/s")

    def located():
        for s in range(0, n, c):
            gen.crops(s, c, center="depth")

    print(f"  centred from depth alone:   {rate(located, n):8.1f} crops/s")
    e = np.concatenate(
        [hand_centre_error(gen, gen.crops(s, c, center="depth")) for s in range(0, n, c)]
    )
    print(
        f"depth-located centre vs keypoint centre over {len(e)} frames: "
        f"median {np.median(e):.1f} mm, "
        f"p90 {np.percentile(e, 90):.1f} mm, p95 {np.percentile(e, 95):.1f} mm, "
        f"{100 * np.mean(e > 60):.1f} % over 60 mm"
    )
    frames = gen.frames(0, 32).depth.astype(np.float32)
    t = time.perf_counter()
    for d in frames:
        locate_hand(d, gen.intrinsics)
    print(f"locate_hand on a full 640x480 frame: {1e3 * (time.perf_counter() - t) / 32:.2f} ms")
    # Where the time goes (one pass over fresh frames, full path).
    fresh = SyntheticHands(seed=1, subjects=8)
    fresh.frames(10 * n, c)  # warm: output pages, thread pool
    t0 = time.perf_counter()
    sub, _, q, kp = fresh._plan(np.arange(n))
    t1 = time.perf_counter()
    clean = [fresh._render(sub[s : s + c], q[s : s + c]) for s in range(0, n, c)]
    t2 = time.perf_counter()
    for j in range(n):
        fresh.noise.apply(clean[j // c][j % c], fresh._rng(j, 1), fresh.intrinsics.fx)
    t3 = time.perf_counter()
    print(
        f"split per frame: sampling+FK {1e3 * (t1 - t0) / n:.3f} ms, "
        f"render {1e3 * (t2 - t1) / n:.3f} ms, noise {1e3 * (t3 - t2) / n:.3f} ms"
    )


if __name__ == "__main__":
    main()
