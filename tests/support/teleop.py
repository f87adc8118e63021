"""Shared pieces of the teleop tests: a joint-space collision stand-in, depth frames, sinks."""

from __future__ import annotations

import threading
import time

import numpy as np

import shadowmap
from shadowmap.teleop import Command, JointLimits, SafetyGuard, Sink, command_violations
from shadowmap.teleop.filters import OneEuroFilter
from shadowmap.vision import BIGHAND_INTRINSICS


class BallCollision:
    """Colliding inside a ball of joint space around ``bad`` (scaled to metres).

    Non-convex free space with a known nearest free point: a stand-in for
    the core's checker in tests of the guard's logic.
    """

    def __init__(self, bad: np.ndarray, radius: float = 0.4, project: bool = True) -> None:
        self.bad, self.radius = np.asarray(bad, float), radius
        self.calls = 0
        if project:
            self.make_safe = self._make_safe

    def min_distance(self, q: np.ndarray) -> float:
        self.calls += 1
        return 0.05 * (float(np.linalg.norm(q - self.bad)) - self.radius)

    def _make_safe(self, q: np.ndarray):
        d = q - self.bad
        n = float(np.linalg.norm(d))
        if n == 0:
            return q, False
        return self.bad + d * (self.radius * 1.05 / n), True


def limits(hand=None) -> JointLimits:
    return JointLimits.from_hand(hand or shadowmap.ShadowHand())


def colliding_pose(lim: JointLimits) -> np.ndarray:
    """A pose well inside the limits, away from home (zeros)."""
    return lim.project(0.7 * lim.upper + 0.3 * lim.lower)


def real_collision(hand):
    if not hasattr(hand, "min_distance"):
        return None
    from shadowmap.teleop import CoreCollision

    return CoreCollision(hand)


def guard(lim: JointLimits, checker, vmax=None, smoothing=True) -> SafetyGuard:
    return SafetyGuard(lim, checker, vmax=vmax, smoothing=OneEuroFilter() if smoothing else None)


def assert_all_safe(cmds: list[Command], g: SafetyGuard) -> None:
    """Each command against the one before it: the full invariant, on the loop's clock
    and on the stamps sent, with a velocity limit no faster than the hand's."""
    if g.limits.velocity is not None:
        assert (g.velocity.vmax <= g.limits.velocity).all()
    prev = None
    for c in cmds:
        for clock in ("t", "stamp"):
            dt = 0.0 if prev is None else getattr(c, clock) - getattr(prev, clock)
            assert dt >= 0, f"command {c.seq}: {clock} went back {dt} s"
            bad = command_violations(
                np.asarray(c.q, dtype=np.float64),
                None if prev is None else np.asarray(prev.q, dtype=np.float64),
                dt,
                g.limits,
                g.velocity.vmax,
                g.collision,
                0.0,
            )
            assert not bad, f"command {c.seq} ({c.status}, on {clock}): {bad}"
        prev = c


def blob_frame(u: float = 320, v: float = 240, z: float = 500.0, r: float = 60.0) -> np.ndarray:
    """A 640x480 uint16 frame with a hand-sized disc at depth ``z`` mm, nothing else."""
    intr = BIGHAND_INTRINSICS
    vv, uu = np.mgrid[0 : intr.height, 0 : intr.width]
    d = np.zeros((intr.height, intr.width), np.uint16)
    inside = (uu - u) ** 2 + (vv - v) ** 2 < r * r
    d[inside] = np.uint16(z + 0.02 * ((uu[inside] - u) ** 2) / r)
    return d


def blob_sequence(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack(
        [
            blob_frame(320 + 30 * np.sin(i / 9), 240 + rng.normal(0, 2), 500 + 40 * np.cos(i / 13))
            for i in range(n)
        ]
    )


class ListSink(Sink):
    queue = 1 << 20

    def __init__(self, name: str = "list") -> None:
        self.name, self.cmds = name, []

    def send(self, cmd: Command) -> None:
        self.cmds.append(cmd)


class FailingSink(Sink):
    name = "failing"

    def __init__(self) -> None:
        self.calls = 0

    def send(self, cmd: Command) -> None:
        self.calls += 1
        raise ConnectionError("robot bridge unreachable")


class BlockingSink(Sink):
    """Blocks in ``send`` until released (a hung network write)."""

    name = "blocking"

    def __init__(self) -> None:
        self.release = threading.Event()
        self.calls = 0

    def send(self, cmd: Command) -> None:
        self.calls += 1
        self.release.wait(10.0)


def wait_until(pred, timeout: float = 5.0) -> bool:
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.01)
    return pred()
