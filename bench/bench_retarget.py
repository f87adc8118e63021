"""Retargeting from Python, as a teleop loop and a dataset build call it:
`RAYON_NUM_THREADS=1 python bench/bench_retarget.py [part ...]` (parts:
`floor`, `solve`, `human`, `robot`; default all. The Rust core alone:
`cargo bench --bench retarget`).

- floor: `Retargeter.solve` with ten point goals (five tips, five middles)
  and the same targets every call, so the solver has nothing to do: what a
  call costs beyond the solve itself.
- solve: those goals along a smooth robot trajectory (palm frame), through a
  compiled goal set (`Retargeter.goals`) and through the dict form; dexi-rs
  (position retargeting of the same ten links) beside it when importable.
- human: `Retargeter.retarget` along a smooth 30 Hz synthetic human clip
  (unreachable targets: the residual at the optimum is not zero), warm, and
  the same frame repeated.
- robot: the robot's own keypoints (BigHand order, mm) in a tilted camera
  frame, from random collision-free poses, so the fingertip error of every
  timing is measured against the true pose (frames whose true pose itself
  collides are left out of the error: the answer must differ there).

Timing loops run with the set-up's objects frozen out of the garbage
collector (`gc.freeze`). Every row gives LM iterations per frame, the fingertip error and how many
outputs were flagged not collision-free beside the time.
"""

import gc
import os
import sys
import time

import numpy as np

from shadowmap import JOINT_NAMES, Retargeter, ShadowHand
from shadowmap.spec import DISTAL_JOINTS, FINGERS

TIPS = [f"{f}tip" for f in FINGERS]
MIDDLES = [f"{f}middle" for f in FINGERS]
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


def quiet():
    """Before a timing loop: what the set-up allocated is moved out of the
    garbage collector's sight, so that its passes (milliseconds over the
    set-up's objects) do not land in the timings."""
    gc.collect()
    gc.freeze()


def stats(times):
    t = np.asarray(times)
    return f"median {np.median(t):.1f} us, p99 {np.percentile(t, 99):.1f} us"


def timed(call, inputs, before=None):
    """Each input through ``call`` (-> q, diagnostics), one at a time: the answers,
    the times (us), the mean LM iterations and the count flagged not collision-free."""
    out, times, its, flagged = [], [], 0, 0
    for x in inputs:
        if before is not None:
            before()
        t = time.perf_counter()
        q, d = call(x)
        times.append((time.perf_counter() - t) * 1e6)
        out.append(q)
        its += int(d.iterations)
        flagged += int(not d.collision_free)
    return np.array(out), times, its / len(inputs), flagged


def goal_set(r):
    """The ten point goals as a compiled goal set, or None on a build without one."""
    if not hasattr(r, "goals"):
        return None
    return r.goals(TIPS + MIDDLES)


def floor(hand):
    q = random_free(hand, np.random.default_rng(5), 1)[0]
    pts = hand.link_positions(q, TIPS + MIDDLES, frame="palm")
    targets = dict(zip(TIPS + MIDDLES, pts, strict=True))
    # Distal joints free: the targets (from a pose) are then exactly reachable.
    for label, collision in [("collision off", False), ("collision on", True)]:
        r = Retargeter(hand, distal="free", collision=collision)
        gs = goal_set(r)
        calls = [("dict", lambda r=r: r.solve(targets))]
        if gs is not None:
            calls.insert(0, ("goal set", lambda r=r, gs=gs: r.solve(gs, pts)))
        for name, call in calls:
            r.reset()
            call()
            quiet()
            times = []
            # 30,000 calls (tens of ms): a shorter loop's median moved with
            # whatever else the shared machine did for a few ms.
            for _ in range(30_000):
                t = time.perf_counter()
                call()
                times.append((time.perf_counter() - t) * 1e6)
            print(f"floor, {label}, {name}: same ten targets each call: {stats(times)}")


def solve_path(hand):
    rng = np.random.default_rng(1)
    truth = trajectory(hand, rng, 61, 30)
    pts = hand.link_positions(truth, TIPS + MIDDLES, frame="palm")
    for label, opts in [
        ("distal free, collision off", {"distal": "free", "collision": False}),
        ("distal free, collision on", {"distal": "free"}),
        ("defaults", {}),
    ]:
        r = Retargeter(hand, **opts)
        gs = goal_set(r)
        calls = [
            (
                "dict",
                lambda p, r=r: r.solve(dict(zip(TIPS + MIDDLES, p, strict=True)), "palm", True),
            )
        ]
        if gs is not None:
            calls.insert(0, ("goal set", lambda p, r=r, gs=gs: r.solve(gs, p, "palm", True)))
        for name, call in calls:
            r.reset()
            quiet()
            out, times, its, flagged = timed(call, pts)
            mean, mx = tip_error(hand, out, truth)
            print(
                f"solve, robot trajectory, {label}, {name}: {len(pts)} frames: {stats(times)}; "
                f"{its:.1f} iterations/frame; fingertip error mean {mean:.4f} mm, "
                f"max {mx:.3f} mm; {flagged} flagged"
            )
    dexi(hand, truth, pts)


def dexi(hand, truth, pts):
    """dexi-rs on the same targets (its own position retargeting), if importable."""
    try:
        import dexi_rs
    except ImportError:
        print("solve, dexi-rs: not importable here (skipped)")
        return
    urdf = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "assets")
    urdf = os.path.join(urdf, "shadow_hand_right.urdf")
    cfg = dexi_rs.RetargetingConfig(
        "position",
        urdf,
        target_link_names=TIPS + MIDDLES,
        target_link_human_indices=list(range(10)),
        has_joint_limits=True,
        low_pass_alpha=1.0,
    )
    seq = cfg.build()
    names = seq.joint_names
    order = [names.index(n) if n in names else -1 for n in JOINT_NAMES]
    # dexi's frame is the URDF root: give it root-frame targets.
    root = hand.link_positions(truth, TIPS + MIDDLES)
    quiet()
    out, times = [], []
    for p in root:
        flat = p.ravel().tolist()
        t = time.perf_counter()
        qd = seq.retarget(flat)
        times.append((time.perf_counter() - t) * 1e6)
        out.append([qd[k] if k >= 0 else 0.0 for k in order])
    mean, mx = tip_error(hand, np.array(out), truth)
    print(
        f"solve, robot trajectory, dexi-rs {dexi_rs.__version__} (position, same ten links): "
        f"{len(root)} frames: {stats(times)}; fingertip error mean {mean:.4f} mm, max {mx:.3f} mm"
    )


def human(hand):
    from shadowmap.data.synthetic import SyntheticHands

    kp = SyntheticHands(seed=3).sequence(8.0, 30.0).keypoints
    for label, opts in [
        ("defaults", {}),
        ("distal free, collision off", {"distal": "free", "collision": False}),
    ]:
        r = Retargeter(hand, **opts)
        tips = [i for i, n in enumerate(r.goal_names) if n.endswith("_tip")]
        for name, frames in [
            ("30 Hz clip", kp),
            ("same frame repeated", np.repeat(kp[100:101], 240, 0)),
        ]:
            r.reset()
            r.retarget(frames[0])
            quiet()
            times, its, flagged, res = [], 0, 0, []
            for k in frames:
                t = time.perf_counter()
                _, d = r.retarget(k, True)
                times.append((time.perf_counter() - t) * 1e6)
                its += int(d.iterations)
                flagged += int(not d.collision_free)
                res.append(d.residuals[tips])
            res = np.array(res) * 1e3
            # Again on this thread's CPU clock: what the shared machine's
            # preemptions (4 ms time slices) add to the wall-clock tail is left out.
            r.reset()
            r.retarget(frames[0])
            cpu = []
            for k in frames:
                t = time.thread_time()
                r.retarget(k, True)
                cpu.append((time.thread_time() - t) * 1e6)
            print(
                f"human, {label}, {name}: {len(frames)} frames, warm: {stats(times)} "
                f"(thread CPU time {stats(cpu)}); "
                f"{its / len(frames):.1f} iterations/frame; fingertip residual mean "
                f"{res.mean():.3f} mm, max {res.max():.3f} mm; {flagged} flagged"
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


def cold_humanlike(r, truth, rng):
    kp = humanlike(r, truth, rng)
    tips = [i for i, n in enumerate(r.goal_names) if n.endswith("_tip")]
    quiet()
    times, res, its = [], [], 0
    for k in kp:
        r.reset()
        t = time.perf_counter()
        _, d = r.retarget(k, True)
        times.append((time.perf_counter() - t) * 1e6)
        res.append(d.residuals[tips])
        its += int(d.iterations)
    res = np.array(res) * 1e3
    print(
        f"robot keypoints, cold, human-like (scaled bones, 3 mm noise): {len(kp)} frames: "
        f"{stats(times)}; {its / len(kp):.1f} iterations/frame; fingertip residual to the "
        f"(not exactly reachable) targets mean {res.mean():.3f} mm, max {res.max():.3f} mm"
    )


def robot(hand):
    r = Retargeter(hand)
    rng = np.random.default_rng(0)
    for label, truth, warm in [
        ("warm, 60 Hz trajectory", trajectory(hand, rng, 101, 30), True),
        ("cold, random poses", random_free(hand, rng, 2000), False),
    ]:
        kp = camera(r, truth)
        r.reset()
        quiet()
        out, times, its, flagged = timed(
            lambda k: r.retarget(k, True), kp, before=None if warm else r.reset
        )
        mean, mx = tip_error(hand, out, truth)
        print(
            f"robot keypoints, {label}: {len(kp)} frames: {stats(times)}; "
            f"{its:.1f} iterations/frame; fingertip error mean {mean:.4f} mm, "
            f"max {mx:.3f} mm; {flagged} flagged"
        )
    cold_humanlike(r, random_free(hand, rng, 1000), rng)
    truth = trajectory(hand, rng, 3335, 30)
    kp = camera(r, truth)
    r.reset()
    t = time.perf_counter()
    q = r.retarget(kp)
    dt = time.perf_counter() - t
    mean, mx = tip_error(hand, q, truth)
    threads = os.environ.get("RAYON_NUM_THREADS", f"all {os.cpu_count()}")
    print(
        f"robot keypoints, batch: {len(kp):,} frames (smooth trajectory), {threads} threads: "
        f"{len(kp) / dt:,.0f} frames/s; fingertip error mean {mean:.4f} mm, max {mx:.3f} mm"
    )


def main() -> None:
    parts = sys.argv[1:] or ["floor", "solve", "human", "robot"]
    hand = ShadowHand()
    for p in parts:
        {"floor": floor, "solve": solve_path, "human": human, "robot": robot}[p](hand)


if __name__ == "__main__":
    main()
