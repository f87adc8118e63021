"""The PyTorch Dataset and subject splits (augmentation: tests/vision/test_augment.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from shadowmap.dataset import StoreError, assign_subjects, build, split_indices
from shadowmap.dataset.torch_dataset import EVAL_VIEW, PairDataset, loader
from tests.support.standin import StandIn


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "d"
    build(out, StandIn(600, seed=2, subjects=10, size=100), chunk=128, progress=False)
    return out


def test_item_shapes_and_dtypes(store):
    ds = PairDataset(store, "train")
    item = ds[0]
    assert item["human"].shape == (1, 100, 100) and item["human"].dtype == torch.float32
    assert item["robot"].shape == (1, 100, 100) and item["robot"].dtype == torch.float32
    assert item["joints"].shape == (24,) and item["joints"].dtype == torch.float32
    assert (
        item["human_keypoints"].shape == (21, 3) and item["human_keypoints"].dtype == torch.float32
    )
    assert (
        item["robot_keypoints"].shape == (20, 3) and item["robot_keypoints"].dtype == torch.float32
    )
    assert item["human_crop_depth"].shape == (21,)
    # keypoints are joint centres, inside the hand: near the depth the crop shows
    # (the training item's random depth shift may move them by up to shift / (cube / 2))
    plain = PairDataset(store, "train", augment=False)[0]
    assert plain["human_crop_depth"].abs().max() < 1.0
    assert item["human_crop_depth"].abs().max() < 1.0 + ds.depth_shift_mm / (ds.cube_z_mm / 2)
    for key in ("human", "robot"):
        v = item[key]
        assert torch.isfinite(v).all() and v.min() >= -1 and v.max() <= 1
    every = PairDataset(store, "test", view="all")
    assert every[0]["robot"].shape == (9, 100, 100)
    with pytest.raises(ValueError, match="view"):
        PairDataset(store, "test", view=9)
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_splits_are_disjoint_by_subject_and_cover_everything(store):
    parts = {s: PairDataset(store, s) for s in ("train", "val", "test")}
    subjects = {s: set(d.store.group()["subject"][:][d.slots]) for s, d in parts.items()}
    assert all(subjects.values())
    assert not (subjects["train"] & subjects["val"] or subjects["train"] & subjects["test"])
    assert not subjects["val"] & subjects["test"]
    assert sum(len(d) for d in parts.values()) == 600
    with pytest.raises(ValueError, match="split"):
        PairDataset(store, "holdout")


def test_assign_subjects_rules():
    a = assign_subjects(np.repeat(np.arange(20), 5), seed=1)
    assert [len(a[s]) for s in ("train", "val", "test")] == [15, 2, 3]  # >= 3 test of >= 16
    assert a == assign_subjects(np.arange(20), seed=1)
    assert a != assign_subjects(np.arange(20), seed=2)
    small = assign_subjects([4, 7, 9])
    assert sorted(len(v) for v in small.values()) == [1, 1, 1]
    assert assign_subjects([3]) == {"train": [3], "val": [], "test": []}
    with pytest.raises(ValueError):
        assign_subjects([1, 2], fractions=(1, -1, 0))
    idx = split_indices([0, 1, 1, 2], {"train": [1], "val": [], "test": []}, "train", [1, 1, 0, 1])
    assert idx.tolist() == [1]


def test_evaluation_is_deterministic_and_training_views_are_random(store):
    ev = PairDataset(store, "val")
    assert not ev.augment and ev.view == EVAL_VIEW
    a, b = ev[3], ev[3]
    assert all(torch.equal(a[k], b[k]) for k in ("human", "robot", "human_keypoints"))
    assert int(a["view"]) == EVAL_VIEW
    tr = PairDataset(store, "train")
    views = tr[list(range(len(tr)))]["view"].numpy()
    counts = np.bincount(views, minlength=9)
    assert (counts > 0).all() and counts.max() < 3 * counts.min() + 20
    i = 5
    batch = tr[[i] * 40]
    chosen = batch["view"].numpy()
    stored = tr.store.group()["robot"][int(tr.slots[i])]
    for j in range(40):  # each item's robot image is the stored view it names
        assert np.array_equal(batch["robot"][j, 0].numpy(), stored[chosen[j]].astype(np.float32))


def test_loader_with_workers_serves_every_pair_once(store):
    ds = PairDataset(store, "test")
    seen = []
    for batch in loader(ds, batch_size=32, num_workers=2):
        assert batch["human"].shape[1:] == (1, 100, 100)
        seen += batch["index"].tolist()
    assert sorted(seen) == sorted(ds.slots.tolist())
    torch.manual_seed(0)
    first = next(iter(loader(PairDataset(store, "train"), 16, num_workers=2)))
    torch.manual_seed(0)
    again = next(iter(loader(PairDataset(store, "train"), 16, num_workers=2)))
    assert torch.equal(first["human"], again["human"]) and torch.equal(first["view"], again["view"])


def test_incomplete_store_is_refused(tmp_path):
    build(tmp_path / "d", StandIn(300), chunk=100, progress=False, max_chunks=1)
    with pytest.raises(StoreError, match="not complete"):
        PairDataset(tmp_path / "d")


@pytest.mark.parametrize(
    ("array", "key", "chunk"), [("robot", "robot/c/1/0/0/0", 1), ("joints", "joints/c/2/0", 2)]
)
def test_missing_chunk_is_an_error_not_nan(tmp_path, array, key, chunk):
    from shadowmap.dataset import PairStore
    from shadowmap.dataset.reader import ImageReader

    out = tmp_path / "d"
    build(out, StandIn(300), chunk=100, progress=False)
    (out / "pairs.zarr" / key).unlink()
    with pytest.raises(StoreError, match=rf"array '{array}', chunk {chunk}: .* is missing"):
        PairDataset(out, "train")
    if array == "robot":
        with pytest.raises(StoreError, match=r"array 'robot', chunk 1: .* is missing"):
            ImageReader(PairStore.open(out), "robot").read(150)


def test_rotation_augmentation_turns_the_hand_rigidly(store):
    # the batch's keypoints and centre turn together (a camera roll): the hand keeps
    # its shape and its depths, and the centre keeps its depth and distance off the axis
    plain = PairDataset(store, "train", augment=False)
    turned = PairDataset(store, "train", augment=True, depth_shift_mm=0.0)
    # the stand-in's crops sit on the optical axis, where no turn shears: move them off it
    for d in (plain, turned):
        d.human_kp = d.human_kp + np.float32([150.0, -90.0, 0.0])
        d.center = d.center + np.float32([150.0, -90.0, 0.0])
    torch.manual_seed(3)
    items = list(range(8))
    a, b = plain[items], turned[items]
    ka, kb = a["human_keypoints"].double(), b["human_keypoints"].double()
    ca, cb = a["human_center"].double(), b["human_center"].double()
    assert torch.allclose(torch.cdist(ka, ka), torch.cdist(kb, kb), atol=0.05)
    assert torch.allclose(kb[..., 2], ka[..., 2], atol=1e-3)
    assert torch.allclose(cb[:, 2], ca[:, 2]) and not torch.allclose(cb, ca)
    assert torch.allclose(cb[:, :2].norm(dim=1), ca[:, :2].norm(dim=1), atol=1e-2)
    # the hand relative to its centre: the same turn about the optical axis as the centre
    rel_a, rel_b = (ka - ca[:, None])[..., :2], (kb - cb[:, None])[..., :2]
    assert torch.allclose(rel_a.norm(dim=-1), rel_b.norm(dim=-1), atol=0.05)
