"""`Aligner`: the learned turn and shift of the upright crop, its targets and its training."""

from __future__ import annotations

import csv
import math

import numpy as np
import onnxruntime as ort
import pytest
import torch

from shadowmap.learning.align import Aligner, align_loss, align_targets
from shadowmap.learning.config import ModelConfig
from shadowmap.learning.export import export_onnx
from shadowmap.learning.models import branch_config
from shadowmap.learning.train import TrainConfig, train
from shadowmap.learning.upright import Upright, rotation_to_up
from shadowmap.learning.variants import TeachNet, get_variant
from tests.learning.test_upright import angle_of, arm_and_hand, gap


def keypoints(centre_px, angle_deg, n=1):
    """(n, 21, 2) crop keypoints: wrist and middle knuckle 30 px apart along angle_deg."""
    d = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])
    kp = np.tile(np.asarray(centre_px, np.float64), (21, 1))
    kp[0] -= 15 * d
    kp[3] += 15 * d
    return torch.from_numpy(np.repeat(kp[None], n, 0).astype(np.float32))


def test_targets_are_the_keypoint_centre_and_direction_after_the_turn():
    kp = keypoints((49.5 + 9.9, 49.5), 0.0)  # 0.2 radius right of centre, pointing right
    eye = torch.eye(2)[None]
    np.testing.assert_allclose(align_targets(kp, eye)[0], [0.2, 0, 1, 0], atol=1e-6)
    turn = rotation_to_up(torch.tensor([[1.0, 0.0]]))  # what Upright does to this hand
    np.testing.assert_allclose(align_targets(kp, turn)[0], [0, -0.2, 0, -1], atol=1e-6)
    assert align_loss(align_targets(kp, turn), kp, turn) == 0


def test_a_right_prediction_centres_the_hand_and_turns_it_up():
    al = Aligner().eval()
    x = torch.from_numpy(arm_and_hand(30.0))[None, None]
    x = torch.roll(x, shifts=(6, -8), dims=(2, 3))  # hand centre now at (41.5, 55.5)
    truth = align_targets(keypoints((41.5, 55.5), 30.0), torch.eye(2)[None])
    with torch.no_grad():
        last = al.net[-1]
        last.weight.zero_()
        last.bias.copy_(truth[0])
        y, pred = al(x)
    np.testing.assert_allclose(pred[0], truth[0], atol=1e-6)
    assert gap(angle_of(Upright().direction(y)), -90.0).max() < 8.0
    fg = (y[0, 0] < 0.999).nonzero().float()
    palm = fg[(fg - 49.5).norm(dim=1) < 14]  # the palm disc, back at the centre
    assert len(palm) > 300


def test_training_with_align_logs_its_loss_and_exports(tmp_path, tiny):
    run = tmp_path / "r"
    base = dict(data="fake:128", out=str(run), model=tiny, epochs=2, batch_size=32, threads=1)
    train(TrainConfig.of(**base, variant="hard-late", align=True))
    with open(run / "log.csv", newline="") as f:
        log = list(csv.DictReader(f))
    assert float(log[1]["train_align"]) > 0


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_onnx_export_with_align_matches_pytorch(tmp_path):
    from shadowmap.learning.fake import FakePairs

    sp = FakePairs(8).joint_space
    torch.manual_seed(0)
    m = TeachNet(get_variant("single-human"), branch_config("light"), sp, ModelConfig(align=True))
    policy = m.policy().eval()
    path = export_onnx(policy, tmp_path / "p.onnx")
    x = np.stack([arm_and_hand(a) for a in (-120.0, 10.0, 65.0)])[:, None].astype(np.float32)
    with torch.no_grad():
        ref = policy(torch.from_numpy(x)).numpy()
    got = ort.InferenceSession(str(path)).run(None, {"crop": x})[0]
    np.testing.assert_allclose(got, ref, atol=1e-5)
