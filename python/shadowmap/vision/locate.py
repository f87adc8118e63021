"""Where the hand is, from depth alone (no keypoints): DeepPrior++'s nearest
object, moved from the arm to the hand's end of it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import Intrinsics
from .crop import DEFAULT_CROP, CropSpec, crop_window


def locate_hand(
    depth: ArrayLike,
    intr: Intrinsics,
    spec: CropSpec = DEFAULT_CROP,
    near: float = 100.0,
    far: float = 1500.0,
    min_pixels: int = 200,
    iterations: int = 3,
    sensor: tuple[float, float, float, float] | None = None,
) -> NDArray[np.float64] | None:
    """Hand centre (u, v, z) from depth alone, or None if no hand is found.

    DeepPrior++ style: the hand is taken as the nearest object. The start is
    local, the metric cube around the nearest surface (not the centre of mass
    of everything near, which a long forearm drags away); then the centre of
    mass of the pixels inside the cube is re-taken a few times. That centre
    still sits on the wrist or forearm when the arm is in view, so it is then
    moved to the hand's end of the arm (:func:`_hand_end`). Depth units as
    ``near``/``far``/``spec.cube``. ``sensor``: the box (u0, v0, u1, v1) of
    real sensor pixels in ``depth`` when it is a window reaching past the
    sensor (default: all of ``depth``); the arm may leave the view there.
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth: expected a 2-D image, got shape {d.shape}")
    valid = (d > near) & (d < far) & np.isfinite(d)
    if valid.sum() < min_pixels:
        return None
    # A low percentile, not the minimum, so that speckle does not decide.
    z_near = float(np.percentile(d[valid], 0.5))
    vs, us = np.nonzero(valid & (d <= z_near + 0.05 * spec.cube[2]))
    c = np.array([np.median(us), np.median(vs), z_near + 0.25 * spec.cube[2]])
    vs_all, us_all = np.nonzero(valid)
    zs_all = d[vs_all, us_all]
    for _ in range(iterations):
        u0, v0, u1, v1 = crop_window(c, intr, spec)
        inside = (
            (us_all >= u0)
            & (us_all < u1)
            & (vs_all >= v0)
            & (vs_all < v1)
            & (np.abs(zs_all - c[2]) <= spec.cube[2] / 2.0)
        )
        if inside.sum() < min_pixels:
            break
        c = np.array([us_all[inside].mean(), vs_all[inside].mean(), np.median(zs_all[inside])])
    # Every other row and column is plenty for the shape of hand and arm.
    k = (us_all % 2 == 0) & (vs_all % 2 == 0)
    us, vs, zs = us_all[k], vs_all[k], zs_all[k]
    pts = intr.back_project(np.column_stack([us, vs, zs]))
    su0, sv0, su1, sv1 = sensor or (0.0, 0.0, float(d.shape[1]), float(d.shape[0]))
    su0, sv0, su1, sv1 = max(su0, 0.0), max(sv0, 0.0), min(su1, d.shape[1]), min(sv1, d.shape[0])
    edge = (us < su0 + 3) | (vs < sv0 + 3) | (us >= su1 - 3) | (vs >= sv1 - 3)
    edge |= zs > far - 0.06 * spec.cube[2]
    return _hand_end(pts, edge, c, intr, spec, min_pixels // 4)


def _hand_end(
    pts: NDArray[np.float64],
    edge: NDArray[np.bool_],
    c: NDArray[np.float64],
    intr: Intrinsics,
    spec: CropSpec,
    min_pixels: int,
) -> NDArray[np.float64]:
    """Moves centre ``c`` (u, v, z) from the arm to the hand.

    Within a sphere of one cube around ``c`` the hand and arm lie along one
    main axis. The arm is the end that leaves the view (the sphere, the image
    edge or the far limit: ``edge`` marks the last two) or, if neither does,
    the end farther from the camera (an arm pointing away). The centre becomes
    that of the pixels within 0.45 cube of the other end's tip. Measured on
    synthetic frames with a forearm in view, this halves the distance to the
    keypoint centre (median 55 -> 22 mm; ``bench/bench_synthetic.py``).
    """
    size = spec.cube[0]
    r = np.linalg.norm(pts - intr.back_project(c), axis=1)
    near = r < size
    if near.sum() < min_pixels:
        return c
    p = pts[near]
    leaves = edge[near] | (r[near] > 0.94 * size)
    x = p - p.mean(0)
    axis = np.linalg.svd(x[:: max(1, len(x) // 2000)], full_matrices=False)[2][0]
    t = x @ axis
    lo, hi = np.percentile(t, [1, 99])
    tip_hi, tip_lo = t > hi - 0.15 * (hi - lo), t < lo + 0.15 * (hi - lo)
    out_hi, out_lo = leaves[tip_hi].mean(), leaves[tip_lo].mean()
    if min(out_hi, out_lo) > 0.05:
        return c  # both ends leave: no free end to call the hand
    if max(out_hi, out_lo) > 0.05:
        sign = 1.0 if out_hi < out_lo else -1.0
    else:
        dz = p[tip_hi, 2].mean() - p[tip_lo, 2].mean()
        if abs(dz) < 0.12 * spec.cube[2]:
            return c  # no arm to tell the ends apart: the centre of mass stands
        sign = -1.0 if dz > 0 else 1.0
    ts = sign * t
    hand = p[ts > np.percentile(ts, 99) - 0.45 * size]
    out = intr.project(hand.mean(0))
    out[2] = np.median(hand[:, 2])
    return out
