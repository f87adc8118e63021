"""A parametric human right hand with the BigHand 21-joint skeleton, as a URDF.

Every BigHand keypoint is the origin of a link of the same name (``Wrist``,
``IMCP``, ..., ``PTIP``), so forward kinematics gives BigHand keypoints
directly. The root link is the camera: a floating base (three prismatic, then
Z-Y-X revolute joints) places the forearm, so one camera at the root renders
many hand poses in one batched call. Palm frame (link ``Wrist``): origin at
the wrist keypoint, z toward the fingers, x toward the thumb, palm facing -y
(the Shadow hand's convention).

Bone lengths and ranges: docs/reference.md section 6 (Buryanov & Kotiuk 2010, adult
average). The wrist-to-knuckle layout and skin radii are our own estimates.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._core import HandModel
from ..spec import BIGHAND_FINGERS, BIGHAND_JOINTS

FINGERS = BIGHAND_FINGERS[:-1]  # index, middle, ring, little (pinky); the thumb is last
_THUMB_FIRST = (BIGHAND_FINGERS[-1], *FINGERS)  # BigHand's own order of the MCPs
_D = np.pi / 180.0

#: Bone lengths (mm): finger proximal / middle / distal + soft tip; thumb
#: metacarpal / proximal / distal + soft tip (keypoint to keypoint).
AVERAGE_BONES_MM: dict[str, tuple[float, ...]] = {
    "T": (46.2, 31.6, 21.7 + 5.7),
    "I": (39.8, 22.4, 15.8 + 3.8),
    "M": (44.6, 26.3, 17.4 + 4.0),
    "R": (41.4, 25.7, 17.3 + 4.0),
    "P": (32.6, 18.1, 16.0 + 3.7),
}
#: Finger metacarpal lengths (mm), carpometacarpal base to knuckle.
METACARPAL_MM = {"I": 68.1, "M": 64.6, "R": 58.0, "P": 53.7}
# Palm layout (mm, palm frame): metacarpal bases, knuckle x/y; thumb CMC.
_CMC_BASE = {
    "I": (10.0, 0.0, 22.0),
    "M": (1.0, 0.0, 22.0),
    "R": (-8.0, 0.0, 20.0),
    "P": (-16.0, 0.0, 18.0),
}
_MCP_XY = {"I": (25.0, -3.0), "M": (6.0, 0.0), "R": (-12.0, -2.0), "P": (-27.0, -6.0)}
_THUMB_CMC = (19.0, -10.0, 24.0)
_THUMB_REST_DIR = (16.0, -2.0, 36.0)  # adducted: beside the index metacarpal
# Skin radii (mm): finger proximal phalanx; middle/distal are fractions of it.
_FINGER_RADIUS = {"I": 9.0, "M": 9.2, "R": 8.6, "P": 7.8}
_MIDDLE_FRAC, _DISTAL_FRAC = 0.86, 0.78
_THUMB_RADII = (12.0, 9.5, 8.5)  # metacarpal (thenar), proximal, distal
_PALM_RADIUS = 11.0
_FINGER_LEAN = 1.0 / 3.0

#: Joint ranges (rad). Fingers: MCP abduction (+ toward the thumb), MCP, PIP,
#: DIP flexion. Thumb: CMC radial abduction, CMC anteposition, MCP, IP.
FINGER_RANGES = {
    "abd": (-15 * _D, 15 * _D),
    "mcp": (0.0, 90 * _D),
    "pip": (0.0, 110 * _D),
    "dip": (0.0, 90 * _D),
}
THUMB_RANGES = {
    "cmc_abd": (0.0, 63 * _D),
    "cmc_opp": (0.0, 61 * _D),
    "mcp": (-8 * _D, 60 * _D),
    "ip": (-12 * _D, 88 * _D),
}
WRIST_RANGES = {"dev": (-30 * _D, 20 * _D), "flex": (-70 * _D, 80 * _D)}  # + radial, + flexion
#: Axial pronation of the thumb metacarpal per unit anteposition (opposition).
THUMB_PRONATION = 0.6
#: Floating base: translation (m) then Z-Y-X Euler angles of the forearm in the camera frame.
BASE_JOINTS = ("base_tx", "base_ty", "base_tz", "base_rz", "base_ry", "base_rx")
_BASE_LIMITS = (
    (-2.0, 2.0),
    (-2.0, 2.0),
    (0.0, 4.0),
    (-np.pi, np.pi),
    (-np.pi, np.pi),
    (-np.pi, np.pi),
)

#: Articulation joints (after the base), in model order.
ARTICULATION_JOINTS: tuple[str, ...] = (
    ("W_dev", "W_flex")
    + tuple(f"{f}_{k}" for f in FINGERS for k in FINGER_RANGES)
    + tuple(f"T_{k}" for k in THUMB_RANGES)
)
#: BigHand skeleton bones as (parent, child) keypoint indices.
BIGHAND_BONES: tuple[tuple[int, int], ...] = tuple(
    (BIGHAND_JOINTS.index(a), BIGHAND_JOINTS.index(b))
    for f in _THUMB_FIRST
    for a, b in zip(
        ("Wrist", f"{f}MCP", f"{f}PIP", f"{f}DIP"),
        (f"{f}MCP", f"{f}PIP", f"{f}DIP", f"{f}TIP"),
        strict=True,
    )
)


@dataclass(frozen=True)
class HandParams:
    """One subject: overall scale, per-bone proportions, skin thickness.

    ``scale`` multiplies every length (hand lengths vary about +-10 %);
    ``bones`` are per-finger factors on the three phalanges (metacarpal for
    the thumb's first); ``palm`` scales palm width (x) and length (z);
    ``thickness`` scales skin radii.
    """

    scale: float = 1.0
    bones: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {f: (1.0, 1.0, 1.0) for f in AVERAGE_BONES_MM}
    )
    palm: tuple[float, float] = (1.0, 1.0)
    thickness: float = 1.0

    def __post_init__(self) -> None:
        vals = [self.scale, *self.palm, self.thickness, *np.ravel(list(self.bones.values()))]
        if set(self.bones) != set(AVERAGE_BONES_MM) or not all(
            np.isfinite(v) and 0.5 <= v <= 2.0 for v in vals
        ):
            raise ValueError(f"HandParams: factors must be finite in [0.5, 2], got {self}")

    @staticmethod
    def sample(rng: np.random.Generator) -> HandParams:
        """A random adult: scale U(0.9, 1.1), proportions and thickness about +-4-8 %."""
        bones = {f: tuple(np.clip(rng.normal(1.0, 0.04, 3), 0.88, 1.12)) for f in AVERAGE_BONES_MM}
        palm = tuple(np.clip(rng.normal(1.0, 0.04, 2), 0.88, 1.12))
        return HandParams(
            scale=float(rng.uniform(0.9, 1.1)),
            bones={f: tuple(float(x) for x in b) for f, b in bones.items()},  # type: ignore[misc]
            palm=(float(palm[0]), float(palm[1])),
            thickness=float(np.clip(rng.normal(1.0, 0.08), 0.8, 1.2)),
        )

    def with_scale(self, scale: float) -> HandParams:
        return replace(self, scale=scale)


def _frame_along(direction: ArrayLike, up: ArrayLike = (0.0, 1.0, 0.0)) -> NDArray[np.float64]:
    """Rotation whose z is ``direction`` and whose y is as close to ``up`` as possible."""
    z = np.asarray(direction, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(up, float) - np.dot(up, z) * z
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def _rpy(r: NDArray[np.float64]) -> tuple[float, float, float]:
    """URDF fixed-axis roll-pitch-yaw of a rotation matrix (R = Rz(y) Ry(p) Rx(r))."""
    pitch = np.arcsin(-np.clip(r[2, 0], -1.0, 1.0))
    return float(np.arctan2(r[2, 1], r[2, 2])), float(pitch), float(np.arctan2(r[1, 0], r[0, 0]))


def _f(v: ArrayLike) -> str:
    return " ".join(f"{x:.10g}" for x in np.ravel(v))


class _Urdf:
    def __init__(self, name: str) -> None:
        self.parts = [f'<?xml version="1.0"?>\n<robot name="{name}">']

    def link(self, name: str, shapes: list[str] = ()) -> None:  # type: ignore[assignment]
        body = "".join(f"<visual>{s}</visual><collision>{s}</collision>" for s in shapes)
        self.parts.append(f'<link name="{name}">{body}</link>')

    def joint(self, name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None,
              limits=None, mimic=None):  # fmt: skip
        s = f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        s += f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>'
        if axis is not None:
            s += f'<axis xyz="{_f(axis)}"/>'
        if limits is not None:
            s += f'<limit lower="{limits[0]:.9g}" upper="{limits[1]:.9g}" effort="1" velocity="1"/>'
        if mimic is not None:
            s += f'<mimic joint="{mimic[0]}" multiplier="{mimic[1]:.6g}" offset="0"/>'
        self.parts.append(s + "</joint>")

    def text(self) -> str:
        return "\n".join([*self.parts, "</robot>"])


def capsule(a: ArrayLike, b: ArrayLike, radius: float) -> str:
    """URDF capsule geometry whose straight part runs from ``a`` to ``b`` (link frame, m)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    up = (0.0, 1.0, 0.0) if abs(d[1]) < 0.9 * np.linalg.norm(d) else (1.0, 0.0, 0.0)
    rpy = _rpy(_frame_along(d, up))
    length = float(np.linalg.norm(d))
    return (
        f'<origin xyz="{_f((a + b) / 2)}" rpy="{_f(rpy)}"/>'
        f'<geometry><capsule radius="{radius:.10g}" length="{length:.10g}"/></geometry>'
    )


def box(center: ArrayLike, size: ArrayLike) -> str:
    return f'<origin xyz="{_f(center)}" rpy="0 0 0"/><geometry><box size="{_f(size)}"/></geometry>'


def palm_layout(p: HandParams) -> dict[str, NDArray[np.float64]]:
    """Palm-frame positions (m): metacarpal bases ``<F>base``, knuckles ``<F>MCP``, ``TMCP``."""
    s, (pw, pl) = p.scale / 1000.0, p.palm
    out: dict[str, NDArray[np.float64]] = {}
    for f in FINGERS:
        base = np.array(_CMC_BASE[f]) * (s * pw, s, s * pl)
        dx = (_MCP_XY[f][0] - _CMC_BASE[f][0]) * s * pw
        dy = _MCP_XY[f][1] * s
        length = METACARPAL_MM[f] * s * pl
        out[f + "base"] = base
        out[f + "MCP"] = base + (dx, dy, np.sqrt(length**2 - dx**2 - dy**2))
    out["TMCP"] = np.array(_THUMB_CMC) * (s * pw, s, s * pl)
    return out


def finger_rest_direction(lay: dict[str, NDArray[np.float64]], f: str) -> NDArray[np.float64]:
    """Palm-frame direction of a straight finger at zero abduction.

    The metacarpals fan out but fingers held together are nearly parallel:
    keep a third of the metacarpal's sideways lean.
    """
    d = (lay[f + "MCP"] - lay[f + "base"]) * (_FINGER_LEAN, 1.0, 1.0)
    return d / np.linalg.norm(d)


def bones_m(p: HandParams) -> dict[str, NDArray[np.float64]]:
    """Per finger the three keypoint-to-keypoint lengths (m) after the subject."""
    return {f: np.array(b) * p.bones[f] * p.scale / 1000.0 for f, b in AVERAGE_BONES_MM.items()}


def build_urdf(p: HandParams, name: str = "human_hand_right") -> str:
    """The URDF text of subject ``p`` (see the module doc for frames and names)."""
    u = _Urdf(name)
    s, th = p.scale / 1000.0, p.thickness
    lay, bones = palm_layout(p), bones_m(p)
    # Floating base: camera -> forearm.
    chain = ["camera", "_b1", "_b2", "_b3", "_b4", "_b5", "forearm"]
    u.link("camera")
    for i, (jn, lim) in enumerate(zip(BASE_JOINTS, _BASE_LIMITS, strict=True)):
        axis = np.eye(3)[i % 3] if i < 3 else np.eye(3)[2 - (i - 3)]
        kind = "prismatic" if i < 3 else "revolute"
        if i < 5:
            u.link(chain[i + 1])
        u.joint(jn, kind, chain[i], chain[i + 1], axis=axis, limits=lim)
    r_arm = 17.0 * s * th
    # To the elbow: in view the arm leaves the crop, as a real one does.
    arm = [capsule((x, 0, -15 * s), (x, 0, -270 * s), r_arm) for x in (-10 * s, 10 * s)]
    u.link("forearm", arm)
    u.link("_wrist_dev")
    u.joint(
        "W_dev", "revolute", "forearm", "_wrist_dev", axis=(0, 1, 0), limits=WRIST_RANGES["dev"]
    )
    # Palm: a capsule per metacarpal, a slab between them, the carpal heel.
    rp = _PALM_RADIUS * s * th
    palm = [capsule(lay[f + "base"], lay[f + "MCP"], rp) for f in FINGERS]
    x0, x1 = lay["PMCP"][0], lay["IMCP"][0]
    z0 = min(lay[f + "base"][2] for f in FINGERS)
    z1 = min(lay[f + "MCP"][2] for f in FINGERS)
    palm.append(box(((x0 + x1) / 2, -1.5 * s, (z0 + z1) / 2), (x1 - x0, 1.6 * rp, z1 - z0)))
    palm.append(capsule((-22 * s, -2 * s, 8 * s), (16 * s, -4 * s, 8 * s), 14 * s * th))
    u.link("Wrist", palm)
    u.joint(
        "W_flex", "revolute", "_wrist_dev", "Wrist", axis=(1, 0, 0), limits=WRIST_RANGES["flex"]
    )
    for f in FINGERS:
        r1 = _FINGER_RADIUS[f] * s * th
        radii = (r1, r1 * _MIDDLE_FRAC, r1 * _DISTAL_FRAC)
        l1, l2, l3 = bones[f]
        rest = _frame_along(finger_rest_direction(lay, f))
        u.link(f"_{f}abd")
        u.joint(f"{f}_abd", "revolute", "Wrist", f"_{f}abd", lay[f + "MCP"], _rpy(rest),
                (0, 1, 0), FINGER_RANGES["abd"])  # fmt: skip
        u.link(f"{f}MCP", [capsule((0, 0, 0), (0, 0, l1), radii[0])])
        u.joint(f"{f}_mcp", "revolute", f"_{f}abd", f"{f}MCP", axis=(1, 0, 0),
                limits=FINGER_RANGES["mcp"])  # fmt: skip
        u.link(f"{f}PIP", [capsule((0, 0, 0), (0, 0, l2), radii[1])])
        u.joint(f"{f}_pip", "revolute", f"{f}MCP", f"{f}PIP", (0, 0, l1), axis=(1, 0, 0),
                limits=FINGER_RANGES["pip"])  # fmt: skip
        # The distal capsule ends at the tip keypoint, not a radius beyond it.
        u.link(f"{f}DIP", [capsule((0, 0, 0), (0, 0, l3 - radii[2]), radii[2])])
        u.joint(f"{f}_dip", "revolute", f"{f}PIP", f"{f}DIP", (0, 0, l2), axis=(1, 0, 0),
                limits=FINGER_RANGES["dip"])  # fmt: skip
        u.link(f"{f}TIP")
        u.joint(f"{f}_tip", "fixed", f"{f}DIP", f"{f}TIP", (0, 0, l3))
    # Thumb: CMC abduction and anteposition (with coupled pronation), MCP, IP.
    t0, t1, t2 = bones["T"]
    rt = [r * s * th for r in _THUMB_RADII]
    rest = _frame_along(np.array(_THUMB_REST_DIR) * (p.palm[0], 1.0, p.palm[1]))
    u.link("_Tabd")
    u.joint("T_cmc_abd", "revolute", "Wrist", "_Tabd", lay["TMCP"], _rpy(rest), (0, 1, 0),
            THUMB_RANGES["cmc_abd"])  # fmt: skip
    u.link("_Topp")
    u.joint("T_cmc_opp", "revolute", "_Tabd", "_Topp", axis=(1, 0, 0),
            limits=THUMB_RANGES["cmc_opp"])  # fmt: skip
    u.link("TMCP", [capsule((-3 * s, -2 * s, 0), (0, 0, 0.75 * t0), rt[0])])
    pron = tuple(THUMB_PRONATION * v for v in THUMB_RANGES["cmc_opp"])
    u.joint("T_cmc_rot", "revolute", "_Topp", "TMCP", axis=(0, 0, 1), limits=pron,
            mimic=("T_cmc_opp", THUMB_PRONATION))  # fmt: skip
    u.link("TPIP", [capsule((0, 0, 0), (0, 0, t1), rt[1])])
    u.joint("T_mcp", "revolute", "TMCP", "TPIP", (0, 0, t0), axis=(0, -1, 0),
            limits=THUMB_RANGES["mcp"])  # fmt: skip
    u.link("TDIP", [capsule((0, 0, 0), (0, 0, t2 - rt[2]), rt[2])])
    u.joint("T_ip", "revolute", "TPIP", "TDIP", (0, 0, t1), axis=(0, -1, 0),
            limits=THUMB_RANGES["ip"])  # fmt: skip
    u.link("TTIP")
    u.joint("T_tip", "fixed", "TDIP", "TTIP", (0, 0, t2))
    return u.text()


def base_from_pose(rotation: ArrayLike, translation_m: ArrayLike) -> NDArray[np.float64]:
    """Base joint values (..., 6) that put the forearm frame at (R (..., 3, 3), t (..., 3) m)."""
    r = np.asarray(rotation, float)
    t = np.asarray(translation_m, float)
    ry = np.arcsin(-np.clip(r[..., 2, 0], -1.0, 1.0))
    rz = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    rx = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    return np.concatenate([t, np.stack([rz, ry, rx], -1)], -1)


class HumanHand:
    """A subject's hand: its URDF, the :class:`HandModel` built from it, and helpers.

    ``q`` vectors are in ``joint_names`` order: the six base joints then the
    articulation (``ARTICULATION_JOINTS``). Keypoints come out in BigHand
    form: (..., 21, 3) mm in the root (camera) frame.
    """

    def __init__(self, params: HandParams | None = None) -> None:
        self.params = params if params is not None else HandParams()
        self.urdf = build_urdf(self.params)
        self.model = HandModel(self.urdf)
        self.joint_names: tuple[str, ...] = tuple(self.model.joint_names)
        want = BASE_JOINTS + ARTICULATION_JOINTS
        if sorted(want) != sorted(self.joint_names):
            raise RuntimeError(f"human hand URDF joints {self.joint_names} != {want}")
        self._base = np.array([self.joint_names.index(n) for n in BASE_JOINTS])
        self._art = np.array([self.joint_names.index(n) for n in ARTICULATION_JOINTS])
        self.lower = np.asarray(self.model.lower)
        self.upper = np.asarray(self.model.upper)

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def articulation_lower(self) -> NDArray[np.float64]:
        return self.lower[self._art]

    @property
    def articulation_upper(self) -> NDArray[np.float64]:
        return self.upper[self._art]

    def q(self, articulation: ArrayLike, base: ArrayLike) -> NDArray[np.float64]:
        """Full joint vectors (..., dof) from articulation (..., 22) and base (..., 6)."""
        a = np.asarray(articulation, float)
        b = np.asarray(base, float)
        if a.shape[-1] != len(ARTICULATION_JOINTS) or b.shape[-1] != len(BASE_JOINTS):
            raise ValueError(
                f"articulation (..., 22) and base (..., 6) expected, got {a.shape}, {b.shape}"
            )
        lead = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
        out = np.empty(lead + (self.dof,))
        out[..., self._art] = a
        out[..., self._base] = b
        return out

    def articulation(self, q: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(q, float)[..., self._art]

    def keypoints(self, q: ArrayLike) -> NDArray[np.float64]:
        """BigHand keypoints (..., 21, 3) in mm, camera (root) frame."""
        return self.model.link_positions(q, list(BIGHAND_JOINTS)) * 1000.0

    @cached_property
    def bone_lengths_mm(self) -> NDArray[np.float64]:
        """The claimed length (mm) of each of ``BIGHAND_BONES`` for this subject."""
        lay, bones = palm_layout(self.params), bones_m(self.params)
        out = []
        for f in _THUMB_FIRST:
            out.append(np.linalg.norm(lay[f + "MCP"]))
            out.extend(bones[f])
        return np.array(out) * 1000.0
