"""`fake:N`: a learnable synthetic world for smoke-testing training without a dataset.

`shadowmap train --data fake:N` trains on it (an install check in seconds);
the learning tests use it as a small, deterministic, learnable data set.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from shadowmap.hand import ShadowHand
from shadowmap.spec import CROP, JOINT_NAMES, active_joints

from .joints import JointSpace


def shadow_space(hand: ShadowHand | None = None) -> JointSpace:
    """The Shadow hand with the paper's 17 active joints (wrist and J1s fixed mid-range)."""
    names = list(JOINT_NAMES)
    active = active_joints("fixed")
    h = ShadowHand() if hand is None else hand
    mid = 0.5 * (np.asarray(h.lower, float) + np.asarray(h.upper, float))  # any in-range value
    return JointSpace.from_hand(active, dict(zip(names, mid.tolist(), strict=True)), h)


class FakePairs(Dataset):
    """Learnable synthetic pairs: blobs whose positions follow the joints, differently per domain.

    Each active joint moves one Gaussian blob along a fixed random direction; the
    human view uses other directions, sizes and noise than the robot view, so the
    two domains differ but both determine the joints. Generated per index from
    the seed, so it is deterministic and costs no memory.
    """

    def __init__(
        self, n: int, seed: int = 0, space: JointSpace | None = None, size: int = 100
    ) -> None:
        self.n, self.seed, self.size = n, seed, size
        self.joint_space = space if space is not None else shadow_space()
        self.active_joints = self.joint_space.active_names
        self.fixed_joints = dict(zip(self.joint_space.names, self.joint_space.fixed, strict=True))
        a = self.joint_space.n_active
        g = np.random.default_rng(1234)  # the "world" is shared by all splits
        self._anchor = {d: g.uniform(25, 75, (a, 2)) for d in ("human", "robot")}
        self._dir = {d: g.normal(0, 1, (a, 2)) for d in ("human", "robot")}
        self._sigma = {"human": 7.0, "robot": 5.0}
        self._kp_h = g.normal(0, 40, (a, 21 * 3))
        self._kp_r = g.normal(0, 0.02, (a, 20 * 3))
        self._axis = np.arange(size, dtype=np.float64)

    def __len__(self) -> int:
        return self.n

    def _render(self, u: np.ndarray, domain: str, rng: np.random.Generator) -> np.ndarray:
        pos = self._anchor[domain] + 20.0 * (u[:, None] - 0.5) * self._dir[domain]
        s = self._sigma[domain]
        # separable Gaussians: (K, H, 1) * (K, 1, W), the nearest blob wins
        gy = np.exp(-((self._axis[None] - pos[:, :1]) ** 2) / (2 * s * s))
        gx = np.exp(-((self._axis[None] - pos[:, 1:]) ** 2) / (2 * s * s))
        img = 1.0 - 1.5 * (gy[:, :, None] * gx[:, None, :]).max(0)
        if domain == "human":
            img = img + rng.normal(0, 0.05, img.shape)
        return np.clip(img, -1, 1).astype(np.float32)[None]

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if not 0 <= i < self.n:
            raise IndexError(f"index {i} out of range for {self.n} fake pairs")
        rng = np.random.default_rng((self.seed, i))
        sp = self.joint_space
        lo, hi = (t.numpy().astype(np.float64) for t in sp.active_limits())
        u = rng.uniform(0, 1, sp.n_active)
        q = np.asarray(sp.fixed, np.float64)
        q[list(sp.active)] = lo + u * (hi - lo)
        kp = (u @ self._kp_h).reshape(21, 3)  # blob-like: a smooth function of the joints
        return {
            "human": torch.from_numpy(self._render(u, "human", rng)),
            "robot": torch.from_numpy(self._render(u, "robot", rng)),
            "joints": torch.from_numpy(q.astype(np.float32)),
            "human_keypoints": torch.from_numpy(kp.astype(np.float32) + 500),
            "human_center": torch.full((3,), 500.0),
            "robot_keypoints": torch.from_numpy((u @ self._kp_r).reshape(20, 3).astype(np.float32)),
            "human_crop_keypoints": torch.from_numpy((50.0 + kp[:, :2] / 8.0).astype(np.float32)),
            "human_crop_depth": torch.from_numpy(
                (kp[:, 2] / (CROP.cube_mm / 2)).astype(np.float32)
            ),
        }
