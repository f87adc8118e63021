"""Train / validation / test splits under one of two protocols.

``"subject"``: whole subjects (people, or synthetic hand shapes) are held
out, so no frame of a test subject was seen in training. ``"frame"``: a
seeded random split of the frames themselves, the paper's probable protocol
on BigHand. Frames of a continuous recording are near duplicates of their
neighbours, so the frame split leaks them between train and test and scores
higher; it is the only one possible for data without subject ids.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .store import StoreError

SPLITS = ("train", "val", "test")
PROTOCOLS = ("subject", "frame")
DEFAULT_FRACTIONS = (0.8, 0.1, 0.1)
#: With at least this many subjects, at least this many held out for (val, test):
#: one test subject says nothing about the spread between people.
MANY_SUBJECTS, MIN_HELD_OUT = 16, (2, 3)


def default_protocol(spec: dict[str, Any]) -> str:
    """The protocol a build's spec asks for: its ``split``, else ``"frame"`` for
    synthetic sequences and ``"subject"`` otherwise (stores from before the
    option have neither key and read as ``"subject"``)."""
    protocol = spec.get("split") or ("frame" if spec.get("motion") == "sequences" else "subject")
    if protocol not in PROTOCOLS:
        raise ValueError(f"split protocol must be one of {PROTOCOLS}, got {protocol!r}")
    return protocol


def _fractions(fractions: tuple[float, float, float]) -> NDArray[np.float64]:
    f = np.asarray(fractions, dtype=np.float64)
    if f.shape != (3,) or not np.isfinite(f).all() or (f < 0).any() or f.sum() <= 0:
        raise ValueError(f"fractions must be three non-negative numbers, got {fractions}")
    return f / f.sum()


def assign_subjects(
    subjects: ArrayLike, fractions: tuple[float, float, float] = DEFAULT_FRACTIONS, seed: int = 0
) -> dict[str, list[int]]:
    """Subject ids per split: a seeded shuffle of the distinct ids, cut by
    ``fractions`` of the subject count. With at least three subjects every
    split gets one, with at least ``MANY_SUBJECTS`` val and test get
    ``MIN_HELD_OUT``; with fewer than three, val and then test stay empty."""
    ids = np.unique(np.asarray(subjects, dtype=np.int64))
    f = _fractions(fractions)
    ids = ids[np.random.default_rng(seed).permutation(len(ids))]
    n = len(ids)
    n_val = int(round(f[1] * n))
    n_test = int(round(f[2] * n))
    floor = MIN_HELD_OUT if n >= MANY_SUBJECTS else (1, 1) if n >= 3 else (0, 0)
    n_val = max(n_val, floor[0] if f[1] > 0 else 0)
    n_test = max(n_test, floor[1] if f[2] > 0 else 0)
    n_val, n_test = min(n_val, n), min(n_test, max(n - n_val, 0))
    n_train = n - n_val - n_test
    cut = np.cumsum([n_train, n_val])
    parts = np.split(ids, cut)
    return {name: sorted(int(s) for s in part) for name, part in zip(SPLITS, parts, strict=True)}


def split_indices(
    subjects: ArrayLike,
    assignment: dict[str, list[int]],
    split: str,
    valid: ArrayLike | None = None,
) -> NDArray[np.int64]:
    """Pair slots of ``split`` (valid slots only, if a mask is given)."""
    if split not in assignment:
        raise ValueError(f"split must be one of {sorted(assignment)}, got {split!r}")
    mask = np.isin(np.asarray(subjects), np.asarray(assignment[split], dtype=np.int64))
    if valid is not None:
        mask &= np.asarray(valid, dtype=bool)
    return np.flatnonzero(mask)


def _mix(x: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """splitmix64: fixed integer arithmetic, so the split never depends on numpy's RNG."""
    with np.errstate(over="ignore"):
        z = x + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def assign_frames(
    valid: ArrayLike, fractions: tuple[float, float, float] = DEFAULT_FRACTIONS, seed: int = 0
) -> dict[str, NDArray[np.int64]]:
    """Slots per split of the frame protocol: the valid slots ordered by a
    seeded hash of their index and cut by ``fractions`` of their count (so a
    split is recomputed exactly from the valid mask and the seed)."""
    f = _fractions(fractions)
    slots = np.flatnonzero(np.asarray(valid, dtype=bool))
    key = _mix(slots.astype(np.uint64) ^ _mix(np.array([seed], np.uint64)))
    order = slots[np.argsort(key, kind="stable")]
    n_val, n_test = int(round(f[1] * len(slots))), int(round(f[2] * len(slots)))
    parts = np.split(order, [len(slots) - n_val - n_test, len(slots) - n_test])
    return {name: np.sort(p) for name, p in zip(SPLITS, parts, strict=True)}


def split_slots(
    summary: dict[str, Any], subjects: ArrayLike, valid: ArrayLike, split: str
) -> NDArray[np.int64]:
    """The slots of ``split`` as a finished build's summary records them."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    protocol = summary.get("protocol", "subject")
    if protocol == "subject":
        assignment = {k: v["subjects"] for k, v in summary["splits"].items()}
        return split_indices(subjects, assignment, split, valid)
    if protocol != "frame":
        raise StoreError(f"unknown split protocol {protocol!r} in the summary")
    slots = assign_frames(valid, seed=int(summary.get("split_seed", 0)))[split]
    if len(slots) != summary["splits"][split]["pairs"]:
        raise StoreError(
            f"the {split} split has {len(slots)} pairs, the summary records "
            f"{summary['splits'][split]['pairs']}: the store changed after its build"
        )
    return slots
