"""The joint space a network predicts: which joints are active, their limits, the fixed rest.

Names and limits come from shadowmap's hand model (`shadowmap.JOINT_NAMES`,
`shadowmap.ShadowHand().lower/.upper`); the active set and the fixed values
come from the dataset's mapping options. A `JointSpace` is recorded in every
checkpoint so evaluation and export need neither the dataset nor a guess.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from shadowmap.hand import JOINT_NAMES, ShadowHand


@dataclass(frozen=True)
class JointSpace:
    names: tuple[str, ...]  # all joints, canonical order
    lower: tuple[float, ...]  # limits of every joint, same order
    upper: tuple[float, ...]
    active: tuple[int, ...]  # indices of the predicted joints, ascending
    fixed: tuple[float, ...]  # value of every joint when not predicted
    # (joint, source, ratio): q[joint] = ratio * q[source], source active (the J1 of a
    # coupled finger follows its J2); such a joint is neither predicted nor scored.
    tied: tuple[tuple[int, int, float], ...] = ()

    def __post_init__(self) -> None:
        n = len(self.names)
        for field in ("lower", "upper", "fixed"):
            if len(getattr(self, field)) != n:
                raise ValueError(
                    f"JointSpace.{field} has {len(getattr(self, field))} values, expected {n}"
                )
        if not self.active:
            raise ValueError("JointSpace.active is empty: at least one joint must be predicted")
        if (
            list(self.active) != sorted(set(self.active))
            or not 0 <= self.active[0] <= self.active[-1] < n
        ):
            raise ValueError(
                f"JointSpace.active must be distinct ascending indices < {n}, got {self.active}"
            )
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
            raise ValueError("JointSpace limits must be finite with lower <= upper")
        fx = np.asarray(self.fixed)
        inactive = np.setdiff1d(np.arange(n), self.active)
        bad = inactive[
            (fx[inactive] < lo[inactive])
            | (fx[inactive] > hi[inactive])
            | ~np.isfinite(fx[inactive])
        ]
        if bad.size:
            raise ValueError(f"fixed values outside the limits for {[self.names[i] for i in bad]}")
        for j, s, r in self.tied:
            if j in self.active or s not in self.active or not np.isfinite(r):
                raise ValueError(
                    f"JointSpace.tied: {self.names[j]} must be inactive and follow an active "
                    f"joint by a finite ratio, got source {self.names[s]}, ratio {r}"
                )

    @classmethod
    def build(
        cls,
        names: Sequence[str],
        lower: Sequence[float],
        upper: Sequence[float],
        active_names: Sequence[str],
        fixed: Mapping[str, float] | Sequence[float],
        tied: Mapping[str, Sequence[Any]] | None = None,
    ) -> JointSpace:
        names = tuple(names)
        tied = dict(tied or {})
        unknown = [a for a in active_names if a not in names]
        if unknown:
            raise ValueError(
                f"active joints {unknown} are not among the hand's joints {list(names)}"
            )
        active = tuple(sorted(names.index(a) for a in set(active_names)))
        if isinstance(fixed, Mapping):
            missing = [
                n
                for i, n in enumerate(names)
                if i not in active and n not in fixed and n not in tied
            ]
            if missing:
                raise ValueError(f"no fixed value given for the inactive joints {missing}")
            vals = [
                float(fixed.get(n, 0.5 * (lo + hi)))
                for n, lo, hi in zip(names, lower, upper, strict=True)
            ]
        else:
            vals = [float(v) for v in fixed]
        for n in tied:  # a placeholder within limits; expand overwrites it
            i = names.index(n)
            vals[i] = float(np.clip(0.0, lower[i], upper[i]))
        links = tuple((names.index(n), names.index(s), float(r)) for n, (s, r) in tied.items())
        return cls(
            names, tuple(map(float, lower)), tuple(map(float, upper)), active, tuple(vals), links
        )

    @classmethod
    def from_hand(
        cls,
        active_names: Sequence[str],
        fixed: Mapping[str, float] | Sequence[float],
        hand: Any = None,
        tied: Mapping[str, Sequence[Any]] | None = None,
    ) -> JointSpace:
        """Limits from shadowmap's hand model (ShadowHand() unless one is given)."""
        hand = ShadowHand() if hand is None else hand
        names = list(getattr(hand, "joint_names", JOINT_NAMES))
        lower, upper = np.asarray(hand.lower, float), np.asarray(hand.upper, float)
        order = [names.index(n) for n in JOINT_NAMES]
        return cls.build(JOINT_NAMES, lower[order], upper[order], active_names, fixed, tied)

    @property
    def active_names(self) -> list[str]:
        return [self.names[i] for i in self.active]

    @property
    def n_active(self) -> int:
        return len(self.active)

    def active_limits(self) -> tuple[torch.Tensor, torch.Tensor]:
        """float32 limits of the active joints, rounded inwards so float32 outputs stay inside."""
        idx = list(self.active)
        lo64, hi64 = np.asarray(self.lower)[idx], np.asarray(self.upper)[idx]
        lo, hi = lo64.astype(np.float32), hi64.astype(np.float32)
        lo = np.where(lo < lo64, np.nextafter(lo, np.float32(np.inf)), lo)
        hi = np.where(hi > hi64, np.nextafter(hi, np.float32(-np.inf)), hi)
        return torch.from_numpy(lo), torch.from_numpy(hi)

    def expand(self, q_active: torch.Tensor) -> torch.Tensor:
        """(N, A) active joints -> (N, 24) full vector with the fixed values elsewhere."""
        if q_active.shape[-1] != self.n_active:
            raise ValueError(
                f"expected {self.n_active} active joint values, got shape {tuple(q_active.shape)}"
            )
        full = torch.tensor(self.fixed, dtype=q_active.dtype, device=q_active.device)
        full = full.expand(*q_active.shape[:-1], len(self.names)).clone()
        full[..., list(self.active)] = q_active
        return self.fill_tied(full)

    def fill_tied(self, full: torch.Tensor) -> torch.Tensor:
        """(..., 24) with every tied joint set from its source (index ops: exports to ONNX)."""
        if not self.tied:
            return full
        dst, src, ratio = zip(*self.tied, strict=True)
        r = torch.tensor(ratio, dtype=full.dtype, device=full.device)
        return full.index_copy(-1, torch.tensor(dst, device=full.device), full[..., list(src)] * r)

    def select(self, q_full: torch.Tensor) -> torch.Tensor:
        """(N, 24) -> (N, A)."""
        if q_full.shape[-1] != len(self.names):
            raise ValueError(
                f"expected {len(self.names)} joint values, got shape {tuple(q_full.shape)}"
            )
        return q_full[..., list(self.active)]

    def to_dict(self) -> dict[str, Any]:
        return {
            "names": list(self.names),
            "lower": list(self.lower),
            "upper": list(self.upper),
            "active": list(self.active),
            "fixed": list(self.fixed),
            "tied": [list(t) for t in self.tied],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> JointSpace:
        try:
            return cls(
                tuple(d["names"]),
                tuple(map(float, d["lower"])),
                tuple(map(float, d["upper"])),
                tuple(map(int, d["active"])),
                tuple(map(float, d["fixed"])),
                tuple((int(j), int(s), float(r)) for j, s, r in d.get("tied", ())),
            )
        except KeyError as e:
            raise ValueError(f"joint space record lacks the field {e}") from None
