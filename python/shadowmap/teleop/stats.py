"""Fixed-memory timing statistics and the session summary."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

STAGES = ("capture", "crop", "inference", "filter", "send")


class Ring:
    """The last ``capacity`` samples (for percentiles) plus a running mean over all of them."""

    def __init__(self, capacity: int = 1 << 16) -> None:
        self.buf = np.zeros(capacity)
        self.n = 0
        self.total = 0.0

    def add(self, x: float) -> None:
        self.buf[self.n % len(self.buf)] = x
        self.n += 1
        self.total += x

    def recent(self, k: int) -> np.ndarray:
        k = min(k, self.n, len(self.buf))
        idx = (self.n - 1 - np.arange(k)) % len(self.buf)
        return self.buf[idx]

    def stats(self) -> dict[str, float]:
        """mean, p50, p99 (percentiles over the last ``capacity`` samples), n."""
        if self.n == 0:
            return {"mean": float("nan"), "p50": float("nan"), "p99": float("nan"), "n": 0}
        x = self.buf[: min(self.n, len(self.buf))]
        p50, p99 = np.percentile(x, [50, 99])
        return {"mean": self.total / self.n, "p50": float(p50), "p99": float(p99), "n": self.n}


class JointErrors:
    """Commanded joints against ground truth: per-joint mean |error|, fraction under a max error."""

    def __init__(
        self, names: tuple[str, ...], threshold: float = 0.2, active: ArrayLike | None = None
    ) -> None:
        self.names = names
        self.active = np.arange(len(names)) if active is None else np.asarray(active, dtype=np.intp)
        self.threshold = threshold
        self.sum = np.zeros(len(names))
        self.n = 0
        self.under = 0

    def add(self, q: np.ndarray, truth: np.ndarray) -> None:
        e = np.abs(q - truth)
        self.sum += e
        self.n += 1
        self.under += int(e[self.active].max() < self.threshold)

    def to_dict(self) -> dict:
        if self.n == 0:
            return {"frames": 0}
        per = self.sum / self.n
        return {
            "frames": self.n,
            "mean_abs_rad": float(per[self.active].mean()),
            "threshold_rad": self.threshold,
            "fraction_max_under_threshold": self.under / self.n,
            "per_joint_rad": {self.names[i]: float(per[i]) for i in self.active},
        }


@dataclass
class Summary:
    frames: int = 0
    commands: int = 0
    seconds: float = 0.0
    stop: str = ""
    ok: bool = True
    stages: dict[str, dict[str, float]] = field(default_factory=dict)
    latency: dict[str, float] = field(default_factory=dict)
    statuses: Counter = field(default_factory=Counter)
    holds: Counter = field(default_factory=Counter)
    sinks: dict[str, dict] = field(default_factory=dict)
    errors: dict = field(default_factory=dict)

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def to_dict(self) -> dict:
        return {
            "frames": self.frames,
            "commands": self.commands,
            "seconds": self.seconds,
            "fps": self.fps,
            "stop": self.stop,
            "ok": self.ok,
            "stages_s": self.stages,
            "latency_s": self.latency,
            "statuses": dict(self.statuses),
            "holds": dict(self.holds),
            "sinks": self.sinks,
            "joint_errors": self.errors,
        }

    def format(self) -> str:
        def ms(s: dict) -> str:
            return " ".join(f"{s.get(k, float('nan')) * 1e3:7.2f}" for k in ("mean", "p50", "p99"))

        lines = [
            f"teleop: {self.frames} frames, {self.commands} commands in {self.seconds:.1f} s "
            f"({self.fps:.1f} frames/s); stopped: {self.stop}",
            f"{'stage':<18} {'mean':>7} {'p50':>7} {'p99':>7}  (ms)",
        ]
        lines += [f"{k:<18} {ms(v)}" for k, v in self.stages.items()]
        lines.append(f"{'camera->command':<18} {ms(self.latency)}")
        lines.append("commands: " + ", ".join(f"{k} {v}" for k, v in sorted(self.statuses.items())))
        if self.holds:
            lines.append("holds: " + "; ".join(f"{k} x{v}" for k, v in self.holds.most_common(6)))
        for name, s in self.sinks.items():
            failed = " (FAILED)" if s["failed"] else ""
            counts = f"sent {s['sent']}, dropped {s['dropped']}, errors {s['errors']}"
            lines.append(f"sink {name}: {counts}{failed}")
        if self.errors.get("frames"):
            e = self.errors
            lines.append(
                f"joint error vs truth: mean {e['mean_abs_rad']:.3f} rad, "
                f"{e['fraction_max_under_threshold']:.1%} of frames with max < "
                f"{e['threshold_rad']} rad"
            )
        return "\n".join(lines)
