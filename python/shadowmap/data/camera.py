"""Pinhole intrinsics of depth sensors, and the BigHand2.2M camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: ``u = cx + fx * x / z``, ``v = cy + fy * y / z``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Intrinsics.{name} must be positive and finite, got {v}")
        if not (np.isfinite(self.cx) and np.isfinite(self.cy)):
            raise ValueError("Intrinsics.cx/cy must be finite")
        if not (0 < self.width <= 16384 and 0 < self.height <= 16384):
            raise ValueError(f"Intrinsics: bad image size {self.width}x{self.height}")

    def project(self, xyz: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points (..., 3) to pixel coordinates and depth (..., 3) = (u, v, z)."""
        p = np.asarray(xyz, dtype=np.float64)
        z = p[..., 2]
        return np.stack(
            [self.cx + self.fx * p[..., 0] / z, self.cy + self.fy * p[..., 1] / z, z], -1
        )

    def backproject(self, uvz: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates and depth (..., 3) back to camera-frame points (..., 3)."""
        p = np.asarray(uvz, dtype=np.float64)
        z = p[..., 2]
        return np.stack(
            [(p[..., 0] - self.cx) * z / self.fx, (p[..., 1] - self.cy) * z / self.fy, z], -1
        )


#: BigHand2.2M depth camera (REFERENCE section 4).
BIGHAND_INTRINSICS = Intrinsics(
    fx=475.065948, fy=475.065857, cx=315.944855, cy=245.287079, width=640, height=480
)
