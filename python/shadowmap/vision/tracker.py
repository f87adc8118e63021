"""Hand tracking for a stream of depth frames (the teleop loop's crop stage)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import Intrinsics
from .crop import DEFAULT_CROP, CropSpec, crop_depth, crop_window
from .locate import locate_hand
from .normalise import normalize_depth


def hand_crop(
    depth: ArrayLike, center_uvz: ArrayLike, intr: Intrinsics, spec: CropSpec = DEFAULT_CROP
) -> NDArray[np.float32]:
    """The network's input: the crop around ``center_uvz``, normalised (as dataset builds do)."""
    cut, _ = crop_depth(depth, center_uvz, intr, spec)
    return normalize_depth(cut, float(np.asarray(center_uvz)[2]), spec.cube[2])


class HandTracker:
    """Finds the hand in each frame of one camera and cuts its crop.

    A frame is searched first in a window of ``track_scale`` cubes around the
    previous frame's centre (0: never), then, if no hand is found there, in the
    whole frame, where dataset builds look. The previous centre is on the hand,
    so the arm still leaves that window first. A frame without a hand ends the
    track: the next one is searched whole. ``near``/``far``: the depth band the
    hand is looked for in, in the depth unit (mm). Settings are fixed once made.
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        crop: CropSpec = DEFAULT_CROP,
        near: float = 100.0,
        far: float = 1500.0,
        track_scale: float = 1.5,
    ) -> None:
        if not (np.isfinite(track_scale) and track_scale >= 0):
            raise ValueError(f"track_scale must be finite and >= 0, got {track_scale}")
        self.intrinsics, self.spec = intrinsics, crop
        self.near, self.far, self.track_scale = near, far, track_scale
        self._window = crop.scaled(track_scale) if track_scale > 0 else None  # once, not per frame
        self.centre: NDArray[np.float64] | None = None  # (u, v, z) of the last frame

    def reset(self) -> None:
        self.centre = None

    def locate(self, depth: NDArray) -> NDArray[np.float64] | None:
        """Hand centre (u, v, z) in ``depth`` (H, W), or None; updates the track."""
        intr, spec = self.intrinsics, self.spec
        c = None
        if self._window is not None and self.centre is not None:
            u0, v0, u1, v1 = crop_window(self.centre, intr, self._window)
            u0, v0 = max(int(u0), 0), max(int(v0), 0)
            u1, v1 = min(int(u1) + 1, depth.shape[1]), min(int(v1) + 1, depth.shape[0])
            if u1 > u0 and v1 > v0:
                win = intr.window(u0, v0, u1, v1)
                c = locate_hand(depth[v0:v1, u0:u1], win, spec, self.near, self.far)
                if c is not None:
                    c = c + np.array([u0, v0, 0.0])
        if c is None:
            c = locate_hand(depth, intr, spec, self.near, self.far)
        self.centre = c
        return c

    def crop(self, depth: NDArray) -> tuple[NDArray[np.float32], NDArray[np.float64]] | None:
        """(normalised crop (size, size), centre (u, v, z)) of the hand in ``depth``, or None."""
        c = self.locate(depth)
        if c is None:
            return None
        return hand_crop(depth, c, self.intrinsics, self.spec), c
