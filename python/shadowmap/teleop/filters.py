"""Command shaping: joint limits with distal coupling, a per-joint velocity
limit, and the One Euro smoothing filter.

All work on canonical 24-joint vectors (``shadowmap.JOINT_NAMES``) and reuse
their buffers, so the per-frame path allocates almost nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..spec import COUPLED


def coupled_pairs(
    names: Sequence[str], fingers: Sequence[str] | None = None
) -> list[tuple[int, int]]:
    """(J1, J2) index pairs of the tendon-coupled fingers (``spec.COUPLED``: FF, MF,
    RF, LF, not the thumb), or of ``fingers`` (``"FF"``, ...) if given."""
    pairs = COUPLED if fingers is None else [(f"{f}J1", f"{f}J2") for f in fingers]
    names = list(names)
    return [(names.index(a), names.index(b)) for a, b in pairs if a in names and b in names]


class JointLimits:
    """Box limits from the hand model plus the coupling ``J1 <= J2`` on the four fingers.

    ``project`` is the nearest point of that set: clamp, then move a coupled
    pair that breaks ``J1 <= J2`` to its mean (the Euclidean projection onto
    the half-space), then clamp again. ``velocity`` (rad/s per joint, the
    URDF's for :meth:`from_hand`) is the default and the ceiling of every
    :class:`VelocityLimiter` on these limits; None: no ceiling, vmax required.
    """

    def __init__(
        self,
        names: Sequence[str],
        lower: ArrayLike,
        upper: ArrayLike,
        velocity: ArrayLike | None = None,
    ) -> None:
        self.names = tuple(names)
        self.lower = np.array(lower, dtype=np.float64)
        self.upper = np.array(upper, dtype=np.float64)
        n = len(self.names)
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise ValueError(
                f"JointLimits: {n} names but limits of shape {self.lower.shape}/{self.upper.shape}"
            )
        if not (np.isfinite(self.lower).all() and np.isfinite(self.upper).all()):
            raise ValueError("JointLimits: limits must be finite")
        if (self.lower > self.upper).any():
            bad = [self.names[i] for i in np.flatnonzero(self.lower > self.upper)]
            raise ValueError(f"JointLimits: lower > upper for {bad}")
        self.velocity = None if velocity is None else np.array(velocity, dtype=np.float64)
        if self.velocity is not None and not (
            self.velocity.shape == (n,)
            and np.isfinite(self.velocity).all()
            and (self.velocity > 0).all()
        ):
            raise ValueError(f"JointLimits: velocity must be {n} positive finite values")
        pairs = coupled_pairs(self.names)
        self.j1 = np.array([a for a, _ in pairs], dtype=np.intp)
        self.j2 = np.array([b for _, b in pairs], dtype=np.intp)

    @classmethod
    def from_hand(cls, hand) -> JointLimits:
        return cls(hand.joint_names, hand.lower, hand.upper, hand.velocity)

    @property
    def dof(self) -> int:
        return len(self.names)

    def project(
        self, q: NDArray[np.float64], out: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Nearest in-limit, coupling-respecting vector; ``q`` must be finite."""
        out = np.clip(q, self.lower, self.upper, out=out)
        if self.j1.size:
            a, b = out[self.j1], out[self.j2]
            bad = a > b
            if bad.any():
                m = 0.5 * (a + b)
                out[self.j1[bad]] = m[bad]
                out[self.j2[bad]] = m[bad]
                np.clip(out, self.lower, self.upper, out=out)
        return out

    def violations(self, q: NDArray[np.float64], tol: float = 1e-9) -> list[str]:
        """What is wrong with ``q`` (empty when it is finite, in limits and coupled)."""
        if q.shape != (self.dof,):
            return [f"shape {q.shape}, expected ({self.dof},)"]
        if not np.isfinite(q).all():
            return [f"non-finite {[self.names[i] for i in np.flatnonzero(~np.isfinite(q))]}"]
        out = []
        lo = np.flatnonzero(q < self.lower - tol)
        hi = np.flatnonzero(q > self.upper + tol)
        out += [f"{self.names[i]}={q[i]:.4f} below {self.lower[i]:.4f}" for i in lo]
        out += [f"{self.names[i]}={q[i]:.4f} above {self.upper[i]:.4f}" for i in hi]
        for a, b in zip(self.j1, self.j2, strict=True):
            if q[a] > q[b] + tol:
                out.append(f"{self.names[a]}={q[a]:.4f} > {self.names[b]}={q[b]:.4f} (coupling)")
        return out


class VelocityLimiter:
    """Caps each joint's speed: ``|q - q_prev| <= vmax * dt``.

    ``vmax`` (rad/s, one or per joint) defaults to ``limits.velocity`` and may
    not exceed it: a faster request is refused, not clamped. ``dt`` is capped
    at ``max_dt`` so that after a pause (lost hand, stalled camera) the hand
    resumes at the limited speed instead of jumping. Coupled joints share the
    smaller of their two limits, which keeps ``J1 <= J2`` true through the
    step (the step is monotone in both arguments).
    """

    def __init__(
        self, limits: JointLimits, vmax: float | ArrayLike | None = None, max_dt: float = 0.1
    ) -> None:
        ceiling = limits.velocity
        if vmax is None:
            if ceiling is None:
                raise ValueError("no velocity limit: these joint limits carry none, pass vmax")
            vmax = ceiling
        v = np.broadcast_to(np.asarray(vmax, dtype=np.float64), (limits.dof,)).copy()
        if not (np.isfinite(v).all() and (v > 0).all()):
            raise ValueError(f"velocity limit must be positive and finite, got {vmax}")
        if ceiling is not None and (v > ceiling).any():
            fast = [
                f"{limits.names[i]} {v[i]:g} > {ceiling[i]:g}" for i in np.flatnonzero(v > ceiling)
            ]
            raise ValueError(
                f"velocity limit above the hand model's ({', '.join(fast[:3])}"
                f"{', ...' if len(fast) > 3 else ''} rad/s); the URDF's limits are the maximum"
            )
        if not (np.isfinite(max_dt) and max_dt > 0):
            raise ValueError(f"max_dt must be positive, got {max_dt}")
        for a, b in zip(limits.j1, limits.j2, strict=True):
            v[a] = v[b] = min(v[a], v[b])
        self.vmax = v
        self.max_dt = float(max_dt)
        self._step = np.empty_like(v)

    def apply(
        self,
        prev: NDArray[np.float64],
        target: NDArray[np.float64],
        dt: float,
        out: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """``prev`` moved toward ``target`` by at most ``vmax * min(dt, max_dt)``."""
        dt = min(max(float(dt), 0.0), self.max_dt)
        np.multiply(self.vmax, dt, out=self._step)
        np.subtract(target, prev, out=out)
        np.clip(out, -self._step, self._step, out=out)
        out += prev
        return out


class OneEuroFilter:
    """The One Euro filter (Casiez et al., CHI 2012), one per joint, vectorised.

    A low-pass whose cutoff rises with speed: ``cutoff = min_cutoff + beta *
    |dx/dt|``. Low ``min_cutoff`` removes jitter at rest; higher ``beta``
    removes lag in fast motion. Times in seconds, cutoffs in Hz.
    """

    def __init__(self, min_cutoff: float = 1.5, beta: float = 0.5, d_cutoff: float = 1.0) -> None:
        for name, v in (("min_cutoff", min_cutoff), ("beta", beta), ("d_cutoff", d_cutoff)):
            if not (np.isfinite(v) and v >= 0) or (name != "beta" and v == 0):
                raise ValueError(f"OneEuroFilter.{name} must be positive and finite, got {v}")
        self.min_cutoff, self.beta, self.d_cutoff = float(min_cutoff), float(beta), float(d_cutoff)
        self.reset()

    def reset(self) -> None:
        self._x: NDArray[np.float64] | None = None
        self._dx: NDArray[np.float64] | None = None
        self._t = 0.0

    @staticmethod
    def _alpha(cutoff, dt: float):
        tau = 1.0 / (2.0 * np.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, x: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """The filtered value of ``x`` sampled at time ``t`` (a fresh array)."""
        if self._x is None or t <= self._t:
            # first sample, or a clock that did not advance: nothing to smooth over
            if self._x is None:
                self._x, self._dx = (
                    x.astype(np.float64, copy=True),
                    np.zeros_like(x, dtype=np.float64),
                )
                self._t = t
            return self._x.copy()
        dt = t - self._t
        dx = (x - self._x) / dt
        self._dx += self._alpha(self.d_cutoff, dt) * (dx - self._dx)
        a = self._alpha(self.min_cutoff + self.beta * np.abs(self._dx), dt)
        self._x += a * (x - self._x)
        self._t = t
        return self._x.copy()
