"""The trainer is generic: a model family brings its inputs, losses and predictions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from shadowmap.learning import train as train_module
from shadowmap.learning.config import ModelConfig, TrainConfig
from shadowmap.learning.data import open_split
from shadowmap.learning.family import Family
from shadowmap.learning.runs import run_config


class MeanDepth(Family):
    """A family the trainer has never heard of: joints from the crop's mean depth."""

    input_keys = ("human", "joints")

    def __init__(self, space) -> None:
        super().__init__()
        self.space = space
        self.lin = nn.Linear(1, space.n_active)
        self.calls: list[str] = []

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.lin(x.mean((1, 2, 3))[:, None])

    def loss(self, out, b, critic=None):
        self.calls.append("loss")
        return {"mse": ((out - self.space.select(b["joints"])) ** 2).mean()}

    def predict(self, b):
        self.calls.append("predict")
        return self(b["human"]), self.space.select(b["joints"])


def test_a_new_family_trains_without_touching_the_trainer(tmp_path, monkeypatch):
    made: list[MeanDepth] = []

    def build(variant, mc, space, branch=None, frozen_teacher=False):
        made.append(MeanDepth(space))
        return made[-1]

    monkeypatch.setattr(train_module, "build_model", build)
    cfg = TrainConfig.of(
        data="fake:64", out=str(tmp_path / "r"), variant="single-human", epochs=2, threads=1
    )
    last = train_module.train(cfg)
    assert "train_mse" in last and "val_mean_abs_err" in last
    assert {"loss", "predict"} <= set(made[0].calls)


def test_model_config_is_nested_in_the_run_config(tmp_path):
    cfg = TrainConfig.of(data="d", out="o", model="light", bound="clamp", upright=False)
    assert cfg.model == ModelConfig(size="light", bound="clamp", upright=False)
    stored = json.loads(json.dumps(cfg.to_dict()))
    assert stored["model"]["bound"] == "clamp" and "bound" not in stored
    assert TrainConfig.from_dict(stored) == cfg
    assert cfg.flat()["model"] == "light" and cfg.flat()["bound"] == "clamp"
    with pytest.raises(ValueError, match="model.colour"):
        TrainConfig.from_dict({"data": "d", "out": "o", "model": {"colour": 1}})


def test_runs_recorded_flat_before_model_config_rebuild_as_they_were():
    old = {"data": "d", "out": "o", "variant": "hard-late", "model": "light", "bound": "sigmoid"}
    rc = run_config(old)
    assert rc.model.upright is False  # the default before `upright` existed
    assert rc.teacher == ""  # trained jointly, so the head is shared
    assert TrainConfig.of(**old).model.upright is True  # a new run gets today's default


def test_stored_configs_without_a_later_field_rebuild_as_they_were():
    stored = TrainConfig.of(data="d", out="o", variant="keypose").to_dict()
    del stored["model"]["head_context"]  # runs recorded before the context head
    assert run_config(stored).model.head_context is False
    assert TrainConfig.from_dict(stored).model.head_context is True  # a new run: today's
    with pytest.raises(ValueError, match="only keypose"):
        TrainConfig.of(data="d", out="o", variant="hard-late", freeze="keypoints").validate()
    with pytest.raises(ValueError, match="freeze must be"):
        TrainConfig.of(data="d", out="o", variant="keypose", freeze="head").validate()


def test_each_family_validates_with_its_own_metric(tmp_path):
    from shadowmap.learning.runs import build_model
    from tests.support.learning import TINY

    space = open_split("fake:16", "train", train=True).joint_space
    ik = build_model("handik", ModelConfig(), space, TINY)
    m = ik.val_metrics(np.zeros((4, 21, 3)), np.ones((4, 21, 3)))
    assert m["score"] == pytest.approx(np.sqrt(3)) and "val_kp_err_mm" in m
    net = build_model("hard-late", ModelConfig(), space, TINY)
    assert net.input_keys == ("human", "robot", "joints") and net.make_critic() is None
    soft = build_model("soft-late", ModelConfig(), space, TINY)
    assert soft.make_critic() is not None
