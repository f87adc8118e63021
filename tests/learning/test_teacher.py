"""`--teacher`: a pretrained robot branch, frozen, teaching a two-branch variant's student."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch

from shadowmap.learning.runs import load_checkpoint, load_run
from shadowmap.learning.train import TrainConfig, train


def cfg(out, model, **kw):
    base = dict(data="fake:128", out=str(out), model=model, epochs=2, batch_size=32, threads=1)
    return TrainConfig.of(**{**base, **kw})


def robot_state(path: Path, prefix: str = "robot.") -> dict[str, torch.Tensor]:
    m = load_checkpoint(path)["model"]
    return {k[len(prefix) :]: v for k, v in m.items() if k.startswith(prefix)}


@pytest.fixture
def teacher(tmp_path, tiny):
    train(cfg(tmp_path / "teacher", tiny, variant="single-robot"))
    return tmp_path / "teacher"


@pytest.mark.parametrize("variant", ["hard-late", "soft-early"])
def test_the_teacher_stays_as_it_was_trained(tmp_path, tiny, teacher, variant):
    run = tmp_path / "student"
    train(cfg(run, tiny, variant=variant, teacher=str(teacher)))
    before, after = robot_state(teacher / "best.pt"), robot_state(run / "last.pt")
    assert before.keys() == after.keys()  # BatchNorm statistics included
    assert all(torch.equal(before[k], after[k]) for k in before)
    with open(run / "log.csv", newline="") as f:
        log = list(csv.DictReader(f))
    assert "train_robot" not in log[0] and float(log[1]["train_human"]) > 0
    student = robot_state(run / "last.pt", "human.")
    assert not torch.equal(student["last.weight"], before["last.weight"])  # its own, trained copy
    loaded = load_run(run)
    assert loaded.model.robot.last is not loaded.model.human.last
    assert torch.isfinite(loaded.model.policy()(torch.zeros(1, 1, 100, 100))).all()


def test_teacher_init_starts_the_student_as_the_teacher(tmp_path, tiny, teacher):
    from shadowmap.learning.config import ModelConfig
    from shadowmap.learning.data import joint_space_of, open_split
    from shadowmap.learning.runs import build_model
    from shadowmap.learning.teacher import attach_teacher

    space = joint_space_of(open_split("fake:128", "train", train=True))
    m = build_model("hard-late", ModelConfig(size=tiny), space, frozen_teacher=True)
    attach_teacher(m, teacher, space, whole=True)
    t = robot_state(teacher / "best.pt")
    h = {k: v for k, v in m.human.state_dict().items() if k in t}
    assert h.keys() == t.keys() and all(torch.equal(h[k], t[k]) for k in t)
    assert not any(p.requires_grad for p in m.robot.parameters())
    assert all(p.requires_grad for p in m.human.parameters())
    m.train()
    assert not m.robot.training and m.human.training


def test_resume_with_a_teacher_repeats_an_uninterrupted_run(tmp_path, tiny, teacher):
    kw = dict(variant="hard-late", teacher=str(teacher), epochs=3)
    train(cfg(tmp_path / "full", tiny, **kw))
    train(cfg(tmp_path / "cut", tiny, **kw, max_minutes=1e-9))
    train(cfg(tmp_path / "cut", tiny, **kw), resume=True)
    a = load_checkpoint(tmp_path / "full" / "last.pt")["model"]
    b = load_checkpoint(tmp_path / "cut" / "last.pt")["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_bad_teachers_are_refused(tmp_path, tiny, teacher):
    with pytest.raises(ValueError, match="two-branch"):
        train(cfg(tmp_path / "a", tiny, variant="single-human", teacher=str(teacher)))
    train(cfg(tmp_path / "sh", tiny, variant="single-human"))
    with pytest.raises(ValueError, match="no robot branch"):
        train(cfg(tmp_path / "b", tiny, variant="hard-late", teacher=str(tmp_path / "sh")))
    with pytest.raises(ValueError, match="model size"):
        train(cfg(tmp_path / "c", "light", variant="hard-late", teacher=str(teacher)))
    with pytest.raises(ValueError, match="teacher_epochs"):
        cfg(tmp_path / "d", tiny, teacher_epochs=0).validate()


def test_auto_trains_the_teacher_first_then_the_student(tmp_path, tiny):
    run = tmp_path / "r"
    train(cfg(run, tiny, variant="hard-late", teacher="auto", teacher_epochs=2))
    assert (run / "teacher" / "done.json").is_file() and (run / "done.json").is_file()
    before, after = robot_state(run / "teacher" / "best.pt"), robot_state(run / "last.pt")
    assert all(torch.equal(before[k], after[k]) for k in before)
    with pytest.raises(FileExistsError, match="--resume"):
        train(cfg(run, tiny, variant="hard-late", teacher="auto", teacher_epochs=2))
    with pytest.raises(FileNotFoundError, match="config.json"):
        train(cfg(tmp_path / "none", tiny, variant="hard-late"), resume=True)
    # single-branch variants have nothing to teach: "auto" (the default) trains no teacher
    train(cfg(tmp_path / "sh", tiny, variant="single-human"))
    assert not (tmp_path / "sh" / "teacher").exists()


def test_a_run_stopped_in_its_teacher_resumes_alike(tmp_path, tiny, monkeypatch):
    from shadowmap.learning.train import Trainer

    kw = dict(variant="hard-late", teacher="auto", teacher_epochs=3)
    train(cfg(tmp_path / "full", tiny, **kw))
    save = Trainer.save

    def save_then_stop(self, epoch, metrics, improved):  # killed after a teacher checkpoint
        save(self, epoch, metrics, improved)
        if self.cfg.variant == "single-robot" and epoch == 0:
            raise KeyboardInterrupt

    monkeypatch.setattr(Trainer, "save", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        train(cfg(tmp_path / "cut", tiny, **kw))
    monkeypatch.setattr(Trainer, "save", save)
    assert not (tmp_path / "cut" / "config.json").exists()
    train(cfg(tmp_path / "cut", tiny, **kw), resume=True)
    a = load_checkpoint(tmp_path / "full" / "last.pt")["model"]
    b = load_checkpoint(tmp_path / "cut" / "last.pt")["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
