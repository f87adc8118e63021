"""The Shadow hand model and the project's joint-order conversions."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import HandModel
from .collision import CollisionMixin
from .spec import FINGERS, JOINT_NAMES, KEYPOINT_LINKS, KEYPOINT_NAMES
from .spec import TEACHNET_JOINTS as TEACHNET_JOINT_NAMES

__all__ = [
    "FINGERS",
    "JOINT_NAMES",
    "KEYPOINT_LINKS",
    "KEYPOINT_NAMES",
    "TEACHNET_JOINT_NAMES",
    "ShadowHand",
    "as_real",
    "from_teachnet",
    "to_teachnet",
]

_TEACHNET_INDEX = np.array([JOINT_NAMES.index(n) for n in TEACHNET_JOINT_NAMES])


def as_real(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as float64; complex input is a TypeError (NumPy's cast would drop
    the imaginary part with only a warning)."""
    a = np.asarray(x)
    if np.iscomplexobj(a):
        raise TypeError(f"{name}: expected real values, got complex dtype {a.dtype}")
    return a.astype(np.float64, copy=False)


class ShadowHand(CollisionMixin, HandModel):
    """The right Shadow Dexterous Hand.

    ``ShadowHand()`` loads the bundled URDF (primitive geometry);
    ``ShadowHand(urdf, package_paths=[...])`` loads any URDF file or XML text,
    e.g. the official sr_description with ``package://`` meshes.
    """

    def keypoints(self, q: ArrayLike, frame: str | None = "palm") -> NDArray[np.float64]:
        """The 20 keypoints (``KEYPOINT_NAMES`` order) in ``frame``: (..., 20, 3) m."""
        return self.link_positions(q, list(KEYPOINT_LINKS), frame=frame)


def to_teachnet(q: ArrayLike) -> NDArray[np.float64]:
    """Canonical (..., 24) joint vectors to TeachNet's (..., 22) order (wrist dropped)."""
    q = as_real(q, "q")
    if q.shape[-1:] != (len(JOINT_NAMES),):
        raise ValueError(f"q: expected last dimension {len(JOINT_NAMES)}, got shape {q.shape}")
    return q[..., _TEACHNET_INDEX]


def from_teachnet(q22: ArrayLike, wrist: tuple[float, float] = (0.0, 0.0)) -> NDArray[np.float64]:
    """TeachNet's (..., 22) order to canonical (..., 24); the wrist gets ``wrist``."""
    q22 = as_real(q22, "q")
    if q22.shape[-1:] != (len(TEACHNET_JOINT_NAMES),):
        raise ValueError(
            f"q: expected last dimension {len(TEACHNET_JOINT_NAMES)}, got shape {q22.shape}"
        )
    out = np.empty(q22.shape[:-1] + (len(JOINT_NAMES),))
    out[..., 0], out[..., 1] = as_real(wrist, "wrist")
    out[..., _TEACHNET_INDEX] = q22
    return out
