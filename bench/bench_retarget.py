"""Retargeting from Python, as a teleop loop and a dataset build call it:
`RAYON_NUM_THREADS=2 python bench/bench_retarget.py` (the Rust core alone:
`cargo bench --bench retarget`).

Input: the robot's own keypoints (BigHand order, mm) in a tilted camera
frame, from random collision-free poses, so the fingertip error of every
timing is measured against the true pose (frames whose true pose itself
collides are left out of the error: the answer must differ there).
"""

import os
import time

import numpy as np

from shadowmap import JOINT_NAMES, Retargeter, ShadowHand
from shadowmap.spec import DISTAL_JOINTS, FINGERS

TIPS = [f"{f}tip" for f in FINGERS]
J1 = [JOINT_NAMES.index(j1) for j1, _ in DISTAL_JOINTS]


def random_free(hand, rng, n):
    out = []
    while len(out) < n:
        q = rng.uniform(hand.lower, hand.upper, size=(4 * n, 24))
        q[:, :2] = 0.0
        q[:, J1] = 0.3491
        out.extend(q[hand.min_distance(q) > 1e-3])
    return np.array(out[:n])


def trajectory(hand, rng, keys, per):
    k = random_free(hand, rng, keys)
    t = np.linspace(0, 1, per, endpoint=False)[:, None]
    return np.concatenate([a + t * (b - a) for a, b in zip(k[:-1], k[1:], strict=True)])


def camera(r, q):
    c, s = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([1, -1, -1])
    return r.robot_keypoints(q) @ rot.T + [20.0, -35.0, 520.0]


def tip_error(hand, q, truth):
    free = hand.min_distance(truth) >= 0
    diff = hand.link_positions(q[free], TIPS) - hand.link_positions(truth[free], TIPS)
    e = np.linalg.norm(diff, axis=-1)
    return e.mean() * 1e3, e.max() * 1e3


def sequential(hand, r, truth, warm, label):
    kp = camera(r, truth)
    out, times = [], []
    for k in kp:
        if not warm:
            r.reset()
        t = time.perf_counter()
        out.append(r.retarget(k))
        times.append((time.perf_counter() - t) * 1e6)
    mean, mx = tip_error(hand, np.array(out), truth)
    print(
        f"{label}: {len(kp)} frames, one call each: median {np.median(times):.1f} us, "
        f"p95 {np.percentile(times, 95):.1f} us; "
        f"fingertip error mean {mean:.4f} mm, max {mx:.3f} mm"
    )


def humanlike(r, q, rng):
    """Bone lengths scaled per finger and 3 mm of noise on every keypoint:
    the targets are then not exactly reachable."""
    kp = r.robot_keypoints(q)
    out = kp.copy()
    for f, s in zip(
        [[1, 6, 7, 8], [2, 9, 10, 11], [3, 12, 13, 14], [4, 15, 16, 17], [5, 18, 19, 20]],
        [1.15, 0.9, 1.1, 0.85, 0.95],
        strict=True,
    ):
        out[:, f] = kp[:, f[:1]] + (kp[:, f] - kp[:, f[:1]]) * s
    return out + rng.normal(0.0, 3.0, out.shape) + [0.0, 0.0, 500.0]


def cold_humanlike(hand, r, truth, rng):
    kp = humanlike(r, truth, rng)
    times, tips = [], []
    tip_goals = [i for i, n in enumerate(r.goal_names) if n.endswith("_tip")]
    for k in kp:
        r.reset()
        t = time.perf_counter()
        _, d = r.retarget(k, return_diagnostics=True)
        times.append((time.perf_counter() - t) * 1e6)
        tips.append(d.residuals[tip_goals])
    tips = np.array(tips) * 1e3
    print(
        f"cold, human-like (scaled bones, 3 mm noise): {len(kp)} frames: "
        f"median {np.median(times):.1f} us, "
        f"p95 {np.percentile(times, 95):.1f} us; fingertip residual to the (not exactly "
        f"reachable) targets mean {tips.mean():.3f} mm, max {tips.max():.3f} mm"
    )


def main() -> None:
    hand = ShadowHand()
    r = Retargeter(hand)
    rng = np.random.default_rng(0)
    sequential(hand, r, trajectory(hand, rng, 101, 30), True, "warm, 60 Hz trajectory")
    sequential(hand, r, random_free(hand, rng, 2000), False, "cold, random poses")
    cold_humanlike(hand, r, random_free(hand, rng, 1000), rng)
    truth = trajectory(hand, rng, 3335, 30)
    kp = camera(r, truth)
    r.reset()
    t = time.perf_counter()
    q = r.retarget(kp)
    dt = time.perf_counter() - t
    mean, mx = tip_error(hand, q, truth)
    threads = os.environ.get("RAYON_NUM_THREADS", f"all {os.cpu_count()}")
    print(
        f"batch: {len(kp):,} frames (smooth trajectory), {threads} threads: "
        f"{len(kp) / dt:,.0f} frames/s; fingertip error mean {mean:.4f} mm, max {mx:.3f} mm"
    )


if __name__ == "__main__":
    main()
