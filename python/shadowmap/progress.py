"""Progress: a tqdm bar on a terminal, a plain line a minute in a log file.

tqdm redraws its bar with carriage returns, which a log file keeps as one
long line per update. Every shadowmap progress bar goes through
`progress_bar`, so when stderr is piped or a file (``command 2> log.txt``,
``| tee``) a job that runs past `LOG_INTERVAL_S` writes one plain line per
interval instead (count, share, elapsed, time left, rate) and a shorter one
writes nothing. ``SHADOWMAP_PROGRESS=1`` forces bars on, ``0`` turns both off.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, TextIO

#: seconds between progress lines in a log, and the least a job runs before its first
LOG_INTERVAL_S = 60.0
_LOG_FORMAT = (
    "{desc}: {n_fmt}/{total_fmt} ({percentage:.0f} %), {elapsed} elapsed, {remaining} left, "
    "{rate_fmt}{postfix}"
)


def _forced() -> str:
    return os.environ.get("SHADOWMAP_PROGRESS", "")


def show_progress() -> bool:
    """Whether progress bars are drawn: stderr is a terminal, unless SHADOWMAP_PROGRESS says."""
    if _forced() in ("0", "1"):
        return _forced() == "1"
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


class _Lines:
    """A file for tqdm that turns redraws into plain lines (no carriage returns): one per
    `LOG_INTERVAL_S` at most, counted from the bar's start, so redraws that bypass
    tqdm's own intervals (``set_postfix`` at every step) are dropped; a long job's last
    line (100 %) is kept, and no count is written twice (``close`` redraws it)."""

    def __init__(self, target: TextIO) -> None:
        self.target = target
        self.encoding = getattr(target, "encoding", None) or "utf-8"
        self.last, self.wrote_at = "", time.monotonic()  # the last count written, and when

    def write(self, s: str) -> None:
        line = s.replace("\r", "").rstrip()
        count = line.partition(" %), ")[0]  # "desc: n/total (p" (a desc may hold commas)
        if not line or count == self.last:
            return
        now = time.monotonic()
        n, _, total = count.rpartition(" (")[0].rpartition(": ")[2].partition("/")
        done = bool(self.last) and n == total  # the last count, not every one rounded to 100 %
        if now - self.wrote_at < LOG_INTERVAL_S and not done:
            return
        self.last, self.wrote_at = count, now
        self.target.write(line + "\n")
        self.flush()

    def flush(self) -> None:
        getattr(self.target, "flush", lambda: None)()


def progress_bar(*, disable: bool = False, **kwargs: Any):
    """A ``tqdm`` bar (same arguments): drawn on a terminal (`show_progress`), else plain
    log lines every `LOG_INTERVAL_S` seconds, unless ``disable`` or SHADOWMAP_PROGRESS=0."""
    from tqdm import tqdm

    if disable or show_progress() or _forced() == "0":
        return tqdm(disable=disable or not show_progress(), **kwargs)
    target = kwargs.pop("file", None) or sys.stderr
    return tqdm(
        file=_Lines(target),
        # _Lines keeps the interval; these spare tqdm formatting lines it would drop
        mininterval=LOG_INTERVAL_S,
        maxinterval=LOG_INTERVAL_S,
        bar_format=_LOG_FORMAT if kwargs.get("total") else None,
        ascii=True,
        **kwargs,
    )


def write(message: str) -> None:
    """A line that does not break a drawn bar (``tqdm.write``)."""
    from tqdm import tqdm

    tqdm.write(message)
