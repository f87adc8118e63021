"""The real dataset pipeline: synthetic hands -> retarget -> nine robot views."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

import shadowmap
from shadowmap.cli import main

FIELDS = ("human", "robot", "joints", "human_keypoints", "robot_keypoints", "subject")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    outs = {}
    for workers in (1, 2):
        out = root / f"w{workers}"
        args = ["build-dataset", "--source", "synthetic", "--n", "48", "--chunk", "16"]
        rc = main([*args, "--out", str(out), "--workers", str(workers), "--no-progress"])
        assert rc == 0
        outs[workers] = out
    return outs


def arrays(out):
    g = zarr.open_group(str(out / "pairs.zarr"), mode="r")
    return {name: np.asarray(g[name][:]) for name in FIELDS}, g.attrs.asdict()["shadowmap"]


def test_pairs_are_valid_robot_commands(built):
    a, attrs = arrays(built[1])
    hand = shadowmap.ShadowHand()
    q = a["joints"].astype(np.float64)
    assert q.shape == (48, 24) and np.isfinite(q).all()
    assert (q >= hand.lower - 1e-6).all() and (q <= hand.upper + 1e-6).all()
    assert (hand.min_distance(q) > -0.0005).all()
    # The default mapping: the paper's 17 independent joints, wrist and THJ1 held,
    # FF-LF J1 = J2 as the real hand's tendon couples them (J1 <= J2).
    opts = attrs["retarget_options"]
    assert len(opts["active_joints"]) == 17 and "THJ1" in opts["fixed_joints"]
    for name, value in opts["fixed_joints"].items():
        np.testing.assert_allclose(q[:, shadowmap.JOINT_NAMES.index(name)], value, atol=1e-6)
    assert sorted(opts["tied_joints"]) == ["FFJ1", "LFJ1", "MFJ1", "RFJ1"]
    for name, (src, ratio) in opts["tied_joints"].items():
        j1, j2 = shadowmap.JOINT_NAMES.index(name), shadowmap.JOINT_NAMES.index(src)
        np.testing.assert_allclose(q[:, j1], ratio * q[:, j2], atol=1e-9)
        assert (q[:, j1] <= q[:, j2] + 1e-9).all()
    # Robot keypoints are FK of the joints, in the palm frame.
    np.testing.assert_allclose(a["robot_keypoints"], hand.keypoints(q), atol=1e-5)


def test_images_show_the_hand_in_every_view(built):
    a, attrs = arrays(built[1])
    human, robot = a["human"].astype(np.float32), a["robot"].astype(np.float32)
    assert human.shape == (48, 100, 100) and robot.shape == (48, 9, 100, 100)
    assert human.min() >= -1 and human.max() <= 1 and robot.min() >= -1 and robot.max() <= 1
    assert ((human < 1).sum((1, 2)) > 100).all()
    assert ((robot < 1).sum((2, 3)) > 25).all()
    assert len(attrs["cameras"]["views"]) == 9


def test_bit_identical_whatever_the_worker_count(built):
    one, _ = arrays(built[1])
    two, _ = arrays(built[2])
    for name in FIELDS:
        np.testing.assert_array_equal(one[name], two[name], err_msg=name)


def test_dataset_item_for_training(built):
    from shadowmap.dataset.torch_dataset import PairDataset

    ds = PairDataset(built[1], split="train", view="random", augment=True)
    item = ds[0]
    assert item["human"].shape == (1, 100, 100) and item["robot"].shape == (1, 100, 100)
    assert item["joints"].shape == (24,)


def test_sequence_build_records_the_frame_protocol(tmp_path, capsys):
    out = tmp_path / "seq"
    args = ["build-dataset", "--source", "synthetic", "--n", "40", "--chunk", "20"]
    assert main([*args, "--motion", "sequences", "--out", str(out), "--no-progress"]) == 0
    assert "split protocol: frame" in capsys.readouterr().out
    g = zarr.open_group(str(out / "pairs.zarr"), mode="r")
    attrs = g.attrs.asdict()["shadowmap"]
    assert attrs["motion"] == "sequences" and attrs["split"] == "frame"
    summary = attrs["summary"]
    assert summary["protocol"] == "frame"
    assert [summary["splits"][s]["pairs"] for s in ("train", "val", "test")] == [32, 4, 4]
    # Consecutive pairs are consecutive clip frames (rejects aside): small keypoint steps.
    idx, kp = g["source_index"][:], g["human_keypoints"][:].astype(np.float64)
    step = np.linalg.norm(np.diff(kp, axis=0), axis=-1).max(-1)
    assert (step[np.diff(idx) == 1] < 40.0).all()
    from shadowmap.dataset.torch_dataset import PairDataset

    test = PairDataset(out, "test")
    assert test.protocol == "frame" and test.motion == "sequences" and len(test) == 4


def test_bighand_without_subject_ids_gets_a_frame_split(tmp_path):
    folder = tmp_path / "hands2017"
    synth = ["synth", "--out", str(folder), "--frames", "20", "--layout", "single"]
    assert main([*synth, "--noise", "none"]) == 0
    out = tmp_path / "d"
    args = ["build-dataset", "--source", "bighand", "--root", str(folder), "--chunk", "10"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    summary = zarr.open_group(str(out / "pairs.zarr"), mode="r").attrs.asdict()["shadowmap"][
        "summary"
    ]
    assert summary["protocol"] == "frame" and "subject id" in summary["protocol_note"]
    assert sum(summary["splits"][s]["pairs"] for s in ("train", "val", "test")) == summary["pairs"]
