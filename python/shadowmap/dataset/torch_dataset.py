"""The PyTorch ``Dataset`` over a built store.

Items are dicts: ``human`` (1, H, W) float32, ``robot`` (1, H, W) float32
(or (V, H, W) with ``view="all"``), ``joints`` (24,) float32, canonical
order, ``human_keypoints`` (21, 3) float32 mm camera frame, ``human_center``
(3,) float32 the crop centre, mm camera frame,
``human_crop_keypoints`` (21, 2) float32 the same in crop pixels (u, v),
``human_crop_depth`` (21,) float32 their depths in the crop's encoding,
``robot_keypoints`` (20, 3) float32 m palm frame, plus ``view`` and
``index`` (the store slot).

Robot view: uniformly random per item in training; at evaluation the fixed
``EVAL_VIEW`` (the frontal camera, view 0) or all of them, so metrics are
deterministic. Augmentation (training only by default) is the paper's:
in-plane rotation about the crop centre, with nearest-neighbour resampling
(no depths invented across the silhouette) and the rotated-in corners set to
the background value, and a depth shift of the hand pixels; the human
keypoints get the same rotation and shift, and ``human_center`` the same
rotation (a camera roll: the hand turns rigidly), so they stay consistent
with the image. Joint angles are unchanged by either
(``shadowmap.vision.augment``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from shadowmap.vision import DEFAULT_CROP, augment_batch, crop_depths, crop_pixels

from .finalize import load_summary
from .reader import ImageReader
from .splits import split_slots
from .store import PairStore, StoreError

#: The robot view used at evaluation when one view is asked for.
EVAL_VIEW = 0


class PairDataset(torch.utils.data.Dataset):
    """Pairs of one split of a completed build, under the build's ``protocol``.

    ``protocol`` (``"subject"`` or ``"frame"``), ``motion`` (``"frames"`` or
    ``"sequences"``) and ``subjects`` (per item) describe what is held out.

    ``view``: ``"random"`` (default for ``split="train"``), an int (default
    ``EVAL_VIEW`` otherwise) or ``"all"``. ``augment`` defaults to training
    only; ``rotation_deg`` is the half-range of the uniform rotation,
    ``depth_shift_mm`` that of the uniform depth shift. ``exclude_subjects``
    drops those subjects' pairs (each must be in the split): a hand that
    other builds train on, such as subject 0, the average hand.
    """

    batched = True  # ds[list of items] is a whole batch (learning.data.make_loader)

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        view: str | int | None = None,
        augment: bool | None = None,
        rotation_deg: float = 180.0,
        depth_shift_mm: float = 20.0,
        exclude_subjects: Sequence[int] = (),
    ):
        self.store = PairStore.open(Path(root))
        summary = load_summary(self.store.root)
        if summary is None or not summary.get("complete") or "splits" not in summary:
            raise StoreError(
                f"{root}: the build is not complete; run build-dataset again to finish it"
            )
        self.store.check_files()
        group = self.store.group()
        subjects, valid = group["subject"][:], group["valid"][:]
        self.slots = split_slots(summary, subjects, valid, split)
        if len(exclude_subjects):
            self.slots = _without(self.slots, subjects, exclude_subjects, f"{root} {split}")
        self.split = split
        self.protocol: str = summary.get("protocol", "subject")
        self.subjects = subjects[self.slots].astype(np.int64)  # per item, for per-subject scores
        self.views = self.store.fields["robot"].shape[0]
        view = ("random" if split == "train" else EVAL_VIEW) if view is None else view
        if not (view in ("random", "all") or (isinstance(view, int) and 0 <= view < self.views)):
            raise ValueError(f"view must be 'random', 'all' or 0..{self.views - 1}, got {view!r}")
        self.view = view
        self.augment = split == "train" if augment is None else bool(augment)
        if rotation_deg < 0 or depth_shift_mm < 0:
            raise ValueError("rotation_deg and depth_shift_mm must be >= 0")
        self.rotation_deg, self.depth_shift_mm = float(rotation_deg), float(depth_shift_mm)
        attrs = group.attrs.asdict().get("shadowmap", {})
        # BigHand is recorded as 30 Hz sequences; synthetic sets say how they were drawn.
        self.motion: str = attrs.get("motion") or (
            "sequences" if attrs.get("source") == "bighand" else "frames"
        )
        crop = attrs.get("crop", {})
        cube = crop.get("cube", DEFAULT_CROP.cube)
        self.cube_xy_mm, self.cube_z_mm = (float(cube[0]), float(cube[1])), float(cube[2])
        take = self.slots
        self.joints = group["joints"][:][take].astype(np.float32)
        self.human_kp = group["human_keypoints"][:][take].astype(np.float32)
        self.robot_kp = group["robot_keypoints"][:][take].astype(np.float32)
        self.center = group["human_center"][:][take].astype(np.float64)
        self.human = ImageReader(self.store, "human")
        self.robot = ImageReader(self.store, "robot")
        self._rng: np.random.Generator | None = None  # per process, see rng()
        self._rng_seed: int | None = None

    def __len__(self) -> int:
        return len(self.slots)

    def rng(self) -> np.random.Generator:
        # One stream per DataLoader worker, from torch's per-worker seed.
        seed = torch.initial_seed()
        if self._rng is None or self._rng_seed != seed:
            self._rng, self._rng_seed = np.random.default_rng(seed), seed
        return self._rng

    def _index(self, i: int) -> int:
        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} pairs")
        return int(i) % len(self)

    def __getitem__(self, i):
        """One item for an int; a batch (the same keys, stacked) for a sequence
        of ints, which is what ``loader`` asks for (no per-item collation)."""
        if isinstance(i, (int, np.integer)):
            batch = self._batch([self._index(i)])
            return {k: v[0] if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
        return self._batch([self._index(j) for j in i])

    def _batch(self, items: list[int]) -> dict[str, torch.Tensor]:
        n = len(items)
        h, w = self.human.image_shape
        nv = self.views if self.view == "all" else 1
        human_t, robot_t = _empty((n, 1, h, w)), _empty((n, nv, h, w))
        human, robot = human_t.numpy(), robot_t.numpy()
        hkp = self.human_kp[items].copy()
        center = self.center[items].astype(np.float32)
        views = np.full(n, -1, np.int64)
        rng = self.rng() if self.augment or self.view == "random" else None
        for j, i in enumerate(items):
            slot = int(self.slots[i])
            human[j, 0] = self.human.read(slot)
            if self.view == "all":
                robot[j] = self.robot.read_pair(slot)
                continue
            v = int(rng.integers(self.views)) if self.view == "random" else int(self.view)
            robot[j, 0] = self.robot.read(slot, v)
            views[j] = v
        if self.augment:
            angles = rng.uniform(-self.rotation_deg, self.rotation_deg, n)
            shifts = rng.uniform(-self.depth_shift_mm, self.depth_shift_mm, n)
            hkp, center = augment_batch(human[:, 0], hkp, center, angles, shifts, self.cube_z_mm)
        return {
            "human": human_t,
            "robot": robot_t,
            "joints": torch.from_numpy(self.joints[items]),
            "human_keypoints": torch.from_numpy(hkp),
            "human_center": torch.from_numpy(center),
            "human_crop_keypoints": torch.from_numpy(crop_pixels(hkp, center, self.cube_xy_mm, w)),
            "human_crop_depth": torch.from_numpy(crop_depths(hkp, center, self.cube_z_mm)),
            "robot_keypoints": torch.from_numpy(self.robot_kp[items]),
            "view": torch.from_numpy(views),
            "index": torch.from_numpy(self.slots[items].astype(np.int64)),
        }


def _empty(shape: tuple[int, ...]) -> torch.Tensor:
    """A float32 batch buffer; in a DataLoader worker it is allocated in shared
    memory, so handing it to the main process copies nothing."""
    t = torch.empty(shape, dtype=torch.float32)
    return t.share_memory_() if torch.utils.data.get_worker_info() is not None else t


def loader(
    dataset: PairDataset,
    batch_size: int = 256,
    shuffle: bool | None = None,
    num_workers: int = 2,
    drop_last: bool = False,
    **kwargs,
) -> torch.utils.data.DataLoader:
    """A DataLoader that fetches whole batches from ``dataset`` (one call per
    batch instead of per item plus collation: several times faster).
    ``shuffle`` defaults to training splits only."""
    shuffle = dataset.split == "train" if shuffle is None else shuffle
    base = torch.utils.data.RandomSampler(dataset) if shuffle else range(len(dataset))
    sampler = torch.utils.data.BatchSampler(base, batch_size, drop_last)
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=None,
        sampler=sampler,
        num_workers=num_workers,
        **{"persistent_workers": num_workers > 0, **kwargs},
    )


def _without(
    slots: np.ndarray, subjects: np.ndarray, drop: Sequence[int], where: str
) -> np.ndarray:
    """`slots` less those of the subjects in `drop`, each of which must be there."""
    present = set(np.unique(subjects[slots]).tolist())
    missing = sorted(int(s) for s in drop if int(s) not in present)
    if missing:
        raise ValueError(
            f"exclude subjects {missing}: not in the {where} split "
            f"(its subjects: {sorted(present)})"
        )
    kept = slots[~np.isin(subjects[slots], np.asarray(drop, dtype=subjects.dtype))]
    if not len(kept):
        raise ValueError(f"exclude subjects {sorted(drop)}: nothing left of the {where} split")
    return kept
