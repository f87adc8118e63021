"""Train / validation / test splits by subject, never by frame.

Consecutive frames of one person (or one synthetic hand shape) are near
duplicates; splitting by frame would leak them between train and test.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

SPLITS = ("train", "val", "test")
DEFAULT_FRACTIONS = (0.8, 0.1, 0.1)


def assign_subjects(
    subjects: ArrayLike, fractions: tuple[float, float, float] = DEFAULT_FRACTIONS, seed: int = 0
) -> dict[str, list[int]]:
    """Subject ids per split: a seeded shuffle of the distinct ids, cut by
    ``fractions`` of the subject count. With at least three subjects every
    split gets one; with fewer, val and then test stay empty."""
    ids = np.unique(np.asarray(subjects, dtype=np.int64))
    f = np.asarray(fractions, dtype=np.float64)
    if f.shape != (3,) or not np.isfinite(f).all() or (f < 0).any() or f.sum() <= 0:
        raise ValueError(f"fractions must be three non-negative numbers, got {fractions}")
    f = f / f.sum()
    ids = ids[np.random.default_rng(seed).permutation(len(ids))]
    n = len(ids)
    n_val = int(round(f[1] * n))
    n_test = int(round(f[2] * n))
    if n >= 3:
        n_val = max(n_val, 1 if f[1] > 0 else 0)
        n_test = max(n_test, 1 if f[2] > 0 else 0)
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
