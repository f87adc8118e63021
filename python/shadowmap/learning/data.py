"""What training reads: the paired dataset, opened by path, and a learnable fake for tests.

Items are dicts of float32 tensors: `human` (1, 100, 100) and `robot`
(1, 100, 100) crops in [-1, 1] (background +1), `joints` (24,) rad canonical,
`human_keypoints` (21, 3) mm camera frame, `human_crop_keypoints` (21, 2) the
same in crop pixels (u, v), `human_crop_depth` (21,) their depths in the
crop's encoding, `robot_keypoints` (20, 3) m palm.
A dataset also tells the joint mapping: `active_joints` (names) and
`fixed_joints` (name -> value for the others).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, Dataset

from shadowmap.spec import CROP

from .joints import JointSpace

FAKE_PREFIX = "fake:"


def open_split(data: str, split: str, train: bool, hand: Any = None) -> Dataset:
    """A split of `data`: a `shadowmap build-dataset` folder, or `fake:N` for the fake set.

    `train` turns on augmentation and random robot views; evaluation gets the
    dataset's fixed, documented view so metrics are deterministic.
    """
    if data.startswith(FAKE_PREFIX):
        try:
            n = int(data[len(FAKE_PREFIX) :])
        except ValueError:
            raise ValueError(f"--data {data!r}: expected fake:N with an integer N") from None
        sizes = {"train": n, "val": max(n // 10, 8), "test": max(n // 10, 8)}
        if split not in sizes:
            raise ValueError(f"unknown split {split!r}; choose train, val or test")
        return FakePairs(
            sizes[split], seed={"train": 0, "val": 1, "test": 2}[split], space=_fake_space(hand)
        )
    from shadowmap.dataset.torch_dataset import PairDataset  # the zarr store (issue 6)

    check_data(data)
    return PairDataset(data, split=split, view="random" if train else None, augment=train)


def check_data(data: str) -> None:
    """`data` names a dataset folder (or fake:N); the message says what it is instead."""
    if data.startswith(FAKE_PREFIX):
        return
    from shadowmap.dataset.store import MANIFEST, PairStore

    path = Path(data)
    if not path.is_dir():
        what = "is a file, not a dataset folder" if path.exists() else "no such folder"
        raise FileNotFoundError(f"--data {data}: {what}")
    if not (path / MANIFEST).is_file():
        parent = (path.parent / MANIFEST).is_file()  # e.g. DIR/pairs.zarr given for DIR
        hint = f"; did you mean its parent, {path.parent}?" if parent else ""
        raise FileNotFoundError(f"--data {data} is not a dataset folder (no {MANIFEST}){hint}")
    PairStore.open(path)  # a foreign or corrupted store says so (StoreError)


def joint_space_of(ds: Dataset, hand: Any = None) -> JointSpace:
    """The dataset's mapping (active joints, fixed values) with the hand model's limits.

    In order: the dataset's own `joint_space` / `active_joints` + `fixed_joints`;
    the store's retargeting options with those keys; else inferred from the
    joints themselves (a joint constant over the split is fixed at its value).
    """
    space = getattr(ds, "joint_space", None)
    if isinstance(space, JointSpace):
        return space
    active, fixed = getattr(ds, "active_joints", None), getattr(ds, "fixed_joints", None)
    tied = getattr(ds, "tied_joints", None)
    if active is None or fixed is None:
        opts = _store_attrs(ds).get("retarget_options") or {}
        active, fixed = opts.get("active_joints"), opts.get("fixed_joints")
        tied = opts.get("tied_joints")
    if active is None or fixed is None:
        joints = getattr(ds, "joints", None)
        if joints is None:
            raise ValueError(f"{type(ds).__name__} tells neither its active joints nor its joints")
        return _inferred_space(np.asarray(joints, np.float64), hand)
    return JointSpace.from_hand(list(active), fixed, hand, tied)


def _store_attrs(ds: Dataset) -> dict[str, Any]:
    store = getattr(ds, "store", None)
    try:
        return dict(store.group().attrs.asdict().get("shadowmap", {}))
    except AttributeError:
        return {}


def _inferred_space(joints: np.ndarray, hand: Any) -> JointSpace:
    import shadowmap

    if joints.ndim != 2 or joints.shape[1] != len(shadowmap.JOINT_NAMES) or not len(joints):
        raise ValueError(f"dataset joints have shape {joints.shape}, expected (N, 24)")
    constant = np.ptp(joints, axis=0) < 1e-6
    names = shadowmap.JOINT_NAMES
    active = [n for n, c in zip(names, constant, strict=True) if not c]
    fixed = {n: float(joints[0, i]) for i, n in enumerate(names) if constant[i]}
    return JointSpace.from_hand(active, fixed, hand)


def batched(ds: Dataset) -> bool:
    """Whether `ds[list_of_indices]` returns a whole batch (the zarr PairDataset does)."""
    return type(ds).__name__ == "PairDataset"


def make_loader(
    ds: Dataset,
    batch_size: int,
    sampler: Any = None,
    workers: int = 0,
    drop_last: bool = False,
    **kw: Any,
) -> DataLoader:
    """A DataLoader that asks batched datasets for whole batches (no per-item collation)."""
    if batched(ds):
        base = sampler if sampler is not None else range(len(ds))
        bs = BatchSampler(base, batch_size, drop_last)
        return DataLoader(ds, batch_size=None, sampler=bs, num_workers=workers, **kw)
    return DataLoader(
        ds, batch_size=batch_size, sampler=sampler, num_workers=workers, drop_last=drop_last, **kw
    )


def _fake_space(hand: Any) -> JointSpace:
    """The Shadow hand with the paper's 17 active joints when available, else a toy space."""
    try:
        import shadowmap

        names = list(shadowmap.JOINT_NAMES)
        active = [n for n in names if n[:2] != "WR" and not n.endswith("J1")]
        h = shadowmap.ShadowHand() if hand is None else hand
        mid = 0.5 * (
            np.asarray(h.lower, float) + np.asarray(h.upper, float)
        )  # fake data: any in-range value
        return JointSpace.from_hand(active, dict(zip(names, mid.tolist(), strict=True)), h)
    except (ImportError, AttributeError):
        return toy_space()


def toy_space(n: int = 24, n_active: int = 17) -> JointSpace:
    """A made-up joint space for tests that must run without the extension (not the Shadow hand)."""
    names = [f"J{i}" for i in range(n)]
    lower = [-0.3 if i % 3 == 0 else 0.0 for i in range(n)]
    upper = [0.3 if i % 3 == 0 else 1.5 for i in range(n)]
    active = names[n - n_active :]
    return JointSpace.build(names, lower, upper, active, [0.0] * n)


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
        self.joint_space = space if space is not None else toy_space()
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


def fake_keypoint_fn(space: JointSpace) -> Any:
    """A stand-in FK for tests: a fixed smooth map from joints to 15 points (metres)."""
    g = np.random.default_rng(99)
    w = g.normal(0, 0.03, (len(space.names), 15 * 3))

    def fk(q: np.ndarray) -> np.ndarray:
        return np.sin(np.asarray(q, float)) @ w.reshape(len(space.names), -1)

    return lambda q: fk(q).reshape(len(q), 15, 3)


def batch_to(
    batch: Mapping[str, torch.Tensor],
    device: torch.device,
    keys: Sequence[str],
    channels_last: bool,
) -> dict[str, torch.Tensor]:
    out = {}
    for k in keys:
        t = batch[k].to(device, non_blocking=True)
        if channels_last and t.dim() == 4:
            t = t.contiguous(memory_format=torch.channels_last)
        out[k] = t
    return out
