"""Depth sensor noise (docs/reference.md section 6) and background clutter, vectorised in numpy.

Depth is in mm, 0 = no data, any leading batch dimensions. The two presets:

- ``DepthNoise.structured_light()`` (Kinect v1 / SR300 class, BigHand's kind
  of sensor): axial sigma = a + b (z - z0)^2 with a = 1.2 mm, b = 1.9 mm/m^2,
  z0 = 0.4 m, plus the grazing-angle term of Nguyen et al. (2012)
  0.1 mm / sqrt(z[m]) * theta^2 / (pi/2 - theta)^2; lateral sigma 0.8 px;
  disparity quantised to 1/8 px with a 75 mm baseline.
- ``DepthNoise.active_stereo()`` (RealSense D400): axial RMS =
  z^2 * 0.08 px / (f * 50 mm); disparity step 1/32 px (our assumption, not
  from a datasheet); wider edge holes.

Both drop pixels at depth discontinuities (edge_dropout), optionally drop
random pixels (missing_rate).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..vision import Intrinsics


@dataclass(frozen=True)
class DepthNoise:
    """A depth sensor noise model; see the module doc for the presets' parameters."""

    kind: str = "structured_light"  # or "active_stereo"
    axial_mm: tuple[float, float, float] = (1.2, 1.9, 0.4)  # a [mm], b [mm/m^2], z0 [m]
    grazing_mm: float = 0.1  # Nguyen et al. angle term; 0 disables
    stereo_subpixel: float = 0.08  # px, RMS disparity error (active stereo)
    baseline_mm: float = 75.0
    disparity_step: float = 1.0 / 8.0  # px; 0 disables quantisation
    lateral_px: float = 0.8
    edge_threshold_mm: float = 15.0
    edge_dropout: float = 0.5
    edge_width_px: int = 1
    missing_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("structured_light", "active_stereo"):
            raise ValueError(f"DepthNoise.kind must be structured_light/active_stereo: {self.kind}")
        nonneg = {
            "grazing_mm": self.grazing_mm,
            "stereo_subpixel": self.stereo_subpixel,
            "disparity_step": self.disparity_step,
            "lateral_px": self.lateral_px,
            "edge_threshold_mm": self.edge_threshold_mm,
            "edge_width_px": self.edge_width_px,
            **{f"axial_mm[{i}]": v for i, v in enumerate(self.axial_mm)},
        }
        for name, v in nonneg.items():
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"DepthNoise.{name} must be finite and >= 0, got {v}")
        if not self.baseline_mm > 0:
            raise ValueError(f"DepthNoise.baseline_mm must be > 0, got {self.baseline_mm}")
        for name in ("edge_dropout", "missing_rate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"DepthNoise.{name} must be in [0, 1]")

    @staticmethod
    def structured_light(**kw: object) -> DepthNoise:
        return DepthNoise(**kw)  # type: ignore[arg-type]

    @staticmethod
    def active_stereo(**kw: object) -> DepthNoise:
        base: dict[str, object] = dict(
            kind="active_stereo",
            baseline_mm=50.0,
            disparity_step=1.0 / 32.0,
            grazing_mm=0.0,
            lateral_px=0.5,
            edge_dropout=0.7,
            edge_width_px=2,
        )
        return DepthNoise(**(base | kw))  # type: ignore[arg-type]

    def axial_sigma(
        self, z_mm: ArrayLike, focal_px: float, theta: ArrayLike | float = 0.0
    ) -> NDArray[np.float32]:
        """Axial noise sigma (mm) at depth ``z_mm`` and incidence angle ``theta`` (rad)."""
        z = np.asarray(z_mm, dtype=np.float32)
        if self.kind == "active_stereo":
            return z * z * np.float32(self.stereo_subpixel / (focal_px * self.baseline_mm))
        a, b, z0 = (np.float32(v) for v in self.axial_mm)
        dz = z * np.float32(1e-3) - z0
        s = a + b * dz * dz
        if self.grazing_mm:
            th = np.minimum(np.asarray(theta, dtype=np.float32), np.float32(np.deg2rad(80.0)))
            g = th / (np.float32(np.pi / 2) - th)
            s = s + np.float32(self.grazing_mm) / np.sqrt(np.maximum(z, 1.0) * 1e-3) * g * g
        return s

    def quantise(self, z_mm: ArrayLike, focal_px: float) -> NDArray[np.float32]:
        """Depth rounded to the nearest disparity level ``f * b / z`` (step ``disparity_step``)."""
        z = np.asarray(z_mm, dtype=np.float32)
        if not self.disparity_step:
            return z
        fb = np.float32(focal_px * self.baseline_mm)
        step = np.float32(self.disparity_step)
        valid = z > 0
        level = np.maximum(np.rint(fb / np.where(valid, z, 1.0) / step), 1.0) * step
        return np.where(valid, fb / level, 0.0).astype(np.float32)

    def apply(
        self,
        depth_mm: ArrayLike,
        rng: np.random.Generator | Sequence[np.random.Generator],
        focal_px: float,
        pixel_scale: ArrayLike = 1.0,
    ) -> NDArray[np.float32]:
        """Noisy copy of clean depth (..., H, W) in mm.

        ``rng``: one generator shared by all images, or one per image (image
        ``k`` then depends only on its own generator, whatever the batch).
        ``focal_px``: the sensor's focal length (disparity and noise live in
        sensor pixels); ``pixel_scale`` (scalar or per image): image pixels per
        sensor pixel (a crop rendered at another resolution), so lateral
        jitter and edge holes keep their physical size.
        """
        d = np.array(depth_mm, dtype=np.float32, copy=True)
        if d.ndim < 2:
            raise ValueError(f"depth: expected (..., H, W), got shape {d.shape}")
        flat = d.reshape((-1,) + d.shape[-2:])
        n = len(flat)
        rngs = [rng] * n if isinstance(rng, np.random.Generator) else list(rng)
        if len(rngs) != n:
            raise ValueError(f"rng: expected one generator or {n}, got {len(rngs)}")
        scale = np.broadcast_to(np.asarray(pixel_scale, dtype=np.float64), (n,))
        if not (np.isfinite(focal_px) and focal_px > 0 and (scale > 0).all()):
            raise ValueError(f"bad focal {focal_px} or pixel scale {pixel_scale}")
        d[~np.isfinite(d) | (d < 0)] = 0.0
        # One image at a time (measured faster than stacking them for OpenCV),
        # and only the bounding box of its data plus a margin wider than any
        # neighbourhood used: outside it there is nothing to change.
        for k in range(n):
            img = flat[k]
            rows, cols = np.flatnonzero(img.any(1)), np.flatnonzero(img.any(0))
            if rows.size == 0:
                continue
            m = 4
            box = (
                slice(max(rows[0] - m, 0), min(rows[-1] + m + 1, img.shape[0])),
                slice(max(cols[0] - m, 0), min(cols[-1] + m + 1, img.shape[1])),
            )
            img[box] = self._apply2d(img[box].copy(), rngs[k], focal_px, float(scale[k]))
        return d

    def _apply2d(self, d: NDArray[np.float32], rng, focal: float, scale: float) -> NDArray:
        edges = _edges(d, self.edge_threshold_mm)
        if self.lateral_px > 0:
            band = np.flatnonzero(cv2.dilate(edges.view(np.uint8), _CROSS, iterations=2))
            _jitter(d, band, rng, self.lateral_px * scale)
            edges = _edges(d, self.edge_threshold_mm)
        idx = np.flatnonzero(d > 0)
        z = d.reshape(-1)[idx]
        theta = 0.0
        if self.kind == "structured_light" and self.grazing_mm:
            theta = _incidence(d, idx, z, focal * scale, self.edge_threshold_mm)
        sigma = self.axial_sigma(z, focal, theta)
        z = np.maximum(z + rng.standard_normal(z.size, np.float32) * sigma, np.float32(1.0))
        d.reshape(-1)[idx] = self.quantise(z, focal)
        if self.edge_dropout > 0:
            # Holes keep their physical width; below one pixel, fewer of them.
            width = self.edge_width_px * scale
            grow = max(int(round(width)) - 1, 0)
            holes = cv2.dilate(edges.view(np.uint8), _CROSS, iterations=grow) if grow else edges
            cand = np.flatnonzero(holes)
            p = self.edge_dropout * min(width, 1.0)
            d.reshape(-1)[cand[rng.random(cand.size, np.float32) < p]] = 0.0
        if self.missing_rate > 0:
            d[rng.random(d.shape, np.float32) < self.missing_rate] = 0.0
        return d


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
_BIG = np.float32(1e9)


def _edges(d: NDArray[np.float32], threshold: float) -> NDArray[np.bool_]:
    """Pixels with data next to a jump larger than ``threshold`` (or next to no data)."""
    far = np.where(d > 0, d, _BIG)
    jump = (cv2.dilate(far, _CROSS) - far > threshold) | (far - cv2.erode(far, _CROSS) > threshold)
    return jump & (d > 0)


def _jitter(d: NDArray[np.float32], idx: NDArray[np.int64], rng, sigma: float) -> None:
    """Each pixel ``idx`` takes the value of a neighbour displaced by N(0, sigma) px, in place."""
    h, w = d.shape
    v, u = np.divmod(idx, w)
    dv = np.rint(rng.standard_normal(idx.size, np.float32) * sigma).astype(np.int64)
    du = np.rint(rng.standard_normal(idx.size, np.float32) * sigma).astype(np.int64)
    src = np.clip(v + dv, 0, h - 1) * w + np.clip(u + du, 0, w - 1)
    d.reshape(-1)[idx] = d.reshape(-1)[src]


_KX = np.array([[-0.5, 0.0, 0.5]], np.float32)


def _incidence(d, idx, z, focal_px: float, threshold: float) -> NDArray[np.float32]:
    """Angle between the view ray and the surface normal at pixels ``idx`` (0 across jumps)."""
    gx = cv2.filter2D(d, -1, _KX, borderType=cv2.BORDER_REPLICATE).reshape(-1)[idx]
    gy = cv2.filter2D(d, -1, _KX.T, borderType=cv2.BORDER_REPLICATE).reshape(-1)[idx]
    gx[np.abs(gx) > threshold] = 0.0
    gy[np.abs(gy) > threshold] = 0.0
    # Metric slope: depth change per pixel over the pixel's footprint z / f.
    return np.arctan(np.sqrt(gx * gx + gy * gy) * np.float32(focal_px) / z)


def _rays(intr: Intrinsics) -> NDArray[np.float64]:
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    return np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((1, 1))), -1)


def plane_depth(intr: Intrinsics, normal: ArrayLike, offset_mm: float) -> NDArray[np.float32]:
    """Depth (H, W) mm of the plane ``n . x = offset`` (camera frame, any ``n``), 0 behind."""
    n = np.asarray(normal, dtype=np.float64)
    denom = _rays(intr) @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        z = offset_mm / denom
    return np.where(np.isfinite(z) & (z > 0), z, 0.0).astype(np.float32)


def composite(front: NDArray[np.float32], back: NDArray[np.float32]) -> NDArray[np.float32]:
    """Nearest surface of two depth images (0 = nothing)."""
    f = np.where(front > 0, front, np.inf)
    b = np.where(back > 0, back, np.inf)
    z = np.minimum(f, b)
    return np.where(np.isfinite(z), z, 0.0).astype(np.float32)
