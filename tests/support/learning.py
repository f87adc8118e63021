"""Shared pieces of the learning tests: a tiny branch size, a made-up joint space, stand-ins."""

from __future__ import annotations

from typing import Any

import numpy as np

from shadowmap.learning.fake import FakePairs
from shadowmap.learning.joints import JointSpace
from shadowmap.learning.models import BranchConfig

# small enough that a training epoch on a few hundred pairs takes about a second
TINY = BranchConfig(8, 3, (8, 16, 16), (1, 1, 1), 32, (32, 16))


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


def toy_space(n: int = 24, n_active: int = 17) -> JointSpace:
    """A made-up joint space (not the Shadow hand): tests of code that is hand-agnostic."""
    names = [f"J{i}" for i in range(n)]
    lower = [-0.3 if i % 3 == 0 else 0.0 for i in range(n)]
    upper = [0.3 if i % 3 == 0 else 1.5 for i in range(n)]
    active = names[n - n_active :]
    return JointSpace.build(names, lower, upper, active, [0.0] * n)


def fake_keypoint_fn(space: JointSpace) -> Any:
    """A stand-in FK for tests: a fixed smooth map from joints to 15 points (metres)."""
    g = np.random.default_rng(99)
    w = g.normal(0, 0.03, (len(space.names), 15 * 3))

    def fk(q: np.ndarray) -> np.ndarray:
        return np.sin(np.asarray(q, float)) @ w.reshape(len(space.names), -1)

    return lambda q: fk(q).reshape(len(q), 15, 3)
