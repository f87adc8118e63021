"""Branches, bounded outputs, joint spaces and the variants' structure."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from shadowmap.learning.config import ModelConfig
from shadowmap.learning.joints import JointSpace
from shadowmap.learning.models import Bounded, Branch, branch_config, count_params
from shadowmap.learning.variants import ALL_VARIANTS, VARIANTS, KeypointNet, TeachNet, get_variant
from tests.support.learning import toy_space


def test_faithful_matches_the_released_layout():
    b = Branch(branch_config("faithful"), 17)
    assert b.encoder.out_shape == (512, 4, 4)  # docs/reference.md section 8
    assert b.embed[0].in_features == 8192
    assert [m.out_features for m in b.modules() if isinstance(m, torch.nn.Linear)] == [
        512,
        256,
        128,
        17,
    ]
    assert 10e6 < count_params(b) < 13e6


def test_light_is_much_smaller_and_shapes_hold():
    b = Branch(branch_config("light"), 17).eval()
    assert count_params(b) < count_params(Branch(branch_config("faithful"), 17)) / 10
    f = b.features(torch.zeros(3, 1, 100, 100))
    assert f["early"].shape == (3, 128) and f["late"].shape == (3, 64)
    assert b(torch.zeros(3, 1, 100, 100)).shape == (3, 17)


def test_unknown_config_names_the_choices():
    with pytest.raises(ValueError, match="faithful"):
        branch_config("huge")
    with pytest.raises(ValueError, match="hard-late"):
        get_variant("medium-late")


def test_sigmoid_bound_keeps_every_output_inside_even_for_nan_and_inf():
    sp = toy_space()
    lo, hi = sp.active_limits()
    bound = Bounded(lo, hi)
    raw = torch.tensor([[1e6] * 17, [-1e6] * 17, [math.nan] * 17, [math.inf] * 17, [0.0] * 17])
    q = bound(raw)
    assert torch.isfinite(q).all()
    assert (q >= lo).all() and (q <= hi).all()
    assert torch.allclose(q[2], (lo + hi) / 2)  # NaN -> centre
    assert torch.allclose(q[0], hi) and torch.allclose(q[1], lo)


def test_clamp_bound_is_raw_in_training_and_clamped_in_eval():
    lo, hi = torch.tensor([0.0, -1.0]), torch.tensor([1.0, 1.0])
    b = Bounded(lo, hi, "clamp")
    raw = torch.tensor([[2.0, -3.0]])
    assert torch.allclose(b.train()(raw), torch.tensor([[2.5, -3.0]]))
    assert torch.allclose(b.eval()(raw), torch.tensor([[1.0, -1.0]]))
    with pytest.raises(ValueError, match="bound mode"):
        Bounded(lo, hi, "tanh")


def test_float32_limits_are_rounded_inwards():
    sp = JointSpace.build(["a", "b"], [0.1, -0.3], [0.7, 0.2], ["a", "b"], [0.0, 0.0])
    lo, hi = sp.active_limits()
    assert (lo.double().numpy() >= np.array(sp.lower)).all()
    assert (hi.double().numpy() <= np.array(sp.upper)).all()


def test_joint_space_expand_select_and_record():
    sp = toy_space()
    q = torch.rand(4, sp.n_active)
    full = sp.expand(q)
    assert full.shape == (4, 24)
    assert torch.equal(sp.select(full), q)
    inactive = [i for i in range(24) if i not in sp.active]
    assert torch.equal(full[:, inactive], torch.tensor(sp.fixed)[inactive].expand(4, -1).float())
    assert JointSpace.from_dict(sp.to_dict()) == sp
    with pytest.raises(ValueError, match="active joint values"):
        sp.expand(torch.zeros(2, 3))


def test_joint_space_rejects_bad_mappings():
    names, lo, hi = ["a", "b", "c"], [0, 0, 0], [1, 1, 1]
    with pytest.raises(ValueError, match="not among"):
        JointSpace.build(names, lo, hi, ["a", "z"], {"b": 0.5, "c": 0.5})
    with pytest.raises(ValueError, match="no fixed value"):
        JointSpace.build(names, lo, hi, ["a"], {"b": 0.5})
    with pytest.raises(ValueError, match="outside the limits"):
        JointSpace.build(names, lo, hi, ["a"], {"b": 0.5, "c": 2.0})
    with pytest.raises(ValueError, match="lower <= upper"):
        JointSpace.build(names, [0, 2, 0], hi, ["a", "b"], {"c": 0.5})
    with pytest.raises(ValueError, match="lacks the field"):
        JointSpace.from_dict({"names": names})


@pytest.mark.parametrize("name", list(VARIANTS))
def test_each_variant_predicts_what_it_trains(name):
    sp = toy_space()
    v = get_variant(name)
    m = TeachNet(v, branch_config("light"), sp).eval()
    x = torch.zeros(2, 1, 100, 100)
    out = m(x, x)
    assert ("q_human" in out) == v.human and ("q_robot" in out) == v.robot
    for k in ("q_human", "q_robot"):
        if k in out:
            assert out[k].shape == (2, sp.n_active)


def test_shared_head_follows_the_alignment_point():
    sp, cfg = toy_space(), branch_config("light")
    early = TeachNet(get_variant("hard-early"), cfg, sp)
    late = TeachNet(get_variant("hard-late"), cfg, sp)
    apart = TeachNet(get_variant("hard-late"), cfg, sp, ModelConfig(share_head=False))
    assert early.robot.hidden is early.human.hidden and early.robot.last is early.human.last
    assert late.robot.hidden is not late.human.hidden and late.robot.last is late.human.last
    assert apart.robot.last is not apart.human.last


def test_policy_emits_the_full_vector_inside_limits():
    sp = toy_space()
    m = TeachNet(get_variant("hard-late"), branch_config("light"), sp).eval()
    policy = m.policy("human")
    q = policy(torch.rand(5, 1, 100, 100) * 2 - 1)
    assert q.shape == (5, 24)
    lo, hi = np.array(sp.lower), np.array(sp.upper)
    assert (q.detach().numpy() >= lo - 1e-7).all() and (q.detach().numpy() <= hi + 1e-7).all()
    inactive = [i for i in range(24) if i not in sp.active]
    assert torch.equal(q[:, inactive], torch.tensor(sp.fixed)[inactive].expand(5, -1).float())
    with pytest.raises(ValueError, match="no human branch"):
        TeachNet(get_variant("single-robot"), branch_config("light"), sp).policy("human")


def test_handik_keypoint_net_shapes_and_target():
    assert "handik" in ALL_VARIANTS
    net = KeypointNet(branch_config("light")).eval()
    kp = net(torch.zeros(2, 1, 100, 100))
    assert kp.shape == (2, 21, 3)
    t = net.target(torch.arange(2 * 21 * 3, dtype=torch.float32).view(2, 21, 3))
    assert torch.equal(t[:, 0], torch.zeros(2, 3))
