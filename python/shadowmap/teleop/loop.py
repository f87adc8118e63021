"""The teleoperation loop: frame -> crop -> network -> safety guard -> sinks.

Whatever happens (lost hand, bad or missing frames, a failing network, a
sink that raises or blocks) the loop either keeps sending the last safe pose
and says why, or stops cleanly with a message. Every command passes the
invariant check (finite, in limits, coupled, under the velocity limit,
collision-free) before any sink sees it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import IO

import numpy as np
from numpy.typing import NDArray

from shadowmap.data.crop import DEFAULT_CROP, CropSpec, crop_depth, locate_hand, normalize_depth

from .predictor import Predictor
from .record import Recorder
from .safety import SafetyGuard, Verdict
from .sinks import Command, Sink
from .sources import Frame, Source
from .stats import STAGES, JointErrors, Ring, Summary
from .workers import END, Capture, SinkWorker, SourceError


@dataclass
class LoopOptions:
    crop: CropSpec = DEFAULT_CROP
    near: float = 100.0  # mm: depth band in which to look for the hand
    far: float = 1500.0
    stall_timeout: float = 0.25  # s without a frame: hold and say so
    give_up_after: float = 10.0  # s without a frame: stop
    max_predictor_errors: int = 100  # consecutive failures before stopping
    max_sink_errors: int = 50
    sink_block_warn: float = 0.5  # s inside one send before saying the sink blocks
    # Search the hand within this many cubes of the last centre (0: off). The
    # last centre is on the hand, so the arm still leaves this window first.
    track_scale: float = 1.5
    live: bool | None = None  # drop old frames when behind; default: the source's ``live``
    # GIL hand-over interval while running (Python's default 5 ms adds up to that much
    # delay at each thread hand-off: capture -> loop -> sink); None leaves it alone
    switch_interval: float | None = 0.0005
    display: bool = True
    display_period: float = 1.0


class TeleopLoop:
    def __init__(
        self,
        source: Source,
        predictor: Predictor,
        guard: SafetyGuard,
        sinks: Sequence[Sink],
        options: LoopOptions | None = None,
        recorder: Recorder | None = None,
        truth: Callable[[Frame], NDArray[np.float64] | None] | None = None,
        errors: JointErrors | None = None,
        log: IO[str] | None = None,
    ) -> None:
        self.source, self.predictor, self.guard = source, predictor, guard
        self.sinks = list(sinks)
        self.opt = options or LoopOptions()
        self.recorder, self.truth, self.errors = recorder, truth, errors
        self.log = log if log is not None else sys.stderr
        self.names = guard.limits.names
        self.stage = {s: Ring() for s in STAGES}
        self.summary = Summary()
        self._said = ""
        self._prev: Command | None = None
        self._centre: NDArray[np.float64] | None = None

    # -- messages ---------------------------------------------------------
    def say(self, msg: str) -> None:
        print(f"\r[teleop] {msg}", file=self.log, flush=True)

    def _state(self, reason: str, frame: int) -> None:
        """Says when the loop starts or stops holding, not on every frame."""
        kind = " ".join(reason.split()[:2])
        if kind == self._said:
            return
        if kind:
            self.say(f"frame {frame}: {reason}; holding the last safe pose")
        else:
            self.say(f"frame {frame}: tracking again; resuming")
        self._said = kind

    # -- one command --------------------------------------------------------
    def _emit(self, v: Verdict, t: float, frame: Frame | None, crop, raw, times: dict) -> None:
        prev = self._prev
        bad = self.guard.violations(
            v.q, None if prev is None else prev.q, 0.0 if prev is None else t - prev.t
        )
        if bad:  # the guard let something through: never send it, re-send the last sent pose
            self.say(f"BUG: unsafe command blocked ({'; '.join(bad[:3])}); holding")
            q = prev.q.copy() if prev is not None else self.guard.home.copy()
            self.guard.last, self.guard.t_last = q.copy(), t
            v = Verdict(q, "hold", "invariant check failed")
        cmd = Command(
            seq=self.summary.commands,
            t=t,
            stamp=time.time(),
            q=v.q,
            names=self.names,
            status=v.status,
            reason=v.reason,
            frame=-1 if frame is None else frame.index,
            t_capture=float("nan") if frame is None else frame.t,
            crop=crop,
        )
        ts = time.perf_counter()
        for w in self.workers:
            if not w.failed:
                w.submit(cmd)
        times["dispatch"] = (
            time.perf_counter() - ts
        )  # the send itself is timed by the sink's worker
        self._prev = cmd
        self.summary.commands += 1
        self.summary.statuses[v.status] += 1
        if v.status == "hold":
            self.summary.holds[v.reason.split(" (")[0][:60]] += 1
        if self.recorder is not None:
            rec = self.recorder.frame(np.asarray(frame.depth)) if frame is not None else -1
            self.recorder.command(cmd, raw, times, rec)
        if (
            frame is not None
            and self.errors is not None
            and self.truth is not None
            and v.status != "hold"
        ):
            gt = self.truth(frame)
            if gt is not None:
                self.errors.add(v.q, gt)

    def _frame(self, frame: Frame) -> None:
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        crop, raw, reason = None, None, ""
        depth = self._check(frame)
        if isinstance(depth, str):
            reason = depth
        else:
            try:
                c = self._locate(depth)
                if c is None:
                    reason = "hand lost (no hand-sized object in range)"
                else:
                    cut, _ = crop_depth(depth, c, self.source.intrinsics, self.opt.crop)
                    crop = normalize_depth(cut, c[2], self.opt.crop.cube[2])
            except Exception as e:  # noqa: BLE001
                reason = f"crop failed ({type(e).__name__}: {e})"
        t1 = time.perf_counter()
        times["crop"] = t1 - t0
        self.stage["crop"].add(times["crop"])
        if crop is not None:
            try:
                raw = self.predictor.predict(crop)
                self._pred_errors = 0
            except Exception as e:  # noqa: BLE001
                self._pred_errors += 1
                reason = f"network failed ({type(e).__name__}: {e})"
            t2 = time.perf_counter()
            times["inference"] = t2 - t1
            self.stage["inference"].add(times["inference"])
        t = time.perf_counter()
        if raw is not None:
            try:
                v = self.guard.step(raw, t)
            except Exception as e:  # noqa: BLE001
                v = self.guard.hold(t, f"safety check failed ({type(e).__name__}: {e})")
        else:
            v = self.guard.hold(t, reason)
        times["filter"] = time.perf_counter() - t
        self.stage["filter"].add(times["filter"])
        self._state(v.reason if v.status == "hold" else "", frame.index)
        self._emit(v, t, frame, crop, raw, times)

    def _locate(self, depth: NDArray) -> NDArray[np.float64] | None:
        """Hand centre; while tracking, searched first in a window around the last one."""
        intr, spec, o = self.source.intrinsics, self.opt.crop, self.opt
        c = None
        if o.track_scale > 0 and self._centre is not None:
            u, v, z = self._centre
            hu = o.track_scale * spec.cube[0] / 2 * intr.fx / z
            hv = o.track_scale * spec.cube[1] / 2 * intr.fy / z
            u0, v0 = max(int(u - hu), 0), max(int(v - hv), 0)
            u1, v1 = min(int(u + hu) + 1, depth.shape[1]), min(int(v + hv) + 1, depth.shape[0])
            if u1 > u0 and v1 > v0:
                # The window is a camera of its own: the principal point moves.
                win = replace(intr, cx=intr.cx - u0, cy=intr.cy - v0, width=u1 - u0, height=v1 - v0)
                c = locate_hand(depth[v0:v1, u0:u1], win, spec, o.near, o.far)
                if c is not None:
                    c = c + np.array([u0, v0, 0.0])
        if c is None:
            c = locate_hand(depth, intr, spec, o.near, o.far)
        self._centre = c
        return c

    def _check(self, frame: Frame) -> NDArray | str:
        """The frame's depth, or why it is unusable."""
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

    # -- the session ----------------------------------------------------------
    def run(self, max_frames: int | None = None, duration: float | None = None) -> Summary:
        """Runs until the source ends, ``max_frames``/``duration`` is reached, or a clean stop."""
        live = (
            self.opt.live
            if self.opt.live is not None
            else bool(getattr(self.source, "live", False))
        )
        self.capture = Capture(self.source, live)
        self.workers = [SinkWorker(s, self.opt.max_sink_errors) for s in self.sinks]
        if self.workers:  # "send" is the time inside the first sink's send()
            self.stage["send"] = self.workers[0].send_time
        self._pred_errors = 0
        old_switch = sys.getswitchinterval()
        if self.opt.switch_interval:
            sys.setswitchinterval(self.opt.switch_interval)
        for w in self.workers:
            w.start()
        t_start = time.perf_counter()
        self._emit(self.guard.reset(t_start), t_start, None, None, None, {})
        self.capture.start()
        s = self.summary
        last_frame_t, next_display, stop = t_start, t_start + self.opt.display_period, ""
        blocked_said: set[str] = set()
        try:
            while not stop:
                item = self.capture.get(self.opt.stall_timeout)
                now = time.perf_counter()
                if item is None:
                    waited = now - last_frame_t
                    v = self.guard.hold(now, f"source stalled ({waited:.1f} s without a frame)")
                    self._state(v.reason, -1)
                    self._emit(v, now, None, None, None, {})
                    if waited > self.opt.give_up_after:
                        stop, s.ok = f"source stalled for {waited:.1f} s", False
                elif item is END:
                    stop = "end of source"
                elif isinstance(item, SourceError):
                    stop, s.ok = f"source failed ({type(item.error).__name__}: {item.error})", False
                elif not isinstance(item, Frame):
                    self.say(f"source gave a {type(item).__name__}, not a Frame; skipped")
                else:
                    last_frame_t = now
                    s.frames += 1
                    self._frame(item)
                    if self._pred_errors >= self.opt.max_predictor_errors:
                        stop, s.ok = f"network failed on {self._pred_errors} frames in a row", False
                    if max_frames is not None and s.frames >= max_frames:
                        stop = f"{max_frames} frames"
                if duration is not None and now - t_start >= duration:
                    stop = stop or f"{duration:g} s"
                for w in self.workers:
                    if w.failed and w.name_ not in blocked_said:
                        blocked_said.add(w.name_)
                        self.say(
                            f"sink {w.name_} failed {w.errors} times ({w.last_error}); dropped"
                        )
                    elif w.blocked_for() > self.opt.sink_block_warn and w.name_ not in blocked_said:
                        blocked_said.add(w.name_)
                        self.say(
                            f"sink {w.name_} blocked for {w.blocked_for():.1f} s; "
                            "newer commands replace unsent ones"
                        )
                    elif w.busy_since is None and w.name_ in blocked_said and not w.failed:
                        blocked_said.discard(w.name_)
                        self.say(f"sink {w.name_} responding again")
                if self.workers and all(w.failed for w in self.workers):
                    stop, s.ok = "every sink failed", False
                if self.opt.display and now >= next_display:
                    self._display(now - t_start)
                    next_display = now + self.opt.display_period
        except KeyboardInterrupt:
            stop = "interrupted"
        finally:
            s.seconds = time.perf_counter() - t_start
            s.stop = stop or "stopped"
            self._shutdown()
            sys.setswitchinterval(old_switch)
        return s

    def _display(self, elapsed: float) -> None:
        s = self.summary
        recent = {k: r.recent(60) for k, r in self.stage.items()}
        parts = " ".join(f"{k} {v.mean() * 1e3:.1f}" for k, v in recent.items() if v.size)
        lat = self.workers[0].latency.recent(200) if self.workers else np.zeros(0)
        lat_s = f" | latency p99 {np.percentile(lat, 99) * 1e3:.1f} ms" if lat.size else ""
        print(
            f"\r[teleop] {s.frames / max(elapsed, 1e-9):6.1f} fps | {parts} ms{lat_s} "
            f"| holds {s.statuses['hold']}   ",
            end="",
            file=self.log,
            flush=True,
        )

    def _shutdown(self) -> None:
        self.capture.stop()
        self.capture.join(1.0)
        if self.capture.is_alive():
            self.say("source still blocked in read(); abandoned")
        self.stage["capture"] = self.capture.read_time
        s = self.summary
        for w in self.workers:
            if not w.close(timeout=2.0):
                self.say(f"sink {w.name_} still blocked at shutdown; abandoned")
            s.sinks[w.name_] = w.stats()
        try:
            self.source.close()
        except Exception as e:  # noqa: BLE001
            self.say(f"closing the source failed: {e}")
        if self.recorder is not None:
            self.recorder.close()
        s.stages = {k: r.stats() for k, r in self.stage.items()}
        s.latency = self.workers[0].latency.stats() if self.workers else {}
        s.errors = self.errors.to_dict() if self.errors is not None else {}
        if self.opt.display:
            print(file=self.log)
