"""Camera sets, named poses and image output for the depth renderer.

Rendering itself is ``hand.render_depth(q, cameras, ...)`` (Rust, parallel,
GIL released). Cameras are OpenCV-style (x right, y down, z forward) with
poses camera-to-root in the hand's root frame; depth is z along the optical
axis in metres, 0 where nothing is hit. One call returns at most 2 GiB of
images; a larger batch raises ShadowmapError saying how to split it.

Camera-set files are JSON (see ``assets/cameras/teachnet.json``)::

    {"format": "shadowmap-cameras", "version": 1,
     "intrinsics": {"fx": .., "fy": .., "cx": .., "cy": .., "width": .., "height": ..},
     "near": 0.05, "far": 3.0,
     "views": [{"name": "a", "gazebo": {"xyz": [..], "rpy": [..]}},
               {"name": "b", "pose": [[4x4 camera-to-root]], "intrinsics": {...}}]}

Per-view ``intrinsics``/``near``/``far`` override the file's defaults.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import spec
from ._core import Camera, render_shapes
from .hand import JOINT_NAMES, KEYPOINT_LINKS, as_real

__all__ = [
    "GESTURES",
    "Camera",
    "camera_set",
    "cameras_from_dict",
    "cameras_to_dict",
    "contact_sheet",
    "depth_preview",
    "gesture",
    "hand_center",
    "load_cameras",
    "look_at",
    "random_views",
    "render_shapes",
    "save_cameras",
    "save_depth_png",
    "teachnet_views",
]

_FORMAT = "shadowmap-cameras"
_INTRINSICS = ("fx", "fy", "cx", "cy", "width", "height")


def cameras_from_dict(data: Mapping[str, Any]) -> list[Camera]:
    """Cameras from a parsed camera-set document (format in the module docstring)."""
    if data.get("format") != _FORMAT:
        raise ValueError(f"camera set: 'format' must be {_FORMAT!r}, got {data.get('format')!r}")
    views = data.get("views")
    if not isinstance(views, list) or not views:
        raise ValueError("camera set: 'views' must be a non-empty list")
    cams = []
    for i, view in enumerate(views):
        where = f"camera set view {i} ({view.get('name', 'unnamed')})"
        k = {**data.get("intrinsics", {}), **view.get("intrinsics", {})}
        missing = [n for n in _INTRINSICS if n not in k]
        if missing:
            raise ValueError(f"{where}: intrinsics lack {missing}")
        kw = {n: k[n] for n in _INTRINSICS}
        kw["near"] = view.get("near", data.get("near", 0.05))
        kw["far"] = view.get("far", data.get("far", 3.0))
        try:
            if "gazebo" in view:
                g = view["gazebo"]
                cams.append(Camera.from_gazebo(g["xyz"], g["rpy"], **kw))
            elif "pose" in view:
                cams.append(Camera(pose=as_real(view["pose"], "pose"), **kw))
            else:
                raise ValueError("needs a 'gazebo' or a 'pose' entry")
        except (KeyError, ValueError, TypeError) as e:
            raise ValueError(f"{where}: {e}") from e
    return cams


def cameras_to_dict(cameras: Sequence[Camera], names: Sequence[str] | None = None) -> dict:
    """A camera-set document with one explicit pose and intrinsics per view."""
    names = list(names) if names is not None else [f"view{i}" for i in range(len(cameras))]
    if len(names) != len(cameras):
        raise ValueError(f"{len(names)} names for {len(cameras)} cameras")
    views = [
        {
            "name": n,
            "pose": c.pose.tolist(),
            "intrinsics": {k: getattr(c, k) for k in _INTRINSICS},
            "near": c.near,
            "far": c.far,
        }
        for n, c in zip(names, cameras, strict=True)
    ]
    return {"format": _FORMAT, "version": 1, "views": views}


def load_cameras(path: str | Path) -> list[Camera]:
    """Cameras from a camera-set JSON file."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"camera set {path}: {e}") from e
    return cameras_from_dict(data)


def save_cameras(path: str | Path, cameras: Sequence[Camera], names=None) -> None:
    Path(path).write_text(json.dumps(cameras_to_dict(cameras, names), indent=1))


def camera_set(name: str) -> list[Camera]:
    """The cameras of a named set of ``shadowmap.spec.CAMERA_SETS``."""
    return cameras_from_dict(spec.camera_set(name))


def teachnet_views() -> list[Camera]:
    """TeachNet's nine depth cameras (640x480), from the shipped camera set."""
    return camera_set("teachnet")


def look_at(
    eye: ArrayLike,
    target: ArrayLike,
    up: ArrayLike = (0.0, 0.0, 1.0),
    **camera: Any,
) -> Camera:
    """A camera at ``eye`` looking at ``target`` with ``up`` pointing up in the image.

    ``camera``: Camera arguments (fx, fy, cx, cy, width, height, near, far);
    TeachNet's intrinsics by default.
    """
    eye, target, up = (as_real(a, n) for a, n in ((eye, "eye"), (target, "target"), (up, "up")))
    z = target - eye
    if not np.isfinite(z).all() or np.linalg.norm(z) < 1e-9:
        raise ValueError(f"look_at: eye {eye} and target {target} must differ and be finite")
    z /= np.linalg.norm(z)
    x = np.cross(-up, z)  # image y points down, so "up" is -y; x = y cross z
    if np.linalg.norm(x) < 1e-6:
        # Looking along up: any perpendicular will do.
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(z, x), z, eye
    kw = {**_teachnet_intrinsics(), **camera}
    return Camera(pose=pose, **kw)


def random_views(
    n: int,
    center: ArrayLike = (0.0, -0.01, 0.33),
    radius: tuple[float, float] = (0.4, 0.6),
    rng: np.random.Generator | int | None = None,
    palm_side: bool = True,
    **camera: Any,
) -> list[Camera]:
    """``n`` cameras uniformly on a spherical shell around ``center``, looking at it.

    ``palm_side`` keeps them on the palm's side (root y < centre y), where the
    TeachNet views are; ``camera`` as in :func:`look_at`.
    """
    rng = np.random.default_rng(rng)
    lo, hi = radius
    if not (0 < lo <= hi and np.isfinite(hi)):
        raise ValueError(f"random_views: radius range must satisfy 0 < lo <= hi, got {radius}")
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if palm_side:
        d[:, 1] = -np.abs(d[:, 1])
    # Uniform in volume between the two radii.
    r = np.cbrt(rng.uniform(lo**3, hi**3, size=n))
    c = as_real(center, "center")
    return [look_at(c + ri * di, c, **camera) for ri, di in zip(r, d, strict=True)]


def _teachnet_intrinsics() -> dict:
    data = spec.camera_set("teachnet")
    return {**spec.TEACHNET._asdict(), "near": data["near"], "far": data["far"]}


#: Named poses as joint values (rad); joints not named are 0. Clamped to
#: the model's limits by :func:`gesture`.
GESTURES: dict[str, dict[str, float]] = {
    "zero": {},
    "fist": {
        **{
            f"{f}J{j}": v
            for f in ("FF", "MF", "RF", "LF")
            for j, v in ((3, 1.45), (2, 1.5), (1, 1.0))
        },
        "THJ5": 0.6,
        "THJ4": 1.1,
        "THJ2": 0.5,
        "THJ1": 0.9,
    },
    "point": {
        **{f"{f}J{j}": v for f in ("MF", "RF", "LF") for j, v in ((3, 1.45), (2, 1.5), (1, 1.0))},
        "THJ5": 0.6,
        "THJ4": 1.1,
        "THJ1": 0.9,
    },
    "spread": {"FFJ4": -0.3, "MFJ4": -0.1, "RFJ4": -0.2, "LFJ4": -0.3, "THJ4": 0.6},
}


def gesture(name: str, hand) -> NDArray[np.float64]:
    """Joint vector (canonical order) of a named pose, clamped to ``hand``'s limits."""
    if name not in GESTURES:
        raise ValueError(f"unknown gesture {name!r}; known: {sorted(GESTURES)}")
    q = np.zeros(len(JOINT_NAMES))
    for joint, v in GESTURES[name].items():
        q[JOINT_NAMES.index(joint)] = v
    return np.clip(q, hand.lower, hand.upper)


def hand_center(hand, q: ArrayLike) -> NDArray[np.float64]:
    """A crop centre (..., 3) in the root frame: the mean of the palm origin
    and the 20 keypoints (finger joints and tips)."""
    pts = hand.link_positions(q, ["palm", *KEYPOINT_LINKS])
    return pts.mean(axis=-2)


def save_depth_png(path: str | Path, depth: ArrayLike) -> None:
    """Writes a depth image as 16-bit PNG in millimetres, 0 = no data (BigHand's format).

    ``depth``: float metres (as rendered) or uint16 millimetres.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueError(f"save_depth_png: expected one (H, W) image, got shape {d.shape}")
    if d.dtype != np.uint16:
        if not np.issubdtype(d.dtype, np.floating):
            raise ValueError(f"save_depth_png: expected float metres or uint16 mm, got {d.dtype}")
        d = np.where(np.isfinite(d), d, 0.0)
        d = np.clip(np.round(d * 1000.0), 0, 65535).astype(np.uint16)
    if not cv2.imwrite(str(path), d):
        raise OSError(f"save_depth_png: could not write {path}")


def depth_preview(depth: ArrayLike, near: float | None = None, far: float | None = None):
    """Colour-mapped BGR uint8 preview: near red to far blue, background black."""
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth_preview: expected one (H, W) image, got shape {d.shape}")
    valid = (d > 0) & np.isfinite(d)
    out = np.zeros(d.shape + (3,), np.uint8)
    if not valid.any():
        return out
    lo = float(d[valid].min()) if near is None else near
    hi = float(d[valid].max()) if far is None else far
    t = np.clip((d - lo) / max(hi - lo, 1e-6), 0.0, 1.0)
    grey = (255 * (1.0 - t)).astype(np.uint8)  # near = high = red in TURBO
    colour = cv2.applyColorMap(grey, cv2.COLORMAP_TURBO)
    out[valid] = colour[valid]
    return out


def contact_sheet(images: Sequence[ArrayLike], cols: int = 3, titles=None, gap: int = 4):
    """Tiles BGR (or depth, previewed) images of one size into one BGR image."""
    if not images:
        raise ValueError("contact_sheet: no images")
    tiles = [np.asarray(i) for i in images]
    tiles = [depth_preview(t) if t.ndim == 2 else t for t in tiles]
    h, w = tiles[0].shape[:2]
    if any(t.shape[:2] != (h, w) for t in tiles):
        raise ValueError("contact_sheet: images differ in size")
    rows = -(-len(tiles) // cols)
    sheet = np.full((rows * (h + gap) + gap, cols * (w + gap) + gap, 3), 40, np.uint8)
    for i, t in enumerate(tiles):
        y, x = gap + (i // cols) * (h + gap), gap + (i % cols) * (w + gap)
        sheet[y : y + h, x : x + w] = t
        if titles is not None:
            scale = max(0.25, w / 1280)
            cv2.putText(
                sheet, str(titles[i]), (x + 4, y + int(32 * scale)), 0, scale, (255,) * 3, 1
            )
    return sheet
