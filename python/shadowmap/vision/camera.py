"""Pinhole intrinsics of depth sensors (camera frame), and the named sensors.

``Intrinsics`` is the camera-frame pinhole the crops are cut with; the posed
renderer camera is ``shadowmap.Camera`` (``_core``). Both map with
``project`` / ``back_project``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import spec
from .._core import Camera

#: Accepted focal lengths and largest |cx|, |cy| (pixels), as the Rust Camera.
FOCAL_RANGE = (1e-3, 1e8)
MAX_PRINCIPAL = 1e8


def _real(x: ArrayLike, what: str) -> NDArray[np.float64]:
    p = np.asarray(x)
    if np.iscomplexobj(p):
        raise TypeError(f"{what}: expected real values, got complex dtype {p.dtype}")
    return p.astype(np.float64, copy=False)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: ``u = cx + fx * x / z``, ``v = cy + fy * y / z``.

    fx, fy within ``FOCAL_RANGE``, |cx|, |cy| <= ``MAX_PRINCIPAL`` (pixels).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        lo, hi = FOCAL_RANGE
        for name in ("fx", "fy", "cx", "cy"):
            v = float(_real(getattr(self, name), f"Intrinsics.{name}"))
            if name in ("fx", "fy") and not lo <= v <= hi:
                raise ValueError(f"Intrinsics.{name} must be between {lo:g} and {hi:g}, got {v}")
            if name in ("cx", "cy") and not abs(v) <= MAX_PRINCIPAL:
                raise ValueError(f"Intrinsics.{name} must be finite, |{name}| <= 1e8, got {v}")
        if not (0 < self.width <= 16384 and 0 < self.height <= 16384):
            raise ValueError(f"Intrinsics: bad image size {self.width}x{self.height}")

    def project(self, xyz: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points (..., 3) to pixel coordinates and depth (..., 3) = (u, v, z).

        A point at or behind the camera plane (z <= 0) has no image: ValueError.
        NaN points give NaN (no hand found upstream).
        """
        p = _real(xyz, "Intrinsics.project")
        z = p[..., 2]
        behind = np.argwhere(z <= 0)
        if len(behind):
            i = tuple(behind[0])
            raise ValueError(
                f"Intrinsics.project: point {i} is at or behind the camera plane (z = {z[i]})"
            )
        return np.stack(
            [self.cx + self.fx * p[..., 0] / z, self.cy + self.fy * p[..., 1] / z, z], -1
        )

    def back_project(self, uvz: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates and depth (..., 3) back to camera-frame points (..., 3)."""
        p = _real(uvz, "Intrinsics.back_project")
        z = p[..., 2]
        return np.stack(
            [(p[..., 0] - self.cx) * z / self.fx, (p[..., 1] - self.cy) * z / self.fy, z], -1
        )

    def window(self, u0: int, v0: int, u1: int, v1: int) -> Intrinsics:
        """The camera of the pixel window [u0, u1) x [v0, v1): the principal point moves."""
        return replace(self, cx=self.cx - u0, cy=self.cy - v0, width=u1 - u0, height=v1 - v0)

    def camera(self, pose: ArrayLike | None = None, near: float = 0.05, far: float = 3.0) -> Camera:
        """The renderer camera with these intrinsics at ``pose`` (camera-to-root, 4x4;
        default: at the root)."""
        k = (self.fx, self.fy, self.cx, self.cy, self.width, self.height)
        return Camera(*k, pose=pose, near=near, far=far)

    @classmethod
    def of_camera(cls, camera: Camera) -> Intrinsics:
        """The intrinsics of a renderer camera."""
        return cls(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height)

    @classmethod
    def of(cls, name: str) -> Intrinsics:
        """The named sensor of ``shadowmap.spec.SENSORS``."""
        if name not in spec.SENSORS:
            raise ValueError(f"unknown sensor {name!r}; known: {sorted(spec.SENSORS)}")
        return cls(**spec.SENSORS[name]._asdict())


#: BigHand2.2M depth camera.
BIGHAND_INTRINSICS = Intrinsics.of("bighand")
#: TeachNet's simulated depth camera (the robot views' intrinsics).
TEACHNET_INTRINSICS = Intrinsics(**spec.TEACHNET._asdict())
