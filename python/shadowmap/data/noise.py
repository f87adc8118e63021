"""Depth sensor noise (REFERENCE section 6) and background clutter, vectorised in numpy.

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

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import Intrinsics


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
    ) -> NDArray[np.float64]:
        """Axial noise sigma (mm) at depth ``z_mm`` and incidence angle ``theta`` (rad)."""
        z = np.asarray(z_mm, dtype=np.float64)
        if self.kind == "active_stereo":
            return z * z * self.stereo_subpixel / (focal_px * self.baseline_mm)
        a, b, z0 = self.axial_mm
        s = a + b * (z / 1000.0 - z0) ** 2
        th = np.minimum(np.asarray(theta, dtype=np.float64), np.deg2rad(80.0))
        if self.grazing_mm:
            s = (
                s
                + self.grazing_mm
                / np.sqrt(np.maximum(z, 1.0) / 1000.0)
                * th**2
                / (np.pi / 2 - th) ** 2
            )
        return s

    def quantise(self, z_mm: NDArray[np.float32], focal_px: float) -> NDArray[np.float32]:
        """Depth rounded to the nearest disparity level ``f * b / z`` (step ``disparity_step``)."""
        if not self.disparity_step:
            return z_mm
        fb = focal_px * self.baseline_mm
        valid = z_mm > 0
        disp = np.where(valid, fb / np.where(valid, z_mm, 1.0), 0.0)
        level = np.maximum(np.round(disp / self.disparity_step), 1.0) * self.disparity_step
        return np.where(valid, fb / level, 0.0).astype(np.float32)

    def apply(
        self,
        depth_mm: ArrayLike,
        rng: np.random.Generator,
        focal_px: float,
        pixel_scale: float = 1.0,
    ) -> NDArray[np.float32]:
        """Noisy copy of clean depth (..., H, W) in mm.

        ``focal_px``: the sensor's focal length (disparity and noise live in
        sensor pixels); ``pixel_scale``: image pixels per sensor pixel (a
        crop rendered at another resolution), so lateral jitter and edge
        widths keep their physical size.
        """
        d = np.array(depth_mm, dtype=np.float32, copy=True)
        if d.ndim < 2:
            raise ValueError(f"depth: expected (..., H, W), got shape {d.shape}")
        if not (np.isfinite(focal_px) and focal_px > 0 and pixel_scale > 0):
            raise ValueError(f"bad focal {focal_px} or pixel scale {pixel_scale}")
        d[~np.isfinite(d) | (d < 0)] = 0.0
        shape = d.shape
        d = d.reshape((-1,) + shape[-2:])
        edges = _edges(d, self.edge_threshold_mm)
        if self.lateral_px > 0:
            d = _jitter(d, _dilate(edges, 2), rng, self.lateral_px * pixel_scale)
            edges = _edges(d, self.edge_threshold_mm)
        valid = d > 0
        theta = _incidence(d, valid, focal_px * pixel_scale, self.edge_threshold_mm)
        z = d[valid]
        sigma = self.axial_sigma(z, focal_px, theta[valid])
        d[valid] = np.maximum(z + rng.standard_normal(z.shape, np.float32) * sigma, 1.0)
        d = self.quantise(d, focal_px)
        if self.edge_dropout > 0:
            width = max(1, int(round(self.edge_width_px * pixel_scale)))
            near = _dilate(edges, width - 1) if width > 1 else edges
            idx = np.flatnonzero(near)
            drop = idx[rng.random(idx.size) < self.edge_dropout]
            d.reshape(-1)[drop] = 0.0
        if self.missing_rate > 0:
            d[rng.random(d.shape) < self.missing_rate] = 0.0
        return d.reshape(shape)


def _shifted(d: NDArray, dv: int, du: int) -> NDArray:
    """d shifted by (dv, du) with edge replication (no wrap-around)."""
    out = np.empty_like(d)
    h, w = d.shape[-2:]
    sv, tv = (slice(dv, h), slice(0, h - dv)) if dv >= 0 else (slice(0, h + dv), slice(-dv, h))
    su, tu = (slice(du, w), slice(0, w - du)) if du >= 0 else (slice(0, w + du), slice(-du, w))
    out[..., tv, tu] = d[..., sv, su]
    if dv > 0:
        out[..., h - dv :, :] = out[..., h - dv - 1 : h - dv, :]
    elif dv < 0:
        out[..., :-dv, :] = out[..., -dv : -dv + 1, :]
    if du > 0:
        out[..., :, w - du :] = out[..., :, w - du - 1 : w - du]
    elif du < 0:
        out[..., :, :-du] = out[..., :, -du : -du + 1]
    return out


def _edges(d: NDArray[np.float32], threshold: float) -> NDArray[np.bool_]:
    """Pixels with data next to a jump larger than ``threshold`` (or next to no data)."""
    valid = d > 0
    far = np.where(valid, d, np.float32(1e9))
    e = np.zeros(d.shape, bool)
    for dv, du in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        e |= np.abs(_shifted(far, dv, du) - far) > threshold
    return e & valid


def _dilate(m: NDArray[np.bool_], r: int) -> NDArray[np.bool_]:
    out = m.copy()
    for _ in range(r):
        grown = out.copy()
        for dv, du in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            grown |= _shifted(out, dv, du)
        out = grown
    return out


def _jitter(
    d: NDArray[np.float32], where: NDArray[np.bool_], rng: np.random.Generator, sigma: float
) -> NDArray[np.float32]:
    """Each selected pixel takes the value of a neighbour displaced by N(0, sigma) px."""
    n, h, w = d.shape
    b, v, u = np.nonzero(where)
    dv = np.rint(rng.standard_normal(v.size) * sigma).astype(np.int64)
    du = np.rint(rng.standard_normal(u.size) * sigma).astype(np.int64)
    out = d.copy()
    out[b, v, u] = d[b, np.clip(v + dv, 0, h - 1), np.clip(u + du, 0, w - 1)]
    return out


def _incidence(
    d: NDArray[np.float32], valid: NDArray[np.bool_], focal_px: float, threshold: float
) -> NDArray[np.float32]:
    """Angle between view ray and surface normal from central differences (0 at jumps)."""
    dz = []
    for a, b in (((0, 1), (0, -1)), ((1, 0), (-1, 0))):
        diff = (_shifted(d, *a) - _shifted(d, *b)) / 2
        diff[np.abs(diff) > threshold] = 0.0
        dz.append(diff)
    # Metric slope: depth change per pixel over the pixel's footprint z / f.
    z = np.where(valid, d, 1.0)
    slope = np.sqrt(dz[0] ** 2 + dz[1] ** 2) * focal_px / z
    return np.where(valid, np.arctan(slope), 0.0).astype(np.float32)


def _rays(intr: Intrinsics) -> NDArray[np.float64]:
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    return np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((1, 1))), -1)


def plane_depth(intr: Intrinsics, normal: ArrayLike, offset_mm: float) -> NDArray[np.float32]:
    """Depth (H, W) mm of the plane ``n . x = offset`` (camera frame), 0 where not in front."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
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
