"""Hand crop geometry: the metric cube (DeepPrior++), its pixel window, the
crop itself, and where camera-frame keypoints land in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..spec import CROP
from .camera import Intrinsics


@dataclass(frozen=True)
class CropSpec:
    """A metric cube around the hand and the network resolution.

    ``cube`` is in the depth unit of the images it is used with; the default
    (``shadowmap.spec.CROP``) is ``CropSpec()`` for mm images and
    ``CropSpec().in_metres()`` for renders in metres.
    """

    cube: tuple[float, float, float] = (CROP.cube_mm,) * 3
    size: int = CROP.size

    def __post_init__(self) -> None:
        if len(self.cube) != 3 or not all(np.isfinite(c) and c > 0 for c in self.cube):
            raise ValueError(f"CropSpec.cube must be three positive sizes, got {self.cube}")
        if not 8 <= self.size <= 1024:
            raise ValueError(f"CropSpec.size must be in 8..1024, got {self.size}")

    def in_metres(self) -> CropSpec:
        return CropSpec(tuple(c / 1000.0 for c in self.cube), self.size)  # type: ignore[arg-type]

    def scaled(self, k: float, size: int | None = None) -> CropSpec:
        """The cube ``k`` times as large (a search window), at ``size`` (default: the same)."""
        cube = tuple(k * c for c in self.cube)
        return CropSpec(cube, self.size if size is None else size)  # type: ignore[arg-type]


#: The project's crop (``shadowmap.spec.CROP``: 250 mm cube, 100x100).
DEFAULT_CROP = CropSpec()


def crop_window(center_uvz: ArrayLike, intr: Intrinsics, spec: CropSpec) -> NDArray[np.float64]:
    """Pixel window (u0, v0, u1, v1) the cube covers at the centre's depth."""
    u, v, z = np.asarray(center_uvz, dtype=np.float64)
    if not (np.isfinite([u, v, z]).all() and z > 0):
        raise ValueError(f"crop centre must be finite with positive depth, got {(u, v, z)}")
    hu = spec.cube[0] / 2.0 * intr.fx / z
    hv = spec.cube[1] / 2.0 * intr.fy / z
    return np.array([u - hu, v - hv, u + hu, v + hv])


def crop_depth(
    depth: ArrayLike, center_uvz: ArrayLike, intr: Intrinsics, spec: CropSpec = DEFAULT_CROP
) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """Cuts the cube around ``center_uvz`` out of a full depth image.

    Returns the (size, size) crop, still in depth units (0 = background,
    outside the image too), and the 2x3 affine map from image pixels to crop
    pixels (for keypoints). Nearest-neighbour resampling: depth must not be
    blended across the hand's silhouette.
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth: expected a 2-D image, got shape {d.shape}")
    u0, v0, u1, v1 = crop_window(center_uvz, intr, spec)
    n = spec.size
    sx, sy = n / (u1 - u0), n / (v1 - v0)
    # Pixel i covers [i - 0.5, i + 0.5]; the window's edges map to the crop's.
    affine = np.array([[sx, 0.0, -u0 * sx - 0.5], [0.0, sy, -v0 * sy - 0.5]])
    out = cv2.warpAffine(
        d, affine, (n, n), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
    )
    return out, affine


def keypoint_center(keypoints: ArrayLike) -> NDArray[np.float64]:
    """Crop centre (..., 3) from BigHand keypoints (..., 21, 3): their mean, in their unit.

    The one definition used for real and synthetic hands alike.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.shape[-2:] != (21, 3):
        raise ValueError(f"keypoints: expected (..., 21, 3), got {kp.shape}")
    return kp.mean(-2)


def crop_from_keypoints(
    depth: ArrayLike, keypoints: ArrayLike, intr: Intrinsics, spec: CropSpec = DEFAULT_CROP
) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.float64]]:
    """Crop around :func:`keypoint_center` of (21, 3) camera-frame keypoints.

    Returns the crop (depth units, 0 = background), the 2x3 image-to-crop
    affine, and the centre (u, v, z) for :func:`normalize_depth`.
    """
    center = intr.project(keypoint_center(keypoints))
    crop, affine = crop_depth(depth, center, intr, spec)
    return crop, affine, center


def crop_pixels(
    keypoints: np.ndarray, centers: np.ndarray, cube_xy_mm: tuple[float, float], size: int
) -> np.ndarray:
    """(n, 21, 2) crop pixel coordinates (u, v) of camera-frame keypoints (n, 21, 3) mm.

    A crop pixel's offset from the crop centre is ``size*zc/cube`` times
    ``(x/z - xc/zc)`` (see :func:`shadowmap.vision.augment.augment_batch`);
    pixel i covers [i-0.5, i+0.5].
    """
    c = np.asarray(centers, np.float64)
    scale = size * c[:, 2:3, None] / np.asarray(cube_xy_mm, np.float64)
    return ((size - 1) / 2.0 + scale * view_ratios(keypoints, c)).astype(np.float32)


def crop_depths(keypoints: np.ndarray, centers: np.ndarray, cube_z_mm: float) -> np.ndarray:
    """(n, 21) keypoint depths in the crop's encoding, ``(z - zc) / (cube_z / 2)`` (unclipped)."""
    kp, c = np.asarray(keypoints, np.float64), np.asarray(centers, np.float64)
    return ((kp[..., 2] - c[:, 2:3]) / (cube_z_mm / 2.0)).astype(np.float32)


def view_ratios(keypoints: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """(n, 21, 2) ``x/z - xc/zc`` (and y): the crop offset up to the scale ``size*zc/cube``."""
    kp = np.asarray(keypoints, np.float64)
    c = np.asarray(centers, np.float64)
    return kp[..., :2] / kp[..., 2:3] - (c[:, :2] / c[:, 2:3])[:, None, :]
