"""Threads around the user's code: frame capture and one worker per sink.

A source that stalls or a sink that blocks or raises only ever holds up its
own thread; the loop watches them and says so.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque

import numpy as np

from .command import Command, Sink
from .sources import Frame, Source
from .stats import Ring

END = object()  # the source's stream ended


class SourceError:
    def __init__(self, error: BaseException) -> None:
        self.error = error


class Capture(threading.Thread):
    """Reads the source into a small queue. ``live`` sources drop the oldest frame when
    the loop is behind (lowest latency); recordings are read with back-pressure (every frame)."""

    def __init__(self, source: Source, live: bool, depth: int = 2) -> None:
        super().__init__(name="teleop-capture", daemon=True)
        self.source, self.live = source, live
        self.q: queue.Queue = queue.Queue(maxsize=1 if live else depth)
        self.stop_event = threading.Event()
        self.read_time = Ring()
        self.dropped = 0

    def run(self) -> None:
        while not self.stop_event.is_set():
            t = time.perf_counter()
            try:
                frame = self.source.read()
            except Exception as e:  # noqa: BLE001 (a user's source: report, don't crash)
                self._put(SourceError(e))
                return
            if frame is None:
                self._put(END)
                return
            if isinstance(frame, Frame):
                if not frame.t:
                    frame.t = time.perf_counter()
                self.read_time.add(time.perf_counter() - t)
            self._put(frame)

    def _put(self, item) -> None:
        droppable = self.live and isinstance(item, Frame)
        while not self.stop_event.is_set():
            if droppable:
                try:
                    self.q.put_nowait(item)
                    return
                except queue.Full:
                    try:
                        self.q.get_nowait()
                        self.dropped += 1
                    except queue.Empty:
                        pass
            else:
                try:
                    self.q.put(item, timeout=0.1)
                    return
                except queue.Full:
                    pass

    def get(self, timeout: float):
        """The next item, or None after ``timeout`` s without one."""
        try:
            return self.q.get(timeout=timeout)
        except queue.Empty:
            return None

    def stop(self) -> None:
        self.stop_event.set()


class SinkWorker(threading.Thread):
    """Sends pending commands to one sink, oldest first; beyond the sink's ``queue``
    length the oldest unsent ones are dropped (1: only the newest matters, as for a robot)."""

    def __init__(self, sink: Sink, max_errors: int = 50) -> None:
        super().__init__(name=f"teleop-sink-{getattr(sink, 'name', 'sink')}", daemon=True)
        self.sink, self.max_errors = sink, max_errors
        self.name_ = getattr(sink, "name", type(sink).__name__)
        self.cond = threading.Condition()
        self.pending: deque[Command] = deque(maxlen=max(1, int(getattr(sink, "queue", 1))))
        self.closing = False
        self.busy_since: float | None = None
        self.sent = self.dropped = self.errors = self.consecutive = 0
        self.failed = False
        self.last_error = ""
        self.send_time, self.latency = Ring(), Ring()

    def submit(self, cmd: Command) -> None:
        with self.cond:
            if len(self.pending) == self.pending.maxlen:
                self.dropped += 1
            self.pending.append(cmd)
            self.cond.notify()

    def run(self) -> None:
        while True:
            with self.cond:
                while not self.pending and not self.closing:
                    self.cond.wait()
                if not self.pending:
                    break
                cmd = self.pending.popleft()
            t = time.perf_counter()
            self.busy_since = t
            try:
                self.sink.send(cmd)
            except Exception as e:  # noqa: BLE001 (a user's sink: count and report)
                self.errors += 1
                self.consecutive += 1
                self.last_error = f"{type(e).__name__}: {e}"
                if self.consecutive >= self.max_errors:
                    self.failed = True
                    break
                continue
            finally:
                self.busy_since = None
            done = time.perf_counter()
            self.sent += 1
            self.consecutive = 0
            self.send_time.add(done - t)
            if np.isfinite(cmd.t_capture):
                self.latency.add(done - cmd.t_capture)
        try:
            self.sink.close()
        except Exception as e:  # noqa: BLE001
            self.last_error = f"close: {type(e).__name__}: {e}"

    def blocked_for(self) -> float:
        b = self.busy_since
        return 0.0 if b is None else time.perf_counter() - b

    def close(self, timeout: float = 2.0) -> bool:
        """Stops after the pending commands; False if the sink still blocks after ``timeout``."""
        with self.cond:
            self.closing = True
            self.cond.notify()
        self.join(timeout)
        return not self.is_alive()

    def stats(self) -> dict:
        return {
            "sent": self.sent,
            "dropped": self.dropped,
            "errors": self.errors,
            "failed": self.failed,
            "last_error": self.last_error,
            "send_s": self.send_time.stats(),
            "latency_s": self.latency.stats(),
        }


class Late(Exception):
    """Raised inside a job whose frame the loop has given up on."""


class Stages(threading.Thread):
    """Runs one frame at a time through ``fn(job, mark)`` off the loop thread.

    ``fn`` calls ``mark(stage)`` as each stage starts, so the loop can hold the
    robot when one overruns its deadline; once the loop calls ``drop``, the
    next ``mark`` raises :class:`Late` and the rest of the frame is skipped.
    """

    def __init__(self, fn) -> None:
        super().__init__(name="teleop-stages", daemon=True)
        self.fn = fn
        self.jobs: queue.Queue = queue.Queue(maxsize=1)
        self.results: queue.Queue = queue.Queue()
        self.current: tuple[str, float] | None = None  # (stage, perf_counter at its start)
        self.busy = False  # a job submitted and its result not yet taken (loop thread only)
        self._drop = False

    def mark(self, stage: str) -> None:
        if self._drop:
            raise Late(stage)
        self.current = (stage, time.perf_counter())

    def submit(self, job) -> None:
        self.busy, self._drop = True, False
        self.jobs.put(job)

    def drop(self) -> None:
        self._drop = True

    def get(self, timeout: float):
        """The job's result (an exception it raised is returned), or None after ``timeout`` s."""
        try:
            out = self.results.get(timeout=timeout)
        except queue.Empty:
            return None
        self.busy = False
        return out

    def run(self) -> None:
        while (job := self.jobs.get()) is not END:
            try:
                out = self.fn(job, self.mark)
            except Exception as e:  # noqa: BLE001 (Late, or a bug: the loop decides)
                out = e
            self.current = None
            self.results.put(out)

    def close(self, timeout: float) -> bool:
        self._drop = True
        try:
            self.jobs.put_nowait(END)
        except queue.Full:
            pass
        self.join(timeout)
        return not self.is_alive()
