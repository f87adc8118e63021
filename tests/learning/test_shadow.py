"""The learning code on shadowmap's own pieces: the Shadow hand model and the zarr dataset."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import shadowmap
from shadowmap.dataset import build
from shadowmap.learning.data import joint_space_of, open_split
from shadowmap.learning.evaluate import shadow_keypoints
from shadowmap.learning.fake import FakePairs
from shadowmap.learning.joints import JointSpace
from shadowmap.learning.runs import load_run
from shadowmap.learning.train import TrainConfig, train
from tests.support.standin import StandIn


def test_limits_come_from_the_hand_model(hand):
    active = ["FFJ3", "THJ5"]
    fixed = {n: 0.0 for n in shadowmap.JOINT_NAMES}
    sp = JointSpace.from_hand(active, fixed, hand)
    assert sp.names == tuple(shadowmap.JOINT_NAMES)
    order = [list(hand.joint_names).index(n) for n in sp.names]
    assert np.allclose(sp.lower, np.asarray(hand.lower)[order])
    assert sp.active_names == active


def test_fake_set_uses_the_papers_seventeen_joints():
    sp = FakePairs(4).joint_space
    assert sp.n_active == 17
    assert not any(n.startswith("WR") or n.endswith("J1") for n in sp.active_names)


def test_keypoint_metric_uses_fifteen_fk_points(hand):
    fk = shadow_keypoints(hand)
    q = np.zeros((2, 24))
    kp = fk(q)
    assert kp.shape == (2, 15, 3)
    q[1, shadowmap.JOINT_NAMES.index("FFJ3")] = 1.0  # bending a finger moves its points
    assert np.linalg.norm(fk(q)[1] - kp[0], axis=-1).max() > 0.01


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "d"
    build(out, StandIn(300, seed=3, subjects=10, size=100), chunk=100, progress=False)
    return out


def test_the_zarr_dataset_trains_and_evaluates(store, tmp_path, tiny):
    ds = open_split(str(store), "train", train=True)
    sp = joint_space_of(ds)
    assert sp.n_active == 24  # the stand-in varies every joint: nothing inferred as fixed
    run = tmp_path / "run"
    train(
        TrainConfig.of(
            data=str(store), out=str(run), model=tiny, epochs=1, batch_size=16, threads=1
        )
    )
    r = load_run(run)
    assert r.space == sp
    test = open_split(str(store), "test", train=False)
    x = test[0]["human"][None]
    q = r.model.policy()(x)
    assert q.shape == (1, 24) and torch.isfinite(q).all()


def test_inferred_mapping_fixes_constant_joints(store, hand):
    ds = open_split(str(store), "val", train=False)
    i = shadowmap.JOINT_NAMES.index("WRJ1")
    ds.joints[:, i] = 0.25
    sp = joint_space_of(ds, hand)
    assert "WRJ1" not in sp.active_names and sp.fixed[i] == pytest.approx(0.25)


def test_coupled_j1_follows_j2_and_is_not_predicted(hand):
    from shadowmap.learning.models import Branch, branch_config
    from shadowmap.learning.variants import Bounded, JointPolicy

    opts = shadowmap.RetargetOptions()
    active, fixed = opts.joint_roles()
    sp = JointSpace.from_hand(active, fixed, hand, opts.tied_joints())
    assert sp.n_active == 17 and not any(n in sp.active_names for n in ("FFJ1", "LFJ1"))
    q = sp.expand(torch.rand(5, sp.n_active))
    i = shadowmap.JOINT_NAMES.index
    for f in ("FF", "MF", "RF", "LF"):
        assert torch.equal(q[:, i(f + "J1")], q[:, i(f + "J2")])
    assert JointSpace.from_dict(sp.to_dict()) == sp
    lo, hi = sp.active_limits()
    policy = JointPolicy(Branch(branch_config("light"), sp.n_active), Bounded(lo, hi), sp).eval()
    with torch.no_grad():
        out = policy(torch.zeros(2, 1, 100, 100))
    assert out.shape == (2, 24)
    assert torch.equal(out[:, i("RFJ1")], out[:, i("RFJ2")])
    with pytest.raises(ValueError, match="tied"):
        JointSpace.from_hand(active + ["FFJ1"], fixed, hand, opts.tied_joints())
