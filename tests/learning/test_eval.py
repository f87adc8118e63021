"""The paper's metrics, the side-by-side comparison and the study runner."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from shadowmap.learning import models
from shadowmap.learning.evaluate import Predictions, compare, markdown_table, predict, score
from shadowmap.learning.fake import FakePairs
from shadowmap.learning.metrics import fraction_below, joint_errors, summary
from shadowmap.learning.runs import load_run
from shadowmap.learning.study import evaluate_datasets, evaluate_runs, run_study
from shadowmap.learning.train import TrainConfig, train
from tests.support.learning import TINY, fake_keypoint_fn, fake_retarget, toy_space


def test_fraction_below_counts_strictly():
    f = fraction_below(np.array([0.0, 0.1, 0.2, 0.3]), np.array([0.0, 0.1, 0.25, 1.0]))
    assert f.tolist() == [0.0, 0.25, 0.75, 1.0]
    with pytest.raises(ValueError, match="no frames"):
        fraction_below(np.array([]), np.array([0.1]))


def test_summary_uses_only_active_joints_and_the_paper_thresholds():
    true = np.zeros((4, 3))
    pred = np.array([[0.05, 0, 9], [0.12, 0, 9], [0.18, 0, 9], [0.5, 0, 9]])  # joint 2 inactive
    err = joint_errors(pred, true, [0, 1])
    s = summary(err)
    assert s["max_err_below_0.1"] == 0.25 and s["max_err_below_0.15"] == 0.5
    assert s["max_err_below_0.2"] == 0.75
    assert s["mean_abs_err"] == pytest.approx(np.mean([0.05, 0.12, 0.18, 0.5]) / 2)
    with pytest.raises(ValueError, match="prediction"):
        joint_errors(pred, true[:2], [0])


def _preds(name, q_pred, q_true, sp):
    return Predictions(name, "hard-late", q_pred, q_true, list(sp.active), list(sp.names))


def test_perfect_predictions_score_full_marks():
    sp = toy_space()
    q = np.tile(np.asarray(sp.fixed), (10, 1))
    r = score(_preds("perfect", q, q, sp), fake_keypoint_fn(sp))
    assert r["max_err_below_0.1"] == 1.0 and r["mean_abs_err"] == 0.0
    assert r["mean_keypoint_err_mm"] == 0.0
    assert all(v[-1] == 1.0 for v in r["curves"].values())
    assert "| perfect | 100.00 % | 100.00 % | 100.00 % | 0.0000 | 0.00 |" in markdown_table([r])


def test_compare_writes_figures_table_and_json(tmp_path):
    sp = toy_space()
    rng = np.random.default_rng(0)
    q = np.tile(np.asarray(sp.fixed), (50, 1))
    good = q.copy()
    good[:, sp.active] += rng.normal(0, 0.02, (50, sp.n_active))
    bad = q.copy()
    bad[:, sp.active] += rng.normal(0, 0.3, (50, sp.n_active))
    res = compare(
        [_preds("good", good, q, sp), _preds("bad", bad, q, sp)], tmp_path, fake_keypoint_fn(sp)
    )
    assert res[0]["max_err_below_0.1"] > res[1]["max_err_below_0.1"]
    names = ("joint_max", "joint_mean", "keypoint_max", "keypoint_mean", "per_joint")
    for f in names:
        assert (tmp_path / f"{f}.png").stat().st_size > 1000
    table = (tmp_path / "table.md").read_text()
    assert "| good |" in table and "| bad |" in table
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert len(data["runs"][0]["per_joint_mae"]) == sp.n_active
    with pytest.raises(ValueError, match="same frames"):
        compare([_preds("a", good, q, sp), _preds("b", bad, q + 1, sp)], tmp_path, None)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(models.CONFIGS, "tiny", TINY)
        run_study(
            "fake:256",
            out,
            ["single-robot", "hard-late", "handik"],
            retarget=fake_retarget(FakePairs(400)),
            model="tiny",
            epochs=2,
            threads=1,
        )
    return out


def test_study_trains_every_variant_and_compares_them(study):
    table = (study / "eval" / "table.md").read_text()
    for v in ("single-robot", "hard-late", "handik"):
        assert f"| {v} |" in table
        assert (study / "runs" / v / "done.json").is_file()
    assert (study / "eval" / "joint_max.png").is_file()


def test_evaluation_is_deterministic(study, tmp_path):
    a = evaluate_runs([study / "runs" / "hard-late"], "fake:256", tmp_path / "a")
    b = evaluate_runs([study / "runs" / "hard-late"], "fake:256", tmp_path / "b")
    assert a == b
    run = load_run(study / "runs" / "hard-late")
    ds = FakePairs(32, seed=2, space=run.space)
    assert np.array_equal(predict(run, ds).q_pred, predict(run, ds).q_pred)


def test_a_joined_set_is_named_by_all_its_parts(study, tmp_path):
    run = study / "runs" / "hard-late"
    scored = evaluate_datasets([run], ["fake:64,fake:32", "fake:48"], tmp_path)
    assert list(scored) == ["fake-64+fake-32", "fake-48"]
    table = (tmp_path / "table.md").read_text()
    assert "## fake-64+fake-32: test split, 16 frames" in table
    assert (tmp_path / "fake-64+fake-32" / "table.md").is_file()


def test_a_long_evaluation_logs_its_progress(study, monkeypatch):
    """Predicting shows frames done (here every update: the interval set to 0) in a log."""
    import io

    from shadowmap import progress

    monkeypatch.delenv("SHADOWMAP_PROGRESS", raising=False)
    monkeypatch.setattr(progress, "LOG_INTERVAL_S", 0.0)
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    run = load_run(study / "runs" / "hard-late")
    predict(run, FakePairs(40, seed=2, space=run.space), batch_size=16)
    lines = err.getvalue().splitlines()
    assert lines[-1].startswith("hard-late: frames predicted: 40/40 (100 %)")
    assert [line.split(": ")[2].split(" ")[0] for line in lines] == [
        "0/40",
        "16/40",
        "32/40",
        "40/40",
    ]


def test_study_trains_jointly_unless_told_to_teach_first(study, tmp_path, tiny):
    joint = json.loads((study / "runs" / "hard-late" / "config.json").read_text())
    assert joint["teacher"] == "" and not (study / "runs" / "hard-late" / "teacher").exists()
    out = tmp_path / "s"
    run_study("fake:128", out, ["hard-late", "single-robot"], model=tiny, epochs=1,
              threads=1, teacher="auto")  # fmt: skip
    taught = json.loads((out / "runs" / "hard-late" / "config.json").read_text())
    assert taught["teacher"] == str(out / "runs" / "single-robot")  # trained first, shared


def test_finished_study_runs_are_kept(study, capsys):
    before = (study / "runs" / "hard-late" / "last.pt").stat().st_mtime_ns
    run_study("fake:256", study, ["hard-late"], model="tiny", epochs=2, threads=1)
    assert (study / "runs" / "hard-late" / "last.pt").stat().st_mtime_ns == before
    assert "already trained" in capsys.readouterr().out


def test_a_second_run_with_the_same_name_is_told_apart(study, tmp_path):
    r = study / "runs" / "hard-late"
    res = evaluate_runs([r, r], "fake:256", tmp_path)
    assert [x["name"] for x in res] == ["hard-late", "hard-late#2"]


def test_unknown_study_variant_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown variants"):
        run_study("fake:16", tmp_path, ["medium"])


def test_training_config_records_the_study_settings(study):
    c = TrainConfig.from_dict(json.loads((study / "runs" / "handik" / "config.json").read_text()))
    assert c.epochs == 2 and c.model.size == "tiny" and c.variant == "handik"
    with pytest.raises(ValueError, match="unknown training config"):
        TrainConfig.from_dict({"data": "x", "out": "y", "colour": 1})
    assert callable(train)


def test_handik_retarget_survives_degenerate_predictions():
    from shadowmap.data.synthetic import SyntheticHands
    from shadowmap.learning.evaluate import shadow_retarget

    kp = SyntheticHands(seed=0, subjects=1, noise=None).crops(0, 3).keypoints.astype(np.float64)
    kp[1, 17] = kp[1, 16]  # a zero-length bone, as a keypoint net may predict
    q = shadow_retarget(kp)
    assert q.shape == (3, 24) and np.isfinite(q).all()
    np.testing.assert_array_equal(q[1], np.zeros(24))
    assert np.abs(q[0]).sum() > 0 and np.abs(q[2]).sum() > 0


def test_scaling_curve_tables_runs_by_pairs_seen(study, tmp_path, monkeypatch, tiny):
    spec = importlib.util.spec_from_file_location(
        "scaling_curve", Path(__file__).parents[2] / "studies" / "scaling_curve.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    runs = [study / "runs" / v for v in ("hard-late", "single-robot")]
    argv = ["scaling_curve", "--data", "fake:256", *map(str, runs), "--out", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", argv)
    mod.main()
    rows = (tmp_path / "scaling.md").read_text().splitlines()[2:]
    assert len(rows) == 2 and (tmp_path / "scaling.png").is_file()
    # fake:256 trains on 256 pairs; the study ran 2 epochs of each
    assert all("| 256 | 512 |" in r for r in rows)
    assert mod.pairs_seen(runs[0], "fake:256")[:2] == (256, 512)
