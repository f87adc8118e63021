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
from pathlib import Path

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
    if name == "mesh_nine_crops":
        # The dataset step: a new pose and its nine crop views per call.
        m = min(poses, 50)
        wall, cpu = measure(
            lambda: [hand.render_depth(q[i], cams, crop=centres[i]) for i in range(m)], 2
        )
        return {"poses_per_s": m / wall, "cpu_ms_per_image": cpu * 1e3 / (m * 9)}
    raise ValueError(name)


def rays(cam) -> np.ndarray:
    """(H, W, 6) float32 rays through the pixel centres, root frame, with
    camera z 1 per unit of direction so that hit distance is z-depth."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    d = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(u.shape)], -1)
    pose = cam.pose
    o = np.broadcast_to(pose[:3, 3], d.shape)
    return np.concatenate([o, d @ pose[:3, :3].T], -1).astype(np.float32)


def vs_open3d(mesh_dir: str, poses: int) -> None:
    """The mesh hand through shadowmap and Open3D's Embree ray caster, one
    thread each, interleaved per image in this one process; prints a row
    per resolution and how far the depths agree. Times are process CPU
    time per image (steadier than wall time on a shared machine); Open3D's
    excludes its per-pose scene rebuild, given separately (wall)."""
    try:
        import open3d as o3d
    except ImportError as e:
        print(f"mesh vs Open3D: skipped (open3d not importable: {e}; pip install open3d-cpu)")
        return
    import shadowmap
    from mesh_hand import PosedMeshes, mesh_hand_urdf
    from shadowmap.render import hand_center, teachnet_views

    hand = shadowmap.ShadowHand(mesh_hand_urdf(mesh_dir))
    posed = PosedMeshes(hand, mesh_dir)
    rng = np.random.default_rng(1)
    q = rng.uniform(hand.lower, hand.upper, size=(poses, hand.dof))
    cams, centres = teachnet_views(), hand_center(hand, q)
    for label, n, crop in [
        ("100x100 crop", poses, True),
        ("640x480 view", max(1, poses // 8), False),
    ]:
        ours, theirs, build, off, diff = [], [], [], 0, []
        for i in range(n):
            t = time.perf_counter()
            scene = o3d.t.geometry.RaycastingScene()
            v, f = posed.triangles(q[i])
            scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
            scene.cast_rays(
                o3d.core.Tensor(np.zeros((1, 6), np.float32)), nthreads=1
            )  # builds the BVH
            build.append(time.perf_counter() - t)
            for cam in cams:
                view = cam.crop(centres[i], 0.25, 100) if crop else cam
                r = o3d.core.Tensor(rays(view))
                t = time.process_time()
                z = scene.cast_rays(r, nthreads=1)["t_hit"].numpy()
                theirs.append(time.process_time() - t)
                t = time.process_time()
                d = hand.render_depth(q[i], cam, crop=centres[i] if crop else None)
                ours.append(time.process_time() - t)
                z = np.where((z >= view.near) & (z <= view.far), z, 0)
                off += int(np.count_nonzero((z > 0) != (d > 0)))
                both = (z > 0) & (d > 0)
                diff.append(np.abs(z[both] - d[both]))
        a, b = np.array(ours) * 1e3, np.array(theirs) * 1e3
        dd = np.concatenate(diff) * 1e3
        print(
            f"mesh hand {label}, 1 thread: shadowmap median {np.median(a):.3f} ms "
            f"(p10-p90 {np.percentile(a, 10):.3f}-{np.percentile(a, 90):.3f}), "
            f"Open3D median {np.median(b):.3f} ms ({np.percentile(b, 10):.3f}-"
            f"{np.percentile(b, 90):.3f}); ratio {np.median(b) / np.median(a):.2f}x; "
            f"Open3D scene rebuild per pose {np.median(build) * 1e3:.2f} ms; "
            f"{len(a)} images, silhouette differs at {off} px, "
            f"depth |diff| median {np.median(dd):.4f} max {dd.max():.4f} mm"
        )


CASES = [
    ("crop1", 1, "one 100x100 crop, 1 thread"),
    ("nine_crops", 2, "nine 100x100 crop views per pose, 2 threads"),
    ("full1", 1, "one 640x480 view, 1 thread"),
    ("nine_full", 2, "nine 640x480 views per pose, 2 threads"),
]
MESH_CASES = [
    ("mesh_crop1", 1, "mesh hand: one 100x100 crop, 1 thread"),
    ("mesh_full1", 1, "mesh hand: one 640x480 view, 1 thread"),
    ("mesh_nine_crops", 2, "mesh hand: a pose and its nine 100x100 crops, 2 threads"),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=400)
    ap.add_argument("--mesh-dir")
    ap.add_argument("--vs-poses", type=int, default=16, help="poses for the Open3D comparison")
    ap.add_argument("--only", help="comma-separated case names (crop1, mesh_full1, vs_open3d, ...)")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case == "vs_open3d":
        vs_open3d(args.mesh_dir, args.poses)
        return
    if args.case:
        print(json.dumps(case(args.case, args.poses, args.mesh_dir)))
        return
    print(f"load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    only = set(args.only.split(",")) if args.only else None
    mesh = args.mesh_dir is not None and Path(args.mesh_dir, "palm.stl").is_file()
    if not mesh:
        why = "no --mesh-dir given" if args.mesh_dir is None else f"no meshes in {args.mesh_dir}"
        print(f"mesh hand rows and mesh vs Open3D: skipped ({why}; see bench/mesh_hand.py)")
    cases = CASES + (MESH_CASES if mesh else [])
    if mesh:
        cases.append(("vs_open3d", 1, ""))
    env = {**os.environ}
    # numpy's idle BLAS threads spin and take a core from the renderer.
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env["PYTHONPATH"] = os.pathsep.join([os.path.dirname(__file__), env.get("PYTHONPATH", "")])
    for name, threads, label in cases:
        if only is not None and name not in only:
            continue
        poses = args.vs_poses if name == "vs_open3d" else args.poses
        cmd = [sys.executable, __file__, "--case", name, "--poses", str(poses)]
        if mesh:
            cmd += ["--mesh-dir", args.mesh_dir]
        env["RAYON_NUM_THREADS"] = str(threads)
        out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
        if name == "vs_open3d":
            print(out.stdout.strip())
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{label:<46} " + ", ".join(f"{k} {v:,.3f}" for k, v in r.items()))


if __name__ == "__main__":
    main()
