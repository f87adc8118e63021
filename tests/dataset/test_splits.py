"""Split protocols: held-out subjects, or random frames; recorded in the store and read back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shadowmap.dataset import StoreError, assign_frames, assign_subjects, build
from shadowmap.dataset.finalize import SUMMARY, _splits
from shadowmap.dataset.torch_dataset import PairDataset
from tests.support.standin import StandIn

SPLITS = ("train", "val", "test")


@pytest.mark.parametrize("n", [16, 17, 24, 40])
def test_subject_split_holds_out_at_least_three_test_and_two_val_subjects(n):
    a = assign_subjects(np.arange(n), seed=3)
    assert len(a["test"]) >= 3 and len(a["val"]) >= 2
    assert sorted(a["train"] + a["val"] + a["test"]) == list(range(n))


def test_eight_subjects_keep_one_test_subject():
    assert [len(v) for v in assign_subjects(np.arange(8)).values()] == [6, 1, 1]


def test_frame_split_is_a_seeded_80_10_10_partition_of_the_valid_slots():
    valid = np.ones(1000, bool)
    valid[::7] = False
    parts = assign_frames(valid, seed=4)
    sizes = [len(parts[s]) for s in SPLITS]
    n = int(valid.sum())
    assert sizes == [n - 2 * round(0.1 * n), round(0.1 * n), round(0.1 * n)]
    every = np.concatenate([parts[s] for s in SPLITS])
    assert np.array_equal(np.sort(every), np.flatnonzero(valid))  # disjoint, complete
    again = assign_frames(valid, seed=4)
    assert all(np.array_equal(parts[s], again[s]) for s in SPLITS)
    assert not np.array_equal(parts["test"], assign_frames(valid, seed=5)["test"])
    # random frames, not a block: the test frames are spread over the whole range
    assert parts["test"].min() < 100 and parts["test"].max() > 900


def test_frame_split_is_recorded_and_read_back(tmp_path):
    out = tmp_path / "d"
    summary = build(out, StandIn(300, subjects=4, split="frame"), chunk=100, progress=False)
    assert summary["protocol"] == "frame"
    assert [summary["splits"][s]["pairs"] for s in SPLITS] == [240, 30, 30]
    parts = {s: PairDataset(out, s) for s in SPLITS}
    assert all(d.protocol == "frame" for d in parts.values())
    slots = [set(d.slots.tolist()) for d in parts.values()]
    assert not (slots[0] & slots[1] or slots[0] & slots[2] or slots[1] & slots[2])
    assert set.union(*slots) == set(range(300))
    assert set(parts["test"].subjects) == set(range(4))  # every subject in every split
    stored = json.loads((out / SUMMARY).read_text())
    stored["splits"]["test"]["pairs"] = 29
    (out / SUMMARY).write_text(json.dumps(stored))
    with pytest.raises(StoreError, match="changed"):
        PairDataset(out, "test")


def test_stores_without_a_protocol_read_as_subject_splits(tmp_path):
    out = tmp_path / "d"
    build(out, StandIn(300, subjects=10), chunk=100, progress=False)
    stored = json.loads((out / SUMMARY).read_text())
    assert stored.pop("protocol") == "subject"
    (out / SUMMARY).write_text(json.dumps(stored))
    test = PairDataset(out, "test")
    assert test.protocol == "subject"
    assert set(test.subjects) == set(stored["splits"]["test"]["subjects"])


def test_spec_chooses_the_protocol_and_missing_subject_ids_get_a_frame_split():
    subjects, valid = np.repeat(np.arange(20), 5), np.ones(100, bool)
    assert _splits({}, subjects, valid)["protocol"] == "subject"
    assert _splits({"motion": "sequences"}, subjects, valid)["protocol"] == "frame"
    assert _splits({"motion": "sequences", "split": "subject"}, subjects, valid)["protocol"] == (
        "subject"
    )
    anonymous = _splits({"split": "subject"}, np.full(100, -1), valid)
    assert anonymous["protocol"] == "frame" and "subject id" in anonymous["protocol_note"]
    assert [anonymous["splits"][s]["pairs"] for s in SPLITS] == [80, 10, 10]
    with pytest.raises(ValueError, match="protocol"):
        _splits({"split": "clip"}, subjects, valid)
