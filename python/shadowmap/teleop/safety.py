"""The safety guard between the network and the robot, and the invariant check.

Every command the guard emits is finite, inside the joint limits, respects the
distal coupling, moves no joint faster than its velocity limit since the last
command, and keeps every link pair at least ``margin`` apart (self-collision
through the Rust core). Anything else is projected, backed off along the
segment from the last safe pose, or replaced by the last safe pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .filters import JointLimits, OneEuroFilter, VelocityLimiter

#: The guard's default minimum link distance (m). Human fingers touch: 30 % of the
#: retargeted labels of smooth clips sit 0.075-0.5 mm from contact (fingers together, a
#: fist), so a 1 mm margin refused a third of the true poses and held the hand instead
#: (docs/teleop.md, "Collision margin"). 0.1 mm still keeps every pair apart.
MARGIN_M = 0.0001


class CollisionChecker(Protocol):
    """Signed minimum distance (m, negative = penetration) between link pairs.

    An optional ``make_safe(q) -> (q_safe, ok)`` projects to a nearby
    collision-free pose; without it the guard backs off along the segment.
    """

    def min_distance(self, q: NDArray[np.float64]) -> float: ...


class CoreCollision:
    """The Rust core's checker: ``ShadowHand.min_distance`` and ``ShadowHand.make_safe``."""

    def __init__(self, hand, margin: float = MARGIN_M) -> None:
        if not hasattr(hand, "min_distance"):
            raise RuntimeError(
                "this shadowmap build has no self-collision checker (ShadowHand.min_distance); "
                "the teleop loop will not command a robot without one"
            )
        self.hand = hand
        # make_safe's margin is a soft penalty: aim past the guard's hard margin
        self._safe_margin = margin + 0.002

    def min_distance(self, q: NDArray[np.float64]) -> float:
        return float(self.hand.min_distance(q))

    def make_safe(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        q_safe, ok = self.hand.make_safe(q, margin=self._safe_margin, tolerance=0.0)
        return np.asarray(q_safe, dtype=np.float64), bool(ok)


@dataclass(frozen=True)
class Verdict:
    """What the guard made of one prediction."""

    q: NDArray[np.float64]  # the command (a fresh array, safe to keep)
    status: str  # ok | clamped | projected | backed-off | hold
    reason: str = ""  # why, when not ok
    distance: float = float("nan")  # min link distance of the command, m


class SafetyGuard:
    """Turns raw predictions into safe commands, one per call, in time order.

    ``t`` is a monotonic time in seconds; the velocity limit is measured
    between consecutive emitted commands.
    """

    def __init__(
        self,
        limits: JointLimits,
        collision: CollisionChecker,
        vmax: float | ArrayLike | None = None,  # default and ceiling: limits.velocity
        max_dt: float = 0.1,
        smoothing: OneEuroFilter | None = None,
        margin: float = MARGIN_M,
        home: ArrayLike | None = None,
        bisect_steps: int = 8,
    ) -> None:
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"collision margin must be >= 0, got {margin}")
        self.limits = limits
        self.collision = collision
        self.velocity = VelocityLimiter(limits, vmax, max_dt)
        self.smoothing = smoothing
        self.margin = float(margin)
        self.bisect_steps = int(bisect_steps)
        h = np.zeros(limits.dof) if home is None else np.asarray(home, dtype=np.float64)
        if h.shape != (limits.dof,) or not np.isfinite(h).all():
            raise ValueError(f"home pose must be {limits.dof} finite values, got shape {h.shape}")
        self.home = limits.project(h.copy())
        d = collision.min_distance(self.home)
        if not d >= self.margin:
            raise ValueError(f"home pose is in self-collision (min distance {d * 1e3:.2f} mm)")
        self.home_distance = d
        self.last = self.home.copy()
        self.t_last: float | None = None
        self._cand = np.empty(limits.dof)

    def reset(self, t: float | None = None) -> Verdict:
        """Back to the home pose (the first command of a session)."""
        self.last = self.home.copy()
        self.t_last = t
        if self.smoothing is not None:
            self.smoothing.reset()
        return Verdict(self.last.copy(), "hold", "start at home pose", self.home_distance)

    def resync(self, q: NDArray[np.float64], t: float) -> None:
        """The robot was last sent ``q`` at ``t`` (not this guard's own last output)."""
        self.last, self.t_last = np.array(q, dtype=np.float64), t

    def hold(self, t: float, reason: str) -> Verdict:
        """Re-send the last safe command."""
        self.t_last = t
        return Verdict(self.last.copy(), "hold", reason, float("nan"))

    def _safe(self, q: NDArray[np.float64]) -> tuple[bool, float]:
        d = self.collision.min_distance(q)
        return bool(d >= self.margin), d

    def step(self, q_raw: ArrayLike, t: float) -> Verdict:
        q = np.asarray(q_raw, dtype=np.float64)
        if q.shape != (self.limits.dof,):
            return self.hold(t, f"prediction has shape {q.shape}, expected ({self.limits.dof},)")
        bad = ~np.isfinite(q)
        if bad.any():
            names = [self.limits.names[i] for i in np.flatnonzero(bad)]
            return self.hold(
                t, f"non-finite prediction for {names[:4]}{'...' if len(names) > 4 else ''}"
            )
        target = self.limits.project(q)
        clamped = not np.allclose(target, q, rtol=0.0, atol=1e-9)
        if self.smoothing is not None:
            target = self.limits.project(self.smoothing(target, t))
        dt = self.velocity.max_dt if self.t_last is None else t - self.t_last
        cand = self.velocity.apply(self.last, target, dt, out=self._cand)
        ok, d = self._safe(cand)
        status = "clamped" if clamped else "ok"
        if not ok:
            q_new, status, d = self._resolve(target, cand, dt)
            if q_new is None:
                return self.hold(t, f"collision (min distance {d * 1e3:.1f} mm)")
            cand = q_new
        self.last = cand.copy()
        self.t_last = t
        return Verdict(self.last.copy(), status, "" if status == "ok" else status, d)

    def _projection(self, q: NDArray[np.float64], make_safe) -> NDArray[np.float64] | None:
        s, ok = make_safe(q.copy())
        s = np.asarray(s, dtype=np.float64)
        if not (ok and s.shape == q.shape and np.isfinite(s).all()):
            return None
        return self.limits.project(s)

    def _resolve(
        self, target: NDArray[np.float64], cand: NDArray[np.float64], dt: float
    ) -> tuple[NDArray[np.float64] | None, str, float]:
        """A collision-free replacement for ``cand`` (the speed-limited step toward
        ``target``) that still obeys limits and speed."""
        make_safe = getattr(self.collision, "make_safe", None)
        toward = cand
        if make_safe is not None:
            # head for the nearest safe pose to the target; failing that, slide: the
            # safe pose nearest to that step (or to the plain step), itself speed-limited
            st = self._projection(target, make_safe)
            if st is not None:
                toward = self.velocity.apply(self.last, st, dt, out=np.empty_like(st))
            for q in (
                toward,
                self._projection(toward, make_safe),
                self._projection(cand, make_safe),
            ):
                if q is None or q is cand:
                    continue
                q = self.velocity.apply(self.last, q, dt, out=np.empty_like(q))
                ok, d = self._safe(q)
                if ok:
                    return q, "projected", d
        # Every point of the segment last -> toward obeys limits, coupling and
        # speed (convex constraints); find a far collision-free one.
        step = toward - self.last
        lo, hi, d_lo = 0.0, 1.0, float("nan")
        for _ in range(self.bisect_steps):
            mid = 0.5 * (lo + hi)
            ok, d = self._safe(self.last + mid * step)
            if ok:
                lo, d_lo = mid, d
            else:
                hi = mid
        if lo == 0.0:
            return None, "hold", self.collision.min_distance(cand)
        return self.last + lo * step, "backed-off", d_lo

    def violations(
        self, q: NDArray[np.float64], prev: NDArray[np.float64] | None, dt: float
    ) -> list[str]:
        return command_violations(
            q, prev, dt, self.limits, self.velocity.vmax, self.collision, self.margin
        )


def command_violations(
    q: NDArray[np.float64],
    prev: NDArray[np.float64] | None,
    dt: float,
    limits: JointLimits,
    vmax: NDArray[np.float64],
    collision: CollisionChecker,
    margin: float = 0.0,
    tol: float = 1e-9,
) -> list[str]:
    """Every way command ``q`` (sent ``dt`` s after ``prev``) is unsafe; empty when safe."""
    out = limits.violations(q, tol)
    if out:
        return out
    if prev is not None:
        fast = np.flatnonzero(np.abs(q - prev) > vmax * max(dt, 0.0) + tol)
        out += [
            f"{limits.names[i]} moves {abs(q[i] - prev[i]):.4f} rad in {dt * 1e3:.1f} ms "
            f"(limit {vmax[i]:.2f} rad/s)"
            for i in fast
        ]
    d = collision.min_distance(q)
    if not d >= margin - tol:
        out.append(f"self-collision: min link distance {d * 1e3:.2f} mm")
    return out


def make_guard(
    hand,
    vmax: float | ArrayLike | None = None,
    min_cutoff: float = 1.5,
    beta: float = 0.5,
    margin: float = MARGIN_M,
    smoothing: bool = True,
    collision: CollisionChecker | None = None,
) -> SafetyGuard:
    """The guard for ``hand``: its limits and velocity limits (``vmax`` at most those),
    the core's self-collision, One Euro smoothing."""
    return SafetyGuard(
        JointLimits.from_hand(hand),
        collision if collision is not None else CoreCollision(hand, margin),
        vmax=vmax,
        smoothing=OneEuroFilter(min_cutoff, beta) if smoothing else None,
        margin=margin,
    )
