"""The training loop: run files, safe checkpoints, resume, early stopping, learning, DDP, CLI."""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from shadowmap.learning import train as train_mod
from shadowmap.learning.runs import load_checkpoint, load_run
from shadowmap.learning.train import TrainConfig, train

REPO = Path(__file__).resolve().parents[2]


def cfg(out, model, **kw):
    base = dict(data="fake:128", out=str(out), model=model, epochs=2, batch_size=32, threads=1)
    return TrainConfig.of(**{**base, **kw})


def rows(run):
    with open(Path(run) / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("variant", ["hard-late", "soft-early", "single-human", "handik"])
def test_a_run_leaves_config_log_and_safe_checkpoints(tmp_path, tiny, variant):
    run = tmp_path / variant
    train(cfg(run, tiny, variant=variant))
    assert json.loads((run / "config.json").read_text())["variant"] == variant
    log = rows(run)
    assert [r["epoch"] for r in log] == ["0", "1"]
    expected = {"hard-late": "train_consistency", "soft-early": "train_critic"}
    expected |= {"single-human": "train_human", "handik": "train_keypoints"}
    assert expected[variant] in log[0] and "samples_per_s" in log[0]
    for name in ("last.pt", "best.pt"):
        ck = torch.load(run / name, weights_only=True)  # no arbitrary unpickling needed
        assert ck["config"]["variant"] == variant
    assert json.loads((run / "done.json").read_text())["reason"] == "all epochs done"
    assert load_run(run).epoch in (0, 1)


@pytest.mark.parametrize("schedule", ["cosine", "step"])
def test_resume_repeats_an_uninterrupted_run(tmp_path, tiny, schedule):
    train(cfg(tmp_path / "full", tiny, epochs=3, lr_schedule=schedule))
    # cut short by the time budget after one epoch, then resumed without one
    train(cfg(tmp_path / "cut", tiny, epochs=3, lr_schedule=schedule, max_minutes=1e-9))
    assert len(rows(tmp_path / "cut")) == 1
    train(cfg(tmp_path / "cut", tiny, epochs=3, lr_schedule=schedule), resume=True)
    a = load_checkpoint(tmp_path / "full" / "last.pt")["model"]
    b = load_checkpoint(tmp_path / "cut" / "last.pt")["model"]
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [r["epoch"] for r in rows(tmp_path / "cut")] == ["0", "1", "2"]


def test_cosine_schedule_warms_up_anneals_to_zero_and_resumes(tmp_path, tiny):
    kw = dict(lr_schedule="cosine", lr=1e-3, warmup_epochs=1.0)
    train(cfg(tmp_path / "full", tiny, epochs=4, **kw))
    lrs = [float(r["lr"]) for r in rows(tmp_path / "full")]
    assert lrs[0] == pytest.approx(1e-3, rel=1e-6)  # warm-up ends with the first epoch
    assert lrs[0] > lrs[1] > lrs[2] > lrs[3] and lrs[3] < 1e-9  # cosine down to zero
    train(cfg(tmp_path / "cut", tiny, epochs=2, **kw))
    with pytest.raises(ValueError, match="epochs"):  # the schedule's length is part of the run
        train(cfg(tmp_path / "cut", tiny, epochs=4, **kw), resume=True)
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig.of(data="fake:8", out=str(tmp_path), lr_schedule="linear").validate()


def test_existing_runs_and_changed_settings_are_refused(tmp_path, tiny):
    train(cfg(tmp_path / "r", tiny, epochs=1))
    with pytest.raises(FileExistsError, match="--resume"):
        train(cfg(tmp_path / "r", tiny, epochs=1))
    with pytest.raises(ValueError, match="lr"):
        train(cfg(tmp_path / "r", tiny, epochs=2, lr=0.5), resume=True)
    with pytest.raises(FileNotFoundError, match="config.json"):
        train(cfg(tmp_path / "none", tiny), resume=True)


def test_foreign_checkpoint_is_a_clear_error(tmp_path):
    bad = tmp_path / "last.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a loadable"):
        load_checkpoint(bad)
    with pytest.raises(FileNotFoundError):
        load_run(tmp_path / "missing")


def test_early_stopping_after_patience(tmp_path, tiny, monkeypatch):
    monkeypatch.setattr(train_mod.Trainer, "validate", lambda self: {"score": 1.0})
    train(cfg(tmp_path / "r", tiny, epochs=10, patience=2))
    assert len(rows(tmp_path / "r")) == 3  # best at epoch 0, two without improvement
    assert "no improvement" in json.loads((tmp_path / "r" / "done.json").read_text())["reason"]


def test_bad_settings_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="variant"):
        TrainConfig.of(data="fake:8", out=str(tmp_path), variant="hard").validate()
    with pytest.raises(ValueError, match="batch_size"):
        TrainConfig.of(data="fake:8", out=str(tmp_path), batch_size=0).validate()
    with pytest.raises(ValueError, match="fake:N"):
        train(TrainConfig.of(data="fake:many", out=str(tmp_path / "x")))


def test_light_model_learns_the_fake_world(tmp_path):
    """Validation error must fall well below guessing the centre of every range."""
    run = tmp_path / "r"
    last = train(cfg(run, "light", data="fake:1024", variant="single-robot", epochs=3, lr=3e-3))
    ds = train_mod.open_split("fake:1024", "val", train=False)
    sp = ds.joint_space
    lo, hi = sp.active_limits()
    centre = (lo + hi) / 2
    guess = torch.stack([(sp.select(ds[i]["joints"]) - centre).abs() for i in range(len(ds))])
    assert last["val_mean_abs_err"] < 0.7 * guess.mean().item()


def test_clamp_bound_with_limit_loss_trains(tmp_path, tiny):
    last = train(cfg(tmp_path / "r", tiny, variant="single-human", bound="clamp", epochs=1))
    assert "train_limits" in last and last["train_limits"] >= 0


def test_cli_merges_a_config_file_with_options(tmp_path, tiny):
    from shadowmap.cli import UsageError
    from shadowmap.cli import train as cli_train

    parser = argparse.ArgumentParser()
    cli_train.add_parser(parser.add_subparsers())
    conf = tmp_path / "c.json"
    conf.write_text(json.dumps({"data": "fake:64", "model": tiny, "epochs": 5, "threads": 1}))
    args = parser.parse_args(
        ["train", "--config", str(conf), "--out", str(tmp_path / "r"), "--epochs", "1"]
    )
    c = cli_train.config_from_args(args)
    assert c.epochs == 1 and c.model.size == tiny and c.data == "fake:64"
    assert args.func(args) == 0
    assert (tmp_path / "r" / "best.pt").is_file()
    conf.write_text(json.dumps({"data": "fake:8", "variant": "no"}))  # --variant has choices
    bad = parser.parse_args(["train", "--config", str(conf), "--out", str(tmp_path / "x")])
    with pytest.raises(UsageError, match="variant"):
        cli_train.config_from_args(bad)


@pytest.mark.skipif(not torch.distributed.is_available(), reason="torch built without distributed")
def test_ddp_two_processes_on_cpu(tmp_path):
    script = tmp_path / "ddp.py"
    script.write_text(
        "import sys\n"
        "from shadowmap.learning.train import TrainConfig, train\n"
        "train(TrainConfig.of(data='fake:128', out=sys.argv[1], variant='hard-late', epochs=1,"
        " batch_size=16, threads=1))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO / "python"), "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_port=29517",
    ]
    proc = subprocess.run(
        [*cmd, str(script), str(tmp_path / "run")],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "run" / "best.pt").is_file()
    assert len(rows(tmp_path / "run")) == 1
