"""The auxiliary crop-keypoint head: its targets follow the crop the CNN sees, and it trains."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import torch

from shadowmap.learning.crop_keypoints import crop_keypoint_loss, crop_keypoint_targets
from shadowmap.learning.models import Branch, branch_config
from shadowmap.learning.runs import load_run
from shadowmap.learning.train import TrainConfig, train
from shadowmap.vision import crop_depths
from tests.learning.test_upright import arm_and_hand

C = 49.5


def test_targets_without_a_turn_are_the_crop_pixels_and_depths():
    kp = torch.full((1, 21, 2), C)
    kp[0, 4] = torch.tensor([C + 9.9, C - 19.8])
    depth = torch.linspace(-0.5, 0.5, 21)[None]
    t = crop_keypoint_targets(kp, depth, torch.eye(2)[None], torch.zeros(1, 2))
    np.testing.assert_allclose(t[0, 4], [0.2, -0.4, depth[0, 4]], atol=1e-6)
    np.testing.assert_allclose(t[0, :, 2], depth[0])
    eye, zero = torch.eye(2)[None], torch.zeros(1, 2)
    assert crop_keypoint_loss(t.reshape(1, -1), kp, depth, eye, zero) == 0


def test_crop_depths_use_the_crop_encoding():
    centre = np.array([[10.0, -5.0, 500.0]])
    kp = np.tile([[0.0, 0.0, 500.0]], (21, 1))[None].copy()
    kp[0, 1, 2], kp[0, 2, 2] = 562.5, 437.5
    np.testing.assert_allclose(crop_depths(kp, centre, 250.0)[0, :3], [0.0, 0.5, -0.5])


def _marked(angle_deg: float, mark_px: np.ndarray) -> torch.Tensor:
    img = arm_and_hand(angle_deg)
    u, v = np.rint(mark_px).astype(int)
    img[v - 1 : v + 2, u - 1 : u + 2] = -0.9  # a 3x3 mark no other pixel has
    return torch.from_numpy(img)[None, None]


def _mark_in(x: torch.Tensor) -> np.ndarray:
    v, u = np.nonzero(x[0, 0].numpy() < -0.85)
    return np.array([u.mean(), v.mean()])


@pytest.mark.parametrize("align", [False, True])
@pytest.mark.parametrize("angle", [-150.0, -20.0, 75.0])
def test_targets_land_where_the_crop_the_cnn_sees_shows_the_point(angle, align):
    d = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
    tip = C + 27.0 * d  # on the middle fingers' ends
    x = _marked(angle, tip)
    torch.manual_seed(0)
    b = Branch(branch_config("light"), 17, upright=True, align=align, keypoints=21).eval()
    if align:  # a shift and a further turn of the aligner's own
        with torch.no_grad():
            last = b.aligner.net[-1]
            last.weight.zero_()
            last.bias.copy_(torch.tensor([0.1, -0.15, 0.5, -0.85]))
    with torch.no_grad():
        seen, extra = b._prepare(x, with_map=True)
    kp = torch.from_numpy(np.tile(tip, (21, 1)).astype(np.float32))[None]
    t = crop_keypoint_targets(kp, torch.zeros(1, 21), extra["crop_turn"], extra["crop_shift"])
    np.testing.assert_allclose(t[0, 0, :2].numpy() * C + C, _mark_in(seen), atol=1.5)
    if not align:  # Upright turned the hand up: its fingertips are above the centre
        assert t[0, 0, 1] < -0.4


def test_training_logs_the_keypoint_loss_and_the_run_loads(tmp_path, tiny):
    run = tmp_path / "r"
    base = dict(data="fake:128", out=str(run), model=tiny, epochs=2, batch_size=32, threads=1)
    train(TrainConfig.of(**base, variant="hard-late", keypoint_weight=2.0))
    with open(run / "log.csv", newline="") as f:
        log = list(csv.DictReader(f))
    assert float(log[1]["train_keypoints"]) > 0
    loaded = load_run(run)
    assert loaded.model.human.keypoint_head is not None
    x = torch.zeros(2, 1, 100, 100)
    q = loaded.model.policy()(x)  # the deployed policy never runs the head
    assert q.shape == (2, 24) and torch.isfinite(q).all()


def test_a_negative_weight_is_refused():
    with pytest.raises(ValueError, match="keypoint_weight"):
        TrainConfig.of(data="fake:8", out="x", keypoint_weight=-1.0).validate()
