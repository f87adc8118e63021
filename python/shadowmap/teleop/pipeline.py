"""One frame through crop -> network -> safety guard, in the loop's stages thread."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from shadowmap.vision import HandTracker

from .predictor import Predictor
from .safety import SafetyGuard
from .sources import Frame


class Pipeline:
    """``clock()`` is the guard's time; ``verify(q, t)`` checks a result against the last
    command sent. ``errors`` counts consecutive network failures."""

    def __init__(
        self, source, predictor: Predictor, guard: SafetyGuard, opt, clock, verify
    ) -> None:
        self.source, self.predictor, self.guard, self.opt = source, predictor, guard, opt
        self.clock, self.verify = clock, verify
        scale = opt.track_scale if opt.track_scale > 0 else 0.0  # <= 0: no tracking window
        self.tracker = HandTracker(source.intrinsics, opt.crop, opt.near, opt.far, scale)
        self.errors = 0

    def __call__(self, frame: Frame, mark: Callable[[str], None]) -> tuple:
        """(verdict, t, frame, crop, raw, times, (prev, violations)); ``mark`` names each stage."""
        times: dict[str, float] = {}
        mark("crop")
        t0 = time.perf_counter()
        crop, uvz, raw, reason = None, None, None, ""
        depth = self.check(frame)
        # the array read once here is what the loop thread records: no user code there
        frame = replace(
            frame, depth=np.zeros((0, 0), np.uint16) if isinstance(depth, str) else depth
        )
        if isinstance(depth, str):
            reason = depth
        else:
            try:
                found = self.tracker.crop(depth)
                if found is None:
                    reason = "hand lost (no hand-sized object in range)"
                else:
                    crop, uvz = found
            except Exception as e:  # noqa: BLE001
                reason = f"crop failed ({type(e).__name__}: {e})"
        t1 = time.perf_counter()
        times["crop"] = t1 - t0
        if crop is not None:
            mark("inference")
            try:
                if getattr(self.predictor, "takes_center", False):  # mm, camera frame
                    raw = self.predictor.predict(crop, self.tracker.intrinsics.back_project(uvz))
                else:
                    raw = self.predictor.predict(crop)
                self.errors = 0
            except Exception as e:  # noqa: BLE001
                self.errors += 1
                reason = f"network failed ({type(e).__name__}: {e})"
            times["inference"] = time.perf_counter() - t1
        mark("filter")
        t = self.clock()
        ts = time.perf_counter()
        if raw is not None:
            try:
                v = self.guard.step(raw, t)
            except Exception as e:  # noqa: BLE001
                v = self.guard.hold(t, f"safety check failed ({type(e).__name__}: {e})")
        else:
            v = self.guard.hold(t, reason)
        times["filter"] = time.perf_counter() - ts
        # checked here, so a hanging collision checker is the watchdog's, not the loop's
        return v, t, frame, crop, raw, times, self.verify(v.q, t)

    def check(self, frame: Frame) -> NDArray | str:
        """The frame's depth, or why it is unusable."""
        if getattr(frame, "error", ""):
            return f"bad frame ({frame.error})"
        try:
            d = np.asarray(frame.depth)
        except Exception as e:  # noqa: BLE001
            return f"bad frame (not an array: {e})"
        intr = self.source.intrinsics
        if d.ndim != 2 or d.shape != (intr.height, intr.width):
            return f"bad frame (shape {d.shape}, camera is {intr.height}x{intr.width})"
        if not (d.dtype.kind == "f" or (d.dtype.kind in "ui" and d.dtype.itemsize >= 2)):
            return f"bad frame (dtype {d.dtype}; expected 16-bit integer or float depth in mm)"
        return d
