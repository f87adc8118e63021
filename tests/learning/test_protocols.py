"""`shadowmap evaluate` per split protocol: one table per dataset, per-subject spread."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shadowmap.cli import main
from shadowmap.dataset import build
from shadowmap.dataset.torch_dataset import PairDataset
from shadowmap.learning import models
from shadowmap.learning.data import open_split
from shadowmap.learning.protocols import per_subject, protocol_label
from shadowmap.learning.train import TrainConfig, train
from tests.support.learning import TINY
from tests.support.standin import StandIn


def test_per_subject_scores_and_their_spread():
    true = np.zeros((6, 2))
    pred = np.array([[0.05, 0], [0.05, 0], [0.3, 0], [0.12, 0], [0.5, 0], [0.5, 0]])
    r = per_subject(pred, true, [0, 1], np.array([4, 4, 4, 9, 2, 2]))
    assert list(r["per_subject"]) == ["2", "4", "9"]
    assert r["per_subject"]["4"]["frames"] == 3
    assert r["per_subject"]["4"]["max_err_below_0.1"] == pytest.approx(2 / 3)
    s = r["across_subjects"]["max_err_below_0.15"]  # subjects 2, 4, 9: 0, 2/3, 1
    assert s["mean"] == pytest.approx(5 / 9) and s["min"] == 0.0 and s["max"] == 1.0
    assert s["std"] == pytest.approx(np.std([0, 2 / 3, 1], ddof=1))
    with pytest.raises(ValueError, match="subject ids"):
        per_subject(pred, true, [0], np.zeros(5))


def test_a_frame_split_of_sequences_is_the_sequence_protocol():
    assert protocol_label("frame", "sequences") == "sequence"
    assert protocol_label("frame", "frames") == "frame"
    assert protocol_label("subject", "sequences") == "subject"
    assert protocol_label(None, None) is None


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("protocols")
    subject, frame = root / "subjects16", root / "clips"
    build(subject, StandIn(320, seed=1, subjects=16, size=100), chunk=160, progress=False)
    clips = StandIn(200, seed=2, subjects=4, size=100, split="frame", motion="sequences")
    build(frame, clips, chunk=100, progress=False)
    run = root / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(models.CONFIGS, "tiny", TINY)
        cfg = TrainConfig.of(data=str(subject), out=str(run), variant="single-human", model="tiny",
                          epochs=1, batch_size=32, threads=1)  # fmt: skip
        train(cfg)
    return subject, frame, run


def test_evaluate_prints_a_table_per_protocol_and_the_subject_spread(setup, tmp_path, capsys):
    subject, frame, run = setup
    out = tmp_path / "eval"
    args = ["evaluate", str(run), "--data", str(subject), "--data", str(frame), "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "## subjects16: `subject` protocol" in text and "## clips: `sequence` protocol" in text
    assert "Across the 3 test subjects" in text and "decide recipes on --split val" in text
    held_out = json.loads((subject / "summary.json").read_text())["splits"]["test"]["subjects"]
    assert len(held_out) == 3 and str(held_out) in text
    m = json.loads((out / "subjects16" / "metrics.json").read_text())
    assert m["protocol"] == "subject" and m["subjects"] == held_out
    r = m["runs"][0]
    assert sorted(int(s) for s in r["per_subject"]) == held_out
    assert sum(s["frames"] for s in r["per_subject"].values()) == r["frames"]
    for key, s in r["across_subjects"].items():
        v = [p[key] for p in r["per_subject"].values()]
        assert s["mean"] == pytest.approx(np.mean(v)) and s["min"] == min(v)
        assert s["std"] == pytest.approx(np.std(v, ddof=1))
        assert f"| {r['name']} | {held_out[0]} |" in text
    f = json.loads((out / "clips" / "metrics.json").read_text())
    assert f["protocol"] == "sequence" and f["runs"][0]["frames"] == 20
    assert "per_subject" not in f["runs"][0]
    for d in ("subjects16", "clips"):
        assert (out / d / "joint_max.png").is_file() and (out / d / "table.md").is_file()
    assert (out / "table.md").read_text().count("## ") == 2


def test_one_dataset_writes_into_out_as_before(setup, tmp_path, capsys):
    subject, _, run = setup
    assert main(["evaluate", str(run), "--data", str(subject), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "joint_max.png").is_file() and (tmp_path / "metrics.json").is_file()
    table = (tmp_path / "table.md").read_text()
    assert table.startswith("## ") and "Per subject:" in table
    assert "`subject` protocol" in capsys.readouterr().out


def test_excluded_subjects_leave_the_split_and_the_title_says_so(setup, tmp_path, capsys):
    subject, frame, run = setup
    held_out = json.loads((subject / "summary.json").read_text())["splits"]["test"]["subjects"]
    drop, kept = held_out[0], held_out[1:]
    args = ["evaluate", str(run), "--data", str(subject), "--out", str(tmp_path)]
    assert main([*args, "--exclude-subjects", str(drop)]) == 0
    text = capsys.readouterr().out
    assert f"## subjects16 without subjects [{drop}]: `subject` protocol" in text
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["subjects"] == kept
    r = m["runs"][0]
    full = PairDataset(subject, "test")
    assert r["frames"] == int(np.isin(full.subjects, kept).sum()) < len(full)
    assert sorted(int(s) for s in r["per_subject"]) == kept
    for bad, why in ((held_out + [99], "not in the"), (held_out, "nothing left")):
        with pytest.raises(ValueError, match=why):
            PairDataset(subject, "test", exclude_subjects=bad)
    with pytest.raises(ValueError, match="one built folder only"):
        open_split(f"{subject},{frame}", "test", train=False, exclude_subjects=[drop])
