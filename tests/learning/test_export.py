"""Export of the deployable branch: ONNX and TorchScript give PyTorch's outputs."""

from __future__ import annotations

import json

import numpy as np
import onnxruntime as ort
import pytest
import torch

from shadowmap.learning.export import export_run
from shadowmap.learning.runs import load_run
from shadowmap.learning.train import TrainConfig, train


@pytest.fixture
def trained(tmp_path, tiny):
    run = tmp_path / "run"
    train(
        TrainConfig.of(
            data="fake:128", out=str(run), model=tiny, epochs=1, batch_size=32, threads=1
        )
    )
    return load_run(run)


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_onnx_and_torchscript_match_pytorch(trained, tmp_path):
    meta = export_run(trained, tmp_path / "exp")
    assert set(meta["max_abs_diff"]) == {"onnx", "torchscript"}
    policy = trained.model.policy("human").eval()
    x = torch.rand(3, 1, 100, 100) * 2 - 1
    with torch.no_grad():
        ref = policy(x).numpy()
    sess = ort.InferenceSession(str(tmp_path / "exp" / "policy.onnx"))
    for batch in (1, 3):  # the batch axis is dynamic
        got = sess.run(None, {"crop": x[:batch].numpy()})[0]
        assert got.shape == (batch, 24)
        np.testing.assert_allclose(got, ref[:batch], atol=1e-5)
    ts = torch.jit.load(str(tmp_path / "exp" / "policy.pt"))
    np.testing.assert_allclose(ts(x).detach().numpy(), ref, atol=1e-6)
    rec = json.loads((tmp_path / "exp" / "policy.json").read_text())
    assert rec["joint_space"] == trained.space.to_dict()


def test_exported_graph_keeps_outputs_in_limits(trained, tmp_path):
    export_run(trained, tmp_path / "exp", torchscript=False)
    sess = ort.InferenceSession(str(tmp_path / "exp" / "policy.onnx"))
    x = np.concatenate([np.full((1, 1, 100, 100), v, np.float32) for v in (-1e6, 1e6, np.nan)])
    q = sess.run(None, {"crop": x})[0]
    assert np.isfinite(q).all()
    sp = trained.space
    assert (q >= np.float32(sp.lower)).all() and (q <= np.float32(sp.upper)).all()


def test_handik_and_missing_branches_are_refused(tmp_path, tiny):
    run = tmp_path / "ik"
    train(
        TrainConfig.of(
            data="fake:64", out=str(run), model=tiny, variant="handik", epochs=1, threads=1
        )
    )
    with pytest.raises(ValueError, match="keypoints"):
        export_run(load_run(run), tmp_path / "x")
    run = tmp_path / "robot"
    train(
        TrainConfig.of(
            data="fake:64", out=str(run), model=tiny, variant="single-robot", epochs=1, threads=1
        )
    )
    with pytest.raises(ValueError, match="no human branch"):
        export_run(load_run(run), tmp_path / "y")
    assert (
        export_run(load_run(run), tmp_path / "z", side="robot", torchscript=False)["side"]
        == "robot"
    )


def test_onnx_carries_joint_names_and_encoding_and_evaluates_like_the_run(trained, tmp_path):
    import shadowmap
    from shadowmap.learning.data import open_split
    from shadowmap.learning.evaluate import predict
    from shadowmap.learning.exported import load_model, onnx_metadata

    out = tmp_path / "export"
    export_run(trained, out)
    meta = onnx_metadata(out / "policy.onnx")
    assert meta["joint_names"] == list(shadowmap.JOINT_NAMES) and meta["units"] == "rad"
    assert "normalised" in meta["input"] and meta["variant"] == "hard-late"
    ds = open_split("fake:64", "test", train=False)
    ref = predict(trained, ds)
    for path in (out, out / "policy.onnx"):
        got = predict(load_model(path), ds)
        assert got.active == ref.active
        np.testing.assert_allclose(got.q_pred, ref.q_pred, atol=1e-4)


def test_evaluate_cli_takes_an_exported_model(trained, tmp_path):
    from shadowmap.cli import main

    export_run(trained, tmp_path / "export")
    rc = main(
        ["evaluate", str(tmp_path / "export"), "--data", "fake:64", "--out", str(tmp_path / "e")]
    )
    assert rc == 0 and (tmp_path / "e" / "table.md").is_file()


def test_teleop_without_a_model_names_the_missing_bundled_one(tmp_path, monkeypatch, capsys):
    from shadowmap.cli import main
    from shadowmap.teleop import predictor

    monkeypatch.setattr(predictor, "BUNDLED_MODEL", tmp_path / "none.onnx")
    rc = main(["teleop", "--source", "synthetic:0", "--frames", "2", "--no-display"])
    assert rc == 1 and "no bundled model" in capsys.readouterr().err


def test_onnx_declares_a_fixed_output_of_24(trained, tmp_path):
    import onnx

    export_run(trained, tmp_path / "exp")
    m = onnx.load(str(tmp_path / "exp" / "policy.onnx"))
    (out,) = m.graph.output
    dims = [d.dim_param or d.dim_value for d in out.type.tensor_type.shape.dim]
    assert out.name == "joints" and dims == ["batch", 24]


def test_the_bundled_model_is_the_teleop_default_and_describes_itself(tmp_path, capsys):
    import shadowmap
    from shadowmap.cli import main
    from shadowmap.learning.exported import onnx_metadata
    from shadowmap.teleop.predictor import BUNDLED_MODEL

    meta = onnx_metadata(BUNDLED_MODEL)
    assert meta["variant"] == "keypose" and meta["joint_names"] == list(shadowmap.JOINT_NAMES)
    assert len(meta["joint_space"]["active"]) == 17 and meta["joint_space"]["tied"]
    out = tmp_path / "c.jsonl"
    rc = main(["teleop", "--source", "synthetic:3", "--frames", "4", "--no-display",
               "--sink", f"jsonl:{out}"])  # fmt: skip
    assert rc == 0 and str(BUNDLED_MODEL) in capsys.readouterr().err
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert rows and all(len(r["position"]) == 24 for r in rows)


def test_evaluate_averages_over_rolls_of_each_crop(tmp_path):
    from shadowmap.cli import main
    from shadowmap.learning.evaluate import predict
    from shadowmap.learning.exported import load_model
    from shadowmap.learning.fake import FakePairs
    from shadowmap.teleop.predictor import BUNDLED_MODEL, OnnxPredictor
    from shadowmap.vision import rolled_copies

    model = load_model(BUNDLED_MODEL)
    ds = FakePairs(6, space=model.space)
    got = predict(model, ds, batch_size=4, rolls=[0.0, 5.0])
    assert got.name.endswith("rolls 0,5") and got.q_pred.shape == (6, 24)
    plain = OnnxPredictor(BUNDLED_MODEL, threads=1)
    for i in (0, 5):
        b = ds[i]
        crops, centers = rolled_copies(b["human"][0].numpy(), b["human_center"].numpy(), [0, 5])
        want = np.mean([plain.predict(c, cc) for c, cc in zip(crops, centers, strict=True)], 0)
        np.testing.assert_allclose(got.q_pred[i], want, atol=1e-5)
    assert np.abs(got.q_pred - predict(model, ds).q_pred).max() > 0
    rc = main(["evaluate", str(BUNDLED_MODEL), "--data", "fake:16", "--split", "val",
               "--rolls", "0,3,-3", "--out", str(tmp_path / "e")])  # fmt: skip
    assert rc == 0 and "rolls 0,3,-3" in (tmp_path / "e" / "table.md").read_text()
