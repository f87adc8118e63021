"""What the loop sends and where it goes: the frozen `Command` and the `Sink` interface.

Its own module so that sinks (`sinks.py`) and the preview (`preview.py`) both
import it and not each other.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Command:
    """One safe command. ``q`` is in ``names`` order (the canonical joint order).

    The loop gives every sink its own copy (:meth:`isolated`) with read-only
    arrays: what one sink does to its command reaches nobody else.
    """

    seq: int
    t: float  # the loop's clock, s (time.perf_counter's scale); the speed limit holds on it
    stamp: float  # t on the wall clock (s since the epoch): differences equal t's exactly
    q: NDArray[np.float64]
    names: tuple[str, ...]
    status: str  # ok | clamped | projected | backed-off | hold
    reason: str = ""
    frame: int = -1  # source frame index, -1 when none (a stall)
    t_capture: float = float("nan")  # when its frame was captured (perf_counter)
    crop: NDArray[np.float32] | None = None  # the network input, for the preview

    def isolated(self) -> Command:
        """A copy with its own read-only ``q`` and ``crop``."""
        crop = None if self.crop is None else _read_only(self.crop)
        return replace(self, q=_read_only(self.q), crop=crop)

    def to_dict(self) -> dict:
        return {
            "seq": self.seq,
            "stamp": self.stamp,
            "frame": self.frame,
            "status": self.status,
            "reason": self.reason,
            "name": list(self.names),
            "position": [float(x) for x in self.q],
        }


def _read_only(a: NDArray) -> NDArray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


class Sink(abc.ABC):
    name = "sink"
    queue = (
        1  # commands kept while the sink is busy; 1 = only the newest (a robot wants no backlog)
    )

    @abc.abstractmethod
    def send(self, cmd: Command) -> None: ...

    def close(self) -> None:  # noqa: B027 (optional hook: most need no clean-up)
        pass
