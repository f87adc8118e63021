"""Human hand poses: ASL digits, grasps, open/relaxed hands, random poses, sequences.

A pose is an articulation vector (22,) in radians, ``ARTICULATION_JOINTS``
order. Every pose this module returns satisfies the hand's ranges and the
DIP-PIP coupling (:func:`couple`). Templates are written in degrees per
finger as (abduction, MCP, PIP, DIP) and thumb (CMC abduction, CMC
anteposition, MCP, IP); ``None`` for DIP means "coupled to PIP". Poses where
the thumb touches a fingertip are refined per subject (:func:`library`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..spec import bighand_index
from .human_hand import (
    ARTICULATION_JOINTS,
    FINGER_RANGES,
    FINGERS,
    THUMB_RANGES,
    WRIST_RANGES,
    HumanHand,
)

_D = np.pi / 180.0
#: DIP flexion follows PIP: ``dip = DIP_PIP_RATIO * pip`` within ``DIP_TOLERANCE``.
DIP_PIP_RATIO = 2.0 / 3.0
DIP_TOLERANCE = 12 * _D

_IDX = {n: i for i, n in enumerate(ARTICULATION_JOINTS)}
_LO = np.array(
    [WRIST_RANGES["dev"][0], WRIST_RANGES["flex"][0]]
    + [FINGER_RANGES[k][0] for _ in FINGERS for k in FINGER_RANGES]
    + [THUMB_RANGES[k][0] for k in THUMB_RANGES]
)
_HI = np.array(
    [WRIST_RANGES["dev"][1], WRIST_RANGES["flex"][1]]
    + [FINGER_RANGES[k][1] for _ in FINGERS for k in FINGER_RANGES]
    + [THUMB_RANGES[k][1] for k in THUMB_RANGES]
)
_PIP = np.array([_IDX[f"{f}_pip"] for f in FINGERS])
_DIP = np.array([_IDX[f"{f}_dip"] for f in FINGERS])
_MCP = np.array([_IDX[f"{f}_mcp"] for f in FINGERS])
_ABD = np.array([_IDX[f"{f}_abd"] for f in FINGERS])
_THUMB = np.array([_IDX[f"T_{k}"] for k in THUMB_RANGES])

EXT = (None, 0, 0, 0)  # extended finger (abduction from the spread)
FIST = (0, 85, 100, None)
CURL = (0, 50, 70, None)
_SPREAD = {"I": 8, "M": 0, "R": -5, "P": -10}  # abduction (deg) of an open hand
_THUMB_ACROSS = (5, 45, 40, 35)  # thumb over the folded fingers

# name: (fingers I, M, R, P; thumb; touch = finger whose tip the thumb meets)
_TEMPLATES: dict[str, tuple] = {
    "asl_0": ((CURL, CURL, CURL, CURL), (20, 55, 20, 30), "I"),
    "asl_1": ((EXT, FIST, FIST, FIST), _THUMB_ACROSS, None),
    "asl_2": (((12, 0, 0, 0), (-8, 0, 0, 0), FIST, FIST), _THUMB_ACROSS, None),
    "asl_3": (((10, 0, 0, 0), (-6, 0, 0, 0), FIST, FIST), (50, 15, 0, 0), None),
    "asl_4": ((EXT, EXT, EXT, EXT), (0, 55, 45, 40), None),
    "asl_5": (((14, 0, 0, 0), (0, 0, 0, 0), (-8, 0, 0, 0), (-15, 0, 0, 0)), (55, 15, 0, 0), None),
    "asl_6": ((EXT, EXT, EXT, CURL), (10, 60, 25, 30), "P"),
    "asl_7": ((EXT, EXT, CURL, EXT), (10, 60, 25, 30), "R"),
    "asl_8": ((EXT, CURL, EXT, EXT), (15, 60, 25, 30), "M"),
    "asl_9": (((0, 50, 60, None), EXT, EXT, EXT), (20, 55, 20, 30), "I"),
    "open": ((EXT, EXT, EXT, EXT), (45, 15, 5, 5), None),
    "relaxed": (
        ((2, 15, 25, None), (0, 20, 30, None), (-3, 25, 35, None), (-6, 30, 40, None)),
        (30, 30, 15, 15),
        None,
    ),  # fmt: skip
    "fist": ((FIST, FIST, FIST, FIST), (10, 50, 40, 30), None),
    "power": (((0, 60, 80, None),) * 4, (20, 55, 30, 20), None),
    "precision": (
        ((3, 35, 40, None), (0, 35, 40, None), (-3, 38, 42, None), (-6, 40, 45, None)),
        (30, 50, 15, 15),
        None,
    ),  # fmt: skip
    "pinch": (
        ((0, 40, 50, None), (0, 20, 30, None), (-3, 25, 35, None), (-6, 30, 40, None)),
        (25, 50, 15, 20),
        "I",
    ),  # fmt: skip
    "tripod": (((3, 40, 50, None), (-3, 42, 52, None), CURL, CURL), (20, 55, 15, 20), "IM"),
    "lateral": (((0, 70, 90, None),) * 4, (5, 20, 20, 20), None),
}
#: Named poses, ASL digits first.
POSE_NAMES: tuple[str, ...] = tuple(_TEMPLATES)
ASL_DIGITS: tuple[str, ...] = tuple(f"asl_{i}" for i in range(10))
GRASPS: tuple[str, ...] = ("power", "precision", "pinch", "tripod", "lateral")


def couple(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """Clamps poses (..., 22) into the ranges and DIP into its band around 2/3 PIP."""
    p = np.clip(np.asarray(pose, dtype=np.float64), _LO, _HI)
    target = DIP_PIP_RATIO * p[..., _PIP]
    p[..., _DIP] = np.clip(p[..., _DIP], target - DIP_TOLERANCE, target + DIP_TOLERANCE)
    return np.clip(p, _LO, _HI)


def is_valid(pose: NDArray[np.float64], tol: float = 1e-9) -> NDArray[np.bool_]:
    """Whether poses (..., 22) are within the ranges and the DIP coupling."""
    p = np.asarray(pose, dtype=np.float64)
    inside = ((p >= _LO - tol) & (p <= _HI + tol)).all(-1)
    dip = np.abs(p[..., _DIP] - DIP_PIP_RATIO * p[..., _PIP]) <= DIP_TOLERANCE + tol
    return inside & dip.all(-1)


def template(name: str) -> NDArray[np.float64]:
    """A named pose (no subject-specific touch refinement)."""
    if name not in _TEMPLATES:
        raise KeyError(f"unknown pose {name!r}; known: {', '.join(POSE_NAMES)}")
    fingers, thumb, _ = _TEMPLATES[name]
    p = np.zeros(len(ARTICULATION_JOINTS))
    for f, spec in zip(FINGERS, fingers, strict=True):
        abd, mcp, pip, dip = spec
        p[_IDX[f"{f}_abd"]] = (_SPREAD[f] if abd is None else abd) * _D
        p[_IDX[f"{f}_mcp"]] = mcp * _D
        p[_IDX[f"{f}_pip"]] = pip * _D
        p[_IDX[f"{f}_dip"]] = (DIP_PIP_RATIO * pip if dip is None else dip) * _D
    p[_THUMB] = np.array(thumb) * _D
    return couple(p)


def _touch(hand: HumanHand, pose: NDArray[np.float64], fingers: str) -> NDArray[np.float64]:
    """Moves the thumb (and the touched fingers' MCP/PIP) so the thumb tip meets the fingertips.

    Damped Gauss-Newton on finite differences; tips end about one pad width
    (``gap``) apart, the pads touching rather than interpenetrating.
    """
    tt = bighand_index("TTIP")
    tips = [bighand_index(f"{f}TIP") for f in fingers]
    free = list(_THUMB) + [i for f in fingers for i in (_IDX[f"{f}_mcp"], _IDX[f"{f}_pip"])]
    base = np.array([0, 0, 0.5, 0, 0, 0])  # any fixed base: distances are invariant
    gap = 12.0 * hand.params.scale * hand.params.thickness  # mm
    p = pose.copy()

    def residual(ps: NDArray[np.float64]) -> NDArray[np.float64]:
        kp = hand.keypoints(hand.q(couple_exact(ps), base))
        target = kp[..., tips, :].mean(-2)
        return np.linalg.norm(kp[..., tt, :] - target, axis=-1) - gap

    eps = 1e-4
    for _ in range(30):
        trial = np.repeat(p[None], len(free) + 1, 0)
        trial[np.arange(1, len(free) + 1), free] += eps
        r = residual(trial)
        if abs(r[0]) < 0.5:
            break
        jac = (r[1:] - r[0]) / eps
        step = -r[0] * jac / (jac @ jac + 1e-2)
        p[free] += np.clip(step, -0.2, 0.2)
        p = couple_exact(p)
    return couple(p)


def couple_exact(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """Ranges, and DIP set to exactly 2/3 PIP (used while solving touches)."""
    p = np.clip(np.asarray(pose, dtype=np.float64), _LO, _HI)
    p[..., _DIP] = DIP_PIP_RATIO * p[..., _PIP]
    return np.clip(p, _LO, _HI)


def library(hand: HumanHand | None = None) -> dict[str, NDArray[np.float64]]:
    """Every named pose; with a subject's ``hand``, thumb touches are solved for its bones."""
    out = {}
    for name in POSE_NAMES:
        p = template(name)
        touch = _TEMPLATES[name][2]
        if hand is not None and touch:
            p = _touch(hand, p, touch)
        out[name] = p
    return out


def _neighbour_cov(n: int, sigma: float, rho: float) -> NDArray[np.float64]:
    i = np.arange(n)
    return sigma**2 * rho ** np.abs(i[:, None] - i[None, :])


_FINGER_CHOL = np.linalg.cholesky(_neighbour_cov(4, 0.25, 0.65))


def _correlated(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """(n, 4) per-finger deviations, neighbours correlated (rho 0.65, sigma 0.25)."""
    return rng.standard_normal((n, 4)) @ _FINGER_CHOL.T


def random_poses(
    rng: np.random.Generator,
    n: int,
    named: dict[str, NDArray[np.float64]] | None = None,
    template_fraction: float = 0.4,
) -> NDArray[np.float64]:
    """``n`` anatomically valid poses (n, 22) with correlated fingers.

    A fraction are named poses with correlated jitter; the rest come from a
    synergy model: a global flexion level, per-finger deviations correlated
    between neighbours, PIP/MCP ratios, spread that narrows as MCPs flex.
    """
    named = named if named is not None else library()
    names = list(named)
    u = rng.standard_normal
    g = rng.uniform(0.0, 1.0, (n, 1))
    flex = np.clip(g + _correlated(rng, n), 0.0, 1.0)
    p = np.zeros((n, len(ARTICULATION_JOINTS)))
    p[:, _MCP] = flex * FINGER_RANGES["mcp"][1] * rng.uniform(0.6, 1.0, (n, 4))
    p[:, _PIP] = flex * FINGER_RANGES["pip"][1] * rng.uniform(0.6, 1.0, (n, 4))
    p[:, _DIP] = DIP_PIP_RATIO * p[:, _PIP] + u((n, 4)) * DIP_TOLERANCE / 3
    spread = rng.uniform(-0.3, 1.0, (n, 1)) * np.array([1.0, 0.1, -0.6, -1.0]) * 15 * _D
    p[:, _ABD] = spread * (1 - 0.7 * p[:, _MCP] / FINGER_RANGES["mcp"][1]) + u((n, 4)) * 2 * _D
    thumb_lo = np.array([THUMB_RANGES[k][0] for k in THUMB_RANGES])
    thumb_hi = np.array([THUMB_RANGES[k][1] for k in THUMB_RANGES])
    tflex = np.clip(0.6 * g + 0.4 * rng.uniform(0, 1, (n, 1)), 0, 1)
    p[:, _THUMB[:2]] = rng.uniform(thumb_lo[:2], thumb_hi[:2], (n, 2))
    p[:, _THUMB[2:]] = thumb_lo[2:] + tflex * (thumb_hi[2:] - thumb_lo[2:]) * rng.uniform(
        0.5, 1.0, (n, 2)
    )
    # Named poses with jitter correlated across fingers.
    pick = rng.random(n) < template_fraction
    k = int(pick.sum())
    if k:
        base = np.stack([named[names[i]] for i in rng.integers(0, len(names), k)])
        jitter = _correlated(rng, k) * 0.3
        base[:, _MCP] += jitter
        base[:, _PIP] += jitter * 1.2
        base[:, _DIP] += jitter * 0.8
        base[:, _THUMB] += u((k, 4)) * 5 * _D
        base[:, _ABD] += u((k, 4)) * 2 * _D
        p[pick] = base
    p[:, 0] = u(n) * 8 * _D
    p[:, 1] = u(n) * 20 * _D
    return couple(p)


def min_jerk(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Minimum-jerk blend 0 -> 1 over t in [0, 1] (zero velocity and acceleration at the ends)."""
    t = np.clip(t, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t * t)


def pose_sequence(
    rng: np.random.Generator,
    duration_s: float,
    rate_hz: float = 30.0,
    named: dict[str, NDArray[np.float64]] | None = None,
    hold_s: tuple[float, float] = (0.3, 0.8),
    move_s: tuple[float, float] = (0.4, 1.2),
    keyframes: Sequence[str] | None = None,
) -> NDArray[np.float64]:
    """A smooth sequence (T, 22) at ``rate_hz``: holds and minimum-jerk moves between poses.

    Keyframes are the given names in order, else random named and random
    poses. Blends of valid poses stay valid (the constraints are convex).
    """
    if not (1.0 <= rate_hz <= 1000.0 and duration_s > 0):
        raise ValueError(f"pose_sequence: bad rate {rate_hz} Hz or duration {duration_s} s")
    named = named if named is not None else library()
    t_total = int(round(duration_s * rate_hz))
    out = np.empty((t_total, len(ARTICULATION_JOINTS)))

    def next_key(i: int) -> NDArray[np.float64]:
        if keyframes is not None:
            return named[keyframes[i % len(keyframes)]]
        return random_poses(rng, 1, named, template_fraction=0.6)[0]

    cur, i, t = next_key(0), 1, 0
    while t < t_total:
        hold = int(round(rng.uniform(*hold_s) * rate_hz))
        move = max(1, int(round(rng.uniform(*move_s) * rate_hz)))
        nxt = next_key(i)
        i += 1
        seg = np.concatenate([np.zeros(hold), min_jerk(np.arange(1, move + 1) / move)])
        seg = seg[: t_total - t]
        out[t : t + len(seg)] = cur + seg[:, None] * (nxt - cur)
        t += len(seg)
        cur = nxt
    return out
