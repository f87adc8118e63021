"""What training reads: the paired dataset, opened by path (or `fake:N`, `fake.FakePairs`).

Items are dicts of float32 tensors: `human` (1, 100, 100) and `robot`
(1, 100, 100) crops in [-1, 1] (background +1), `joints` (24,) rad canonical,
`human_keypoints` (21, 3) mm camera frame, `human_crop_keypoints` (21, 2) the
same in crop pixels (u, v), `human_crop_depth` (21,) their depths in the
crop's encoding, `robot_keypoints` (20, 3) m palm.
A dataset also tells the joint mapping: `active_joints` (names) and
`fixed_joints` (name -> value for the others).
Several folders joined by commas (`--data A,B`) train as one set (:class:`Joined`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, Dataset

from shadowmap.hand import JOINT_NAMES

from .joints import JointSpace

FAKE_PREFIX = "fake:"
JOIN = ","  # --data A,B: the splits of several folders as one


def data_parts(data: str) -> list[str]:
    """The folders (or fake:N sets) that `data` names: one, or several joined by commas."""
    parts = [p.strip() for p in data.split(JOIN)] if JOIN in data else [data]
    if any(not p for p in parts):
        raise ValueError(f"--data {data!r}: an empty name between commas")
    if len(set(parts)) != len(parts):
        raise ValueError(f"--data {data!r}: a folder named twice")
    return parts


def open_split(
    data: str, split: str, train: bool, hand: Any = None, exclude_subjects: Sequence[int] = ()
) -> Dataset:
    """A split of `data`: a `shadowmap build-dataset` folder, or `fake:N` for the fake set;
    several joined by commas give one :class:`Joined` set.

    `train` turns on augmentation and random robot views; evaluation gets the
    dataset's fixed, documented view so metrics are deterministic.
    `exclude_subjects` drops those subjects' pairs from one built folder.
    """
    parts = data_parts(data)
    if len(exclude_subjects) and (len(parts) > 1 or data.startswith(FAKE_PREFIX)):
        raise ValueError(
            f"--data {data!r}: subjects can be excluded from one built folder only "
            "(subject ids are per folder)"
        )
    if len(parts) > 1:
        return Joined([open_split(p, split, train, hand) for p in parts], parts, hand)
    if data.startswith(FAKE_PREFIX):
        try:
            n = int(data[len(FAKE_PREFIX) :])
        except ValueError:
            raise ValueError(f"--data {data!r}: expected fake:N with an integer N") from None
        sizes = {"train": n, "val": max(n // 10, 8), "test": max(n // 10, 8)}
        if split not in sizes:
            raise ValueError(f"unknown split {split!r}; choose train, val or test")
        from .fake import FakePairs, shadow_space

        return FakePairs(
            sizes[split], seed={"train": 0, "val": 1, "test": 2}[split], space=shadow_space(hand)
        )
    from shadowmap.dataset.torch_dataset import PairDataset  # the zarr store (issue 6)

    check_data(data)
    view = "random" if train else None
    return PairDataset(data, split, view, augment=train, exclude_subjects=exclude_subjects)


def check_data(data: str) -> None:
    """`data` names dataset folders (or fake:N); the message says what one is instead."""
    parts = data_parts(data)
    if len(parts) > 1:
        for p in parts:
            check_data(p)
        return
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


class Joined(Dataset):
    """The same split of several datasets as one: items of the first, then the second, ...

    All must map the same joints (one :class:`JointSpace`); a batch (a list of
    indices) is read part by part and concatenated in the order asked. Subject
    ids are per folder, so a joined set has none (evaluate folders one by one).
    """

    def __init__(self, parts: Sequence[Dataset], names: Sequence[str], hand: Any = None) -> None:
        if len(parts) < 2 or len(parts) != len(names):
            raise ValueError("Joined: two or more datasets, each with its name")
        spaces = [joint_space_of(p, hand) for p in parts]
        for name, space in zip(names[1:], spaces[1:], strict=True):
            if space != spaces[0]:
                raise ValueError(
                    f"--data: {name} maps other joints than {names[0]} "
                    f"(active {[space.names[i] for i in space.active]} against "
                    f"{[spaces[0].names[i] for i in spaces[0].active]}); "
                    "join only folders built with the same retargeting options"
                )
        self.parts, self.joint_space = list(parts), spaces[0]
        self.batched = all(batched(p) for p in parts)
        self.starts = np.cumsum([0] + [len(p) for p in parts])

    def __len__(self) -> int:
        return int(self.starts[-1])

    def _locate(self, i: int) -> tuple[int, int]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} pairs")
        i = int(i) % len(self)
        k = int(np.searchsorted(self.starts, i, side="right")) - 1
        return k, i - int(self.starts[k])

    def __getitem__(self, i):
        if isinstance(i, (int, np.integer)):
            k, j = self._locate(i)
            return self.parts[k][j]
        where = [self._locate(j) for j in i]
        ks = np.array([k for k, _ in where], dtype=np.intp)
        rows: dict[str, list[torch.Tensor]] = {}
        for k in sorted(set(ks.tolist())):
            items = [j for kk, j in where if kk == k]
            if batched(self.parts[k]):
                part = self.parts[k][items]
            else:  # each item read once, then stacked key by key
                got = [self.parts[k][j] for j in items]
                part = {key: torch.stack([g[key] for g in got]) for key in got[0]}
            for key, v in part.items():
                rows.setdefault(key, []).append(v)
        order = torch.from_numpy(np.argsort(np.argsort(ks, kind="stable"), kind="stable"))
        return {key: torch.cat(v)[order] for key, v in rows.items()}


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
    if joints.ndim != 2 or joints.shape[1] != len(JOINT_NAMES) or not len(joints):
        raise ValueError(f"dataset joints have shape {joints.shape}, expected (N, 24)")
    constant = np.ptp(joints, axis=0) < 1e-6
    names = JOINT_NAMES
    active = [n for n, c in zip(names, constant, strict=True) if not c]
    fixed = {n: float(joints[0, i]) for i, n in enumerate(names) if constant[i]}
    return JointSpace.from_hand(active, fixed, hand)


def batched(ds: Dataset) -> bool:
    """Whether `ds[list_of_indices]` returns a whole batch (the zarr PairDataset and a
    keypose FeatureCache do)."""
    return bool(getattr(ds, "batched", False))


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
