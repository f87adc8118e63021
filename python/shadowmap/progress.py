"""Progress bars: tqdm on a terminal, nothing when stderr is piped or a log file.

tqdm redraws its bar with carriage returns, which a log file keeps as one
long line per update; every shadowmap progress bar goes through `progress_bar`,
so ``command 2> log.txt`` and ``| tee`` logs hold only the messages.
``SHADOWMAP_PROGRESS=1`` forces bars on (``0`` off) wherever stderr goes.
"""

from __future__ import annotations

import os
import sys
from typing import Any


def show_progress() -> bool:
    """Whether progress bars are drawn: stderr is a terminal, unless SHADOWMAP_PROGRESS says."""
    forced = os.environ.get("SHADOWMAP_PROGRESS", "")
    if forced in ("0", "1"):
        return forced == "1"
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


def progress_bar(*, disable: bool = False, **kwargs: Any):
    """A ``tqdm`` bar (same arguments), disabled when `show_progress` is false."""
    from tqdm import tqdm

    return tqdm(disable=disable or not show_progress(), **kwargs)


def write(message: str) -> None:
    """A line that does not break a drawn bar (``tqdm.write``)."""
    from tqdm import tqdm

    tqdm.write(message)
