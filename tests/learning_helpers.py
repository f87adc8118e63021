"""Shared fixtures for the learning tests: a tiny branch size and a learnable fake world."""

from __future__ import annotations

import numpy as np
import pytest

from shadowmap.learning import models
from shadowmap.learning.data import FakePairs
from shadowmap.learning.models import BranchConfig

# small enough that a training epoch on a few hundred pairs takes about a second
TINY = BranchConfig(8, 3, (8, 16, 16), (1, 1, 1), 32, (32, 16))


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setitem(models.CONFIGS, "tiny", TINY)
    return "tiny"


def fake_retarget(ds: FakePairs, n: int = 400):
    """A stand-in for shadowmap.retarget in the fake world: least squares keypoints -> joints."""
    items = [ds[i] for i in range(n)]
    kp = np.stack(
        [(it["human_keypoints"] - it["human_keypoints"][:1]).numpy().ravel() for it in items]
    )
    q = np.stack([it["joints"].numpy() for it in items])
    a = np.c_[kp, np.ones(len(kp))]
    w, *_ = np.linalg.lstsq(a, q, rcond=None)
    sp = ds.joint_space
    lo, hi = np.asarray(sp.lower), np.asarray(sp.upper)

    def retarget(keypoints_mm: np.ndarray) -> np.ndarray:
        flat = keypoints_mm.reshape(len(keypoints_mm), -1)
        return np.clip(np.c_[flat, np.ones(len(flat))] @ w, lo, hi)

    return retarget
