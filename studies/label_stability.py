"""How far retargeted labels move under small keypoint noise, per palm-frame mapping.

A network cannot learn a label that jumps when the hand moves by a
millimetre. For synthetic hands (exact keypoints), every frame is retargeted
cold and alone (``independent=True``), then again after Gaussian noise of
sigma mm per axis on every keypoint; a frame "moves" when any independent
joint (held and tied joints excluded) changes by more than 0.1 rad (and
0.2 rad). Two floors show what the palm frame costs: the same noise with the part
that turns the fitted frame removed ("fit frame exact"), and the same noise
on every keypoint but the palm points (wrist, IMCP, MMCP, RMCP: "palm
points exact", which leaves either frame exact).

    PYTHONPATH=python python studies/label_stability.py --frames 1500
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import shadowmap
from shadowmap.data.synthetic import SyntheticHands
from shadowmap.spec import BIGHAND_PALM

PALM_POINTS = list(BIGHAND_PALM)


def _value(v: str) -> float | str:
    try:
        return float(v)
    except ValueError:
        return v


def without_rotation(kp: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """``noise`` with the part that turns the fitted palm frame removed: on
    the palm points, the three rigid-rotation modes (omega x a_i about their
    centroid) are projected out, so the frame is exact to first order while
    every point, the palm points too, keeps the rest of its noise."""
    out = noise.copy()
    a = kp[:, PALM_POINTS] - kp[:, PALM_POINTS].mean(axis=1, keepdims=True)  # (N, 4, 3)
    modes = np.stack([np.cross(np.eye(3)[k], a).reshape(len(kp), -1) for k in range(3)], -1)
    q, _ = np.linalg.qr(modes)  # (N, 12, 3) orthonormal rotation modes
    n = noise[:, PALM_POINTS].reshape(len(kp), -1)
    n = n - np.einsum("nij,nj->ni", q, np.einsum("nij,ni->nj", q, n))
    out[:, PALM_POINTS] = n.reshape(len(kp), len(PALM_POINTS), 3)
    return out


def moved(q0: np.ndarray, q1: np.ndarray, cols: list[int]) -> np.ndarray:
    """(N, len(cols)) absolute change of the independent joints."""
    return np.abs(q1[:, cols] - q0[:, cols])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sigma", type=float, nargs="+", default=[0.1, 0.5, 1.0], help="mm per axis")
    ap.add_argument("--mappings", nargs="+", default=["fit", "paper"])
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="retargeting options for every mapping, e.g. distal=coupled",
    )
    ap.add_argument("--json", type=Path, help="write the figures here")
    args = ap.parse_args()

    extra = {k: _value(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    kp = SyntheticHands(seed=args.seed, noise=None).ground_truth(0, args.frames).keypoints
    rng = np.random.default_rng(args.seed + 1)
    noise = {s: rng.normal(0.0, s, kp.shape) for s in args.sigma}
    off_palm = np.ones(21, bool)
    off_palm[PALM_POINTS] = False
    rows, per_joint = [], {}
    for m in args.mappings:
        r = shadowmap.Retargeter(palm_frame=m, **extra)
        active, _ = r.options.joint_roles()
        cols = [shadowmap.JOINT_NAMES.index(n) for n in active]
        t = time.perf_counter()
        q0 = r.retarget(kp, independent=True)
        cold_ms = (time.perf_counter() - t) / len(kp) * 1e3
        for s in args.sigma:
            cases = [("all", noise[s])]
            if m == "fit":
                cases.append(("fit frame exact", without_rotation(kp, noise[s])))
                cases.append(("palm points exact", noise[s] * off_palm[None, :, None]))
            for what, n in cases:
                d = moved(q0, r.retarget(kp + n, independent=True), cols)
                worst = d.max(axis=1)
                name = m if what == "all" else f"floor: {what}"
                rows.append((name, s, (worst > 0.1).mean() * 100, (worst > 0.2).mean() * 100))
                per_joint[(name, s)] = dict(
                    zip(active, ((d > 0.1).mean(axis=0) * 100).round(2).tolist(), strict=True)
                )
        print(f"{m}: {cold_ms:.2f} ms per cold frame (wall, all cores)")
    print(f"\n{args.frames} synthetic frames, seed {args.seed}")
    print("| mapping | noise (mm/axis) | frames moved > 0.1 rad | > 0.2 rad |")
    print("|---|---|---|---|")
    for name, s, a, b in rows:
        print(f"| {name} | {s} | {a:.1f} % | {b:.1f} % |")
    print("\nPer joint, % of frames moved > 0.1 rad (joints over 0.5 % shown):")
    for (name, s), pj in per_joint.items():
        ranked = sorted(pj.items(), key=lambda x: -x[1])
        top = ", ".join(f"{k} {v:.1f}" for k, v in ranked if v > 0.5)
        print(f"- {name}, {s} mm: {top or 'none'}")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "rows": rows,
                    "per_joint": {f"{k[0]}@{k[1]}": v for k, v in per_joint.items()},
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
