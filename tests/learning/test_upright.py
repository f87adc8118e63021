"""`Upright`: human crops turned hand-up, from the arm's crossing of the rim or the main axis."""

from __future__ import annotations

import math

import cv2
import numpy as np
import onnxruntime as ort
import pytest
import torch

from shadowmap.learning.config import ModelConfig
from shadowmap.learning.export import export_onnx
from shadowmap.learning.models import branch_config
from shadowmap.learning.runs import build_model, run_config
from shadowmap.learning.upright import Upright
from shadowmap.learning.variants import TeachNet, get_variant


def arm_and_hand(angle_deg: float, arm: bool = True, size: int = 100) -> np.ndarray:
    """A normalised crop: a hand (palm and fingers) pointing at ``angle_deg`` (image
    coordinates, v down; -90 = up), the forearm leaving the crop the other way."""
    img = np.ones((size, size), np.float32)
    c = np.array([(size - 1) / 2.0] * 2)
    d = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])

    def pt(p):
        return tuple(int(round(x)) for x in p)

    if arm:  # deeper than the hand, out past the rim
        cv2.line(img, pt(c - 8 * d), pt(c - 80 * d), 0.35, 16)
    cv2.circle(img, pt(c), 13, -0.05, -1)
    normal = np.array([-d[1], d[0]])
    for k in (-1.5, -0.5, 0.5, 1.5):  # four fingers, nearer than the palm
        base = c + 8 * d + 5 * k * normal
        cv2.line(img, pt(base), pt(base + 22 * d), -0.15, 4)
    if not arm:  # the palm end deeper, so the depth slope tells the hand's end
        cv2.circle(img, pt(c - 12 * d), 11, 0.2, -1)
    return img


def angle_of(h: torch.Tensor) -> np.ndarray:
    return np.degrees(np.arctan2(h[:, 1].numpy(), h[:, 0].numpy()))


def gap(a, b) -> np.ndarray:
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


ANGLES = np.arange(-180, 180, 30.0)


@pytest.mark.parametrize("arm", [True, False])
def test_direction_follows_the_hand_at_every_roll(arm):
    x = torch.from_numpy(np.stack([arm_and_hand(a, arm) for a in ANGLES]))[:, None]
    assert gap(angle_of(Upright().direction(x)), ANGLES).max() < 8.0


def test_turned_crop_points_up_with_the_arm_below():
    up = Upright()
    x = torch.from_numpy(np.stack([arm_and_hand(a) for a in ANGLES]))[:, None]
    y = up(x)
    assert gap(angle_of(up.direction(y)), -90.0).max() < 8.0
    fg = y[:, 0] < 0.999
    rows = torch.arange(100, dtype=torch.float32)[None, :, None]
    low = (fg & (rows > 75)).sum((1, 2))
    high = (fg & (rows < 22)).sum((1, 2))  # past the fingertips
    assert (low > 5 * high).all()  # the arm leaves through the bottom
    # nearest sampling: no depths invented between the hand and the background
    values = torch.unique(x)
    assert (y.reshape(-1, 1) - values[None]).abs().min(1).values.max() < 1e-6


def test_estimate_turns_with_the_crop():
    x = torch.from_numpy(np.stack([arm_and_hand(a) for a in (10.0, 77.0, -140.0)]))[:, None]
    up = Upright()
    a0 = angle_of(up.direction(x))
    a90 = angle_of(up.direction(torch.rot90(x, 1, (2, 3))))  # counter-clockwise as displayed
    assert gap(a90, a0 - 90.0).max() < 1e-3


def test_no_cue_means_no_turn():
    up = Upright()
    empty = torch.ones(1, 1, 100, 100)
    speck = empty.clone()
    speck[0, 0, 50:53, 50:53] = 0.0
    blob = empty.clone()
    yy, xx = torch.meshgrid(torch.arange(100), torch.arange(100), indexing="ij")
    blob[0, 0][(yy - 50) ** 2 + (xx - 50) ** 2 < 400] = 0.0  # round, flat: no axis
    for x in (empty, speck, blob):
        assert torch.equal(up(x), x)
    noise = torch.rand(2, 1, 100, 100, generator=torch.Generator().manual_seed(0)) * 2 - 1
    assert torch.equal(up(noise), noise)


def test_human_branch_turns_and_robot_branch_does_not(tiny):
    from shadowmap.learning.fake import FakePairs
    from tests.support.learning import TINY

    sp = FakePairs(8).joint_space
    m = TeachNet(get_variant("hard-late"), TINY, sp, ModelConfig(upright=True))
    assert isinstance(m.human.upright, Upright) and m.robot.upright is None
    assert not list(m.human.upright.parameters())  # state dicts are unchanged
    rc = run_config({"data": "d", "out": "o", "variant": "hard-late", "bound": "sigmoid"})
    old = build_model(rc.variant, rc.model, sp, TINY)
    assert old.human.upright is None  # runs recorded before the option did not turn
    assert set(old.state_dict()) == set(m.state_dict())


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_onnx_export_turns_like_pytorch(tmp_path):
    from shadowmap.learning.fake import FakePairs

    sp = FakePairs(8).joint_space
    policy = TeachNet(
        get_variant("single-human"), branch_config("light"), sp, ModelConfig(upright=True)
    ).policy()
    policy.eval()
    path = export_onnx(policy, tmp_path / "p.onnx")
    x = np.stack([arm_and_hand(a, arm) for a in (-170.0, -35.0, 20.0, 95.0) for arm in (1, 0)])
    x = x[:, None].astype(np.float32)
    with torch.no_grad():
        ref = policy(torch.from_numpy(x)).numpy()
    got = ort.InferenceSession(str(path)).run(None, {"crop": x})[0]
    assert policy.branch.upright is not None
    np.testing.assert_allclose(got, ref, atol=1e-5)
