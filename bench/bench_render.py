"""Depth rendering speed: one 100x100 crop, nine views per pose, full 640x480.

    PYTHONPATH=python python bench/bench_render.py [--poses 400] [--mesh-dir DIR]

Each case runs in a fresh process with RAYON_NUM_THREADS set (1 or 2), and
reports wall time and process CPU time: on a shared machine the CPU time is
the steadier figure. ``--mesh-dir``: a folder with the Shadow hand STL meshes
(e.g. gymnasium-robotics' ``envs/assets/stls/hand``) to also time a mesh hand.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np


def measure(fn, repeat: int) -> tuple[float, float]:
    fn()  # warm up
    w, c = time.perf_counter(), time.process_time()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - w) / repeat, (time.process_time() - c) / repeat


def case(name: str, poses: int, mesh_dir: str | None) -> dict:
    import shadowmap
    from shadowmap.render import hand_center, teachnet_views

    hand = shadowmap.ShadowHand()
    if name.startswith("mesh"):
        from mesh_hand import mesh_hand_urdf

        hand = shadowmap.ShadowHand(mesh_hand_urdf(mesh_dir))
    rng = np.random.default_rng(0)
    q = rng.uniform(hand.lower, hand.upper, size=(poses, hand.dof))
    cams = teachnet_views()
    centres = hand_center(hand, q)
    if name in ("crop1", "mesh_crop1"):
        wall, cpu = measure(lambda: hand.render_depth(q[0], cams[0], crop=centres[0]), 200)
        return {"per_image_ms": wall * 1e3, "cpu_ms": cpu * 1e3}
    if name == "nine_crops":
        wall, cpu = measure(lambda: hand.render_depth(q, cams, crop=centres), 3)
        return {"poses_per_s": poses / wall, "cpu_ms_per_image": cpu * 1e3 / (poses * 9)}
    if name in ("full1", "mesh_full1"):
        wall, cpu = measure(lambda: hand.render_depth(q[0], cams[0]), 20)
        return {"per_image_ms": wall * 1e3, "cpu_ms": cpu * 1e3}
    if name == "nine_full":
        wall, cpu = measure(lambda: hand.render_depth(q[:20], cams), 2)
        return {"poses_per_s": 20 / wall, "cpu_ms_per_image": cpu * 1e3 / (20 * 9)}
    raise ValueError(name)


CASES = [
    ("crop1", 1, "one 100x100 crop, 1 thread"),
    ("nine_crops", 2, "nine 100x100 crop views per pose, 2 threads"),
    ("full1", 1, "one 640x480 view, 1 thread"),
    ("nine_full", 2, "nine 640x480 views per pose, 2 threads"),
]
MESH_CASES = [
    ("mesh_crop1", 1, "mesh hand: one 100x100 crop, 1 thread"),
    ("mesh_full1", 1, "mesh hand: one 640x480 view, 1 thread"),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=400)
    ap.add_argument("--mesh-dir")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        print(json.dumps(case(args.case, args.poses, args.mesh_dir)))
        return
    print(f"load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    cases = CASES + (MESH_CASES if args.mesh_dir else [])
    for name, threads, label in cases:
        env = {**os.environ, "RAYON_NUM_THREADS": str(threads)}
        env["PYTHONPATH"] = os.pathsep.join([os.path.dirname(__file__), env.get("PYTHONPATH", "")])
        cmd = [sys.executable, __file__, "--case", name, "--poses", str(args.poses)]
        if args.mesh_dir:
            cmd += ["--mesh-dir", args.mesh_dir]
        out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{label:<46} " + ", ".join(f"{k} {v:,.3f}" for k, v in r.items()))


if __name__ == "__main__":
    main()
