"""Weight averages of runs: exact means, loadable runs, and refusals that say why."""

from __future__ import annotations

import pytest
import torch

from shadowmap.cli import main
from shadowmap.learning.average import average_runs
from shadowmap.learning.runs import load_run
from shadowmap.learning.train import TrainConfig, train


def _run(out, **kw):
    cfg = TrainConfig.of(
        data="fake:64", out=str(out), variant="keypose", epochs=1, batch_size=16, threads=1,
        max_train_batches=2, **kw,
    )  # fmt: skip
    train(cfg)
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("avg")
    return _run(root / "a", seed=1), _run(root / "b", seed=2)


def test_the_average_is_the_weighted_mean_of_every_weight(runs, tmp_path):
    a, b = (load_run(r).model.state_dict() for r in runs)
    assert any((a[k] - b[k]).abs().max() > 1e-3 for k in a)  # two different models
    done = average_runs(runs, tmp_path / "avg", weights=[1, 3])
    assert done["weights"] == [0.25, 0.75]
    avg = load_run(tmp_path / "avg")  # a run like any other
    assert avg.variant == "keypose" and avg.name == "avg"
    for k, t in avg.model.state_dict().items():
        torch.testing.assert_close(t, 0.25 * a[k] + 0.75 * b[k])
    same = average_runs([runs[0], runs[0] / "best.pt"], tmp_path / "same")["runs"]
    assert same == [str(runs[0] / "best.pt")] * 2  # a folder reads its best checkpoint
    for k, t in load_run(tmp_path / "same").model.state_dict().items():
        torch.testing.assert_close(t, a[k])


def test_runs_that_do_not_share_an_architecture_are_refused(runs, tmp_path):
    wide = _run(tmp_path / "wide", head_members=2)
    with pytest.raises(ValueError, match="model settings differ"):
        average_runs([runs[0], wide], tmp_path / "x")
    with pytest.raises(ValueError, match="at least two runs"):
        average_runs([runs[0]], tmp_path / "x")
    with pytest.raises(ValueError, match="one per run"):
        average_runs(runs, tmp_path / "x", weights=[1.0])
    with pytest.raises(ValueError, match="non-negative"):
        average_runs(runs, tmp_path / "x", weights=[1.0, float("nan")])
    with pytest.raises(FileNotFoundError, match="not a training run"):
        average_runs([runs[0], tmp_path], tmp_path / "x")
    with pytest.raises(ValueError, match="already holds a run"):
        average_runs(runs, runs[0])
    assert not (tmp_path / "x").exists()  # nothing written by a refused call


def test_the_cli_writes_the_average_and_reports_a_mismatch(runs, tmp_path, capsys):
    assert main(["average", str(runs[0]), str(runs[1]), "--out", str(tmp_path / "c")]) == 0
    assert "0.500 x" in capsys.readouterr().out
    assert load_run(tmp_path / "c").config["out"] == str(tmp_path / "c")
    wide = _run(tmp_path / "wide", head_members=2)
    assert main(["average", str(runs[0]), str(wide), "--out", str(tmp_path / "d")]) == 1
    assert "model settings differ" in capsys.readouterr().err
