"""The teleoperation loop: frame -> crop -> network -> safety guard -> sinks.

Whatever happens (lost hand, bad or missing frames, a failing or hanging
network, a sink that raises, blocks or edits its command) the loop either
keeps sending the last safe pose and says why, or stops cleanly with a
message. Every command passes the invariant check (finite, in limits,
coupled, under the velocity limit on the stamp it is sent with,
collision-free) right before it is dispatched, re-sends included, and each
sink gets its own read-only copy.

Threads: capture (``source.read``), stages (crop, network, guard: one frame
at a time), one per sink. This thread only dispatches and watches them, so
a stage that overruns its deadline is answered with hold commands.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO

import numpy as np
from numpy.typing import NDArray

from shadowmap.vision import DEFAULT_CROP, CropSpec

from .command import Command, Sink
from .pipeline import Pipeline
from .predictor import Predictor
from .record import Recorder
from .safety import SafetyGuard, Verdict
from .sources import Frame, Source
from .stats import STAGES, JointErrors, Ring, Summary
from .workers import END, Capture, Late, SinkWorker, SourceError, Stages

#: Per-stage deadlines (s) of the watchdog, and how a hold names each stage.
DEADLINES = {"crop": 0.25, "inference": 0.25, "filter": 0.25}
WHAT = {"crop": "crop", "inference": "network", "filter": "safety check"}


@dataclass
class LoopOptions:
    crop: CropSpec = DEFAULT_CROP
    near: float = 100.0  # mm: depth band in which to look for the hand
    far: float = 1500.0
    stall_timeout: float = 0.25  # s without a frame: hold and say so
    give_up_after: float = 10.0  # s without a frame, or inside one stage: stop
    max_predictor_errors: int = 100  # consecutive failures before stopping
    max_sink_errors: int = 50
    sink_block_warn: float = 0.5  # s inside one send before saying the sink blocks
    # Watchdog: past its stage's deadline (s; DEADLINES for those not given) a frame is
    # dropped, and the last safe pose re-sent every hold_period s until the stage returns.
    deadlines: dict[str, float] = field(default_factory=dict)
    hold_period: float = 1 / 30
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
        self.deadlines = {**DEADLINES, **self.opt.deadlines}
        for k, d in self.deadlines.items():
            if k not in DEADLINES or not (np.isfinite(d) and d > 0):
                raise ValueError(f"deadline {k}={d}: stages are {list(DEADLINES)}, deadlines > 0")
        if not (np.isfinite(self.opt.hold_period) and self.opt.hold_period > 0):
            raise ValueError(f"hold_period must be positive, got {self.opt.hold_period}")
        if not np.isfinite(self.opt.track_scale):
            raise ValueError(f"track_scale must be finite, got {self.opt.track_scale}")
        self.recorder, self.truth, self.errors = recorder, truth, errors
        self.log = log if log is not None else sys.stderr
        self.names = guard.limits.names
        self.stage = {s: Ring() for s in STAGES}
        self.summary = Summary()
        self._said = ""
        self._prev: Command | None = None  # the loop's own copy of the last command sent
        self._epoch = time.time() - time.perf_counter()
        self._signal = ""
        self._late: tuple[str, float] | None = None  # (stage, start) of a dropped frame
        self._job = (-1, 0.0)  # (frame index, submit time) of the frame in flight
        self._next_hold = 0.0  # when the watchdog re-sends next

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
    def _now(self) -> float:
        """The loop's clock. ``t + epoch`` (the stamp sent) is exact here (Sterbenz), so
        stamp differences are exactly the t differences the speed limit holds on."""
        return (time.perf_counter() + self._epoch) - self._epoch

    def _violations(self, q: NDArray[np.float64], t: float, prev: Command | None) -> list[str]:
        if prev is None:
            return self.guard.violations(q, None, 0.0)
        if not t >= prev.t:
            return [f"stamp {t - prev.t:.6f} s before the previous command's"]
        if np.array_equal(q, prev.q):  # a re-send: checked in full when first sent, never shared
            return []
        return self.guard.violations(q, prev.q, t - prev.t)

    def _emit(
        self, v: Verdict, t: float, frame: Frame | None, crop, raw, times: dict, bad=None
    ) -> None:
        """Checks (unless ``bad`` says how a check against the last command went) and sends."""
        prev = self._prev
        if bad is None:
            bad = self._violations(v.q, t, prev)
        if bad:  # the guard let something through: never send it, re-send the last sent pose
            self.say(f"BUG: unsafe command blocked ({'; '.join(bad[:3])}); holding")
            q = prev.q.copy() if prev is not None else self.guard.home.copy()
            t = t if prev is None else max(t, prev.t)
            if self._violations(q, t, prev):  # cannot happen: checked when sent, and never shared
                self.say("BUG: the last safe pose fails the check too; nothing sent")
                return
            self.guard.resync(q, t)
            v = Verdict(q, "hold", "invariant check failed")
        cmd = Command(
            seq=self.summary.commands,
            t=t,
            stamp=t + self._epoch,
            q=v.q,
            names=self.names,
            status=v.status,
            reason=v.reason,
            frame=-1 if frame is None else frame.index,
            t_capture=float("nan") if frame is None else frame.t,
            crop=crop,
        ).isolated()
        ts = time.perf_counter()
        for w in self.workers:
            if not w.failed:
                w.submit(cmd.isolated())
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
                self.errors.add(cmd.q, gt)

    def _finish(self, out) -> None:
        """A frame's result back from the stages thread: sent, or dropped when late."""
        index, submitted = self._job
        if isinstance(out, Exception) and not isinstance(out, Late):
            raise out  # a bug in the loop's own code, not a fault to hold through
        if self._late is not None:
            stage, _ = self._late
            self._late = None
            took = time.perf_counter() - submitted
            self.say(
                f"frame {index}: {stage} returned after {took:.2f} s "
                f"(deadline {self.deadlines[stage]:g} s); its result dropped"
            )
            if self._prev is not None:  # the guard may have moved on without the robot
                self.guard.resync(self._prev.q, self._prev.t)
            return
        v, t, frame, crop, raw, times, (prev, bad) = out
        for k in ("crop", "inference", "filter"):
            if k in times:
                self.stage[k].add(times[k])
        self._state(v.reason if v.status == "hold" else "", frame.index)
        self._emit(v, t, frame, crop, raw, times, bad if prev is self._prev else None)

    def _watch(self) -> str:
        """Waits for the frame in flight; past a stage's deadline, drops the frame and
        re-sends the last safe pose every hold_period s. A reason to stop, or ''."""
        st, now = self.stages, time.perf_counter()
        cur = st.current
        timeout = self.opt.hold_period
        if self._late is None and cur is not None:
            stage, started = cur
            timeout = started + self.deadlines[stage] - now
            if timeout <= 0:
                self._late, self._next_hold = cur, now
                st.drop()
        if self._late is not None:
            stage, started = self._late
            if now >= self._next_hold:
                waited = now - started
                reason = (
                    f"{WHAT[stage]} hung ({stage} running {waited:.2f} s, "
                    f"deadline {self.deadlines[stage]:g} s)"
                )
                self._state(reason, self._job[0])
                assert self._prev is not None  # the home pose is always sent first
                self._emit(
                    Verdict(self._prev.q.copy(), "hold", reason), self._now(), None, None, None, {}
                )
                self._next_hold = now + self.opt.hold_period
                if waited > self.opt.give_up_after:
                    return f"{WHAT[stage]} hung for {waited:.1f} s in {stage}"
            timeout = self._next_hold - time.perf_counter()
        out = st.get(min(max(timeout, 1e-4), self.opt.hold_period))
        if out is not None:
            self._finish(out)
        return ""

    # -- the session ----------------------------------------------------------
    def run(self, max_frames: int | None = None, duration: float | None = None) -> Summary:
        """Runs until the source ends, ``max_frames``/``duration`` is reached, or a clean
        stop (Ctrl-C, or SIGTERM when run in the main thread)."""
        if max_frames is not None and not max_frames >= 1:
            raise ValueError(f"max_frames must be at least 1, got {max_frames}")
        if duration is not None and not duration > 0:
            raise ValueError(f"duration must be positive, got {duration}")
        live = (
            self.opt.live
            if self.opt.live is not None
            else bool(getattr(self.source, "live", False))
        )
        self.capture = Capture(self.source, live)
        self.pipeline = Pipeline(
            self.source,
            self.predictor,
            self.guard,
            self.opt,
            self._now,
            lambda q, t: (self._prev, self._violations(q, t, self._prev)),
        )
        self.stages = Stages(self.pipeline)
        self.workers = [SinkWorker(s, self.opt.max_sink_errors) for s in self.sinks]
        if self.workers:  # "send" is the time inside the first sink's send()
            self.stage["send"] = self.workers[0].send_time
        old_switch = sys.getswitchinterval()
        if self.opt.switch_interval:
            sys.setswitchinterval(self.opt.switch_interval)
        for w in self.workers:
            w.start()
        self.stages.start()
        t_start = time.perf_counter()
        t0 = self._now()
        self._emit(self.guard.reset(t0), t0, None, None, None, {})
        self.capture.start()
        s = self.summary
        last_frame_t, next_display, stop = t_start, t_start + self.opt.display_period, ""
        blocked_said: set[str] = set()
        restore = self._on_sigterm()  # restored after the shutdown: it, too, is clean
        try:
            while not stop:
                stop = self._signal
                if stop:
                    break
                if self.stages.busy:
                    stop = self._watch()
                    if stop:
                        s.ok = False
                    elif not self.stages.busy:  # the frame is done
                        last_frame_t = time.perf_counter()
                        errors = self.pipeline.errors
                        if errors >= self.opt.max_predictor_errors:
                            stop = f"network failed on {errors} frames in a row"
                            s.ok = False
                        elif max_frames is not None and s.frames >= max_frames:
                            stop = f"{max_frames} frames"
                    now = time.perf_counter()
                else:
                    item = self.capture.get(self.opt.stall_timeout)
                    now = time.perf_counter()
                    if item is None:
                        waited = now - last_frame_t
                        t = self._now()
                        v = self.guard.hold(t, f"source stalled ({waited:.1f} s without a frame)")
                        self._state(v.reason, -1)
                        self._emit(v, t, None, None, None, {})
                        if waited > self.opt.give_up_after:
                            stop, s.ok = f"source stalled for {waited:.1f} s", False
                    elif item is END:
                        stop = "end of source"
                    elif isinstance(item, SourceError):
                        err = item.error
                        stop, s.ok = f"source failed ({type(err).__name__}: {err})", False
                    elif not isinstance(item, Frame):
                        self.say(f"source gave a {type(item).__name__}, not a Frame; skipped")
                    else:
                        s.frames += 1
                        self._job = (item.index, now)
                        self.stages.submit(item)
                if duration is not None and now - t_start >= duration:
                    stop = stop or f"{duration:g} s"
                self._watch_sinks(blocked_said)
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
            restore()
        return s

    def _on_sigterm(self) -> Callable[[], None]:
        """SIGTERM stops the session like Ctrl-C (summary, sinks and files closed); the
        returned function puts the old handler back. Only the main thread has signals."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None

        def stop(signum, _frame) -> None:
            self._signal = "terminated (SIGTERM)"

        old = signal.signal(signal.SIGTERM, stop)
        return lambda: signal.signal(signal.SIGTERM, old if old is not None else signal.SIG_DFL)

    def _watch_sinks(self, said: set[str]) -> None:
        for w in self.workers:
            if w.failed and w.name_ not in said:
                said.add(w.name_)
                self.say(f"sink {w.name_} failed {w.errors} times ({w.last_error}); dropped")
            elif w.blocked_for() > self.opt.sink_block_warn and w.name_ not in said:
                said.add(w.name_)
                self.say(
                    f"sink {w.name_} blocked for {w.blocked_for():.1f} s; "
                    "newer commands replace unsent ones"
                )
            elif w.busy_since is None and w.name_ in said and not w.failed:
                said.discard(w.name_)
                self.say(f"sink {w.name_} responding again")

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
        if not self.stages.close(1.0):
            stage = (self.stages.current or ("?", 0.0))[0]
            self.say(f"{WHAT.get(stage, stage)} still running ({stage}); abandoned")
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
