"""Int8 weight storage (`export --weights int8`): a smaller file computing exactly
the rounded model, which ONNX Runtime runs as a float graph and `--init` reloads."""

from __future__ import annotations

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from onnx import numpy_helper

from shadowmap.learning.export import check_outputs, export_run
from shadowmap.learning.exported import onnx_metadata
from shadowmap.learning.keypose import Keypose
from shadowmap.learning.quantize import QUANTIZED, float_initializers, quantize_weights
from shadowmap.learning.runs import init_weights, load_run
from shadowmap.learning.train import TrainConfig, train


@pytest.fixture(scope="module")
def ensemble_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("q") / "run"
    cfg = TrainConfig.of(
        data="fake:96", out=str(out), variant="keypose", epochs=1, batch_size=16,
        threads=1, head_members=3,
    )  # fmt: skip
    train(cfg)
    return load_run(out)


@pytest.fixture(scope="module")
def exports(ensemble_run, tmp_path_factory):
    root = tmp_path_factory.mktemp("exp")
    for w in ("float32", "int8"):
        export_run(ensemble_run, root / w, weights=w)
    return root


def _stored(path):
    return {i.name: numpy_helper.to_array(i) for i in onnx.load(str(path)).graph.initializer}


def test_large_linear_weights_become_int8_with_a_scale_per_output_column(exports):
    f32 = _stored(exports / "float32" / "policy.onnx")
    q8 = _stored(exports / "int8" / "policy.onnx")
    done = [n for n in f32 if n + QUANTIZED in q8]
    assert any("head.mlp" in n for n in done)
    deq = float_initializers(onnx.load(str(exports / "int8" / "policy.onnx")))
    for name in done:
        w, q, scale = f32[name], q8[name + QUANTIZED], q8[name + "_scale"]
        assert q.dtype == np.int8 and np.abs(q).max() == 127
        assert scale.shape[-1] == w.shape[-1] and scale.shape[-2] == 1  # (..., 1, N)
        assert np.abs(deq[name] - w).max() <= scale.max() / 2 + 1e-7  # round to nearest
    small = [n for n in f32 if n not in done]
    for name in small:  # everything else is stored as it was
        np.testing.assert_array_equal(q8[name], f32[name])
    size = {w: (exports / w / "policy.onnx").stat().st_size for w in ("float32", "int8")}
    assert size["int8"] < 0.5 * size["float32"]


def test_the_int8_file_is_the_rounded_model_in_both_exports(exports, ensemble_run):
    meta = json.loads((exports / "int8" / "policy.json").read_text())
    assert meta["weights"] == "int8"
    assert meta["max_abs_diff"]["onnx"] < 1e-4 and meta["max_abs_diff"]["torchscript"] < 1e-5
    assert 0 < meta["int8_vs_float32_random_crops"] < 0.05
    assert onnx_metadata(exports / "int8" / "policy.onnx")["weights"] == "int8"
    x = torch.rand(4, 1, 100, 100) * 2 - 1
    sess = ort.InferenceSession(str(exports / "int8" / "policy.onnx"))
    got = sess.run(None, {"crop": x.numpy()})[0]
    ts = torch.jit.load(str(exports / "int8" / "policy.pt"))
    np.testing.assert_allclose(got, ts(x).detach().numpy(), atol=1e-4)
    with torch.no_grad():  # the trained run itself is left in float32
        ref = ensemble_run.model.policy("human").eval()(x).numpy()
    np.testing.assert_allclose(got, ref, atol=0.05)


def test_onnx_runtime_folds_the_dequantization_into_float_constants(exports, tmp_path):
    so = ort.SessionOptions()
    so.optimized_model_filepath = str(tmp_path / "opt.onnx")
    ort.InferenceSession(str(exports / "int8" / "policy.onnx"), so)
    opt = onnx.load(str(tmp_path / "opt.onnx"))
    assert not [i.name for i in opt.graph.initializer if i.data_type == onnx.TensorProto.INT8]
    assert not [n for n in opt.graph.node if n.op_type == "Cast" and QUANTIZED in n.input[0]]


def test_init_from_an_int8_export_takes_its_exact_weights(exports, ensemble_run):
    path = exports / "int8" / "policy.onnx"
    model = Keypose(ensemble_run.space, members=3)
    init_weights(model, path, "keypose", ensemble_run.space)
    assert check_outputs(model.policy().eval(), path, None)["onnx"] < 1e-4


def test_only_linear_weights_are_touched_and_bad_storage_is_refused(exports, ensemble_run):
    model = onnx.load(str(exports / "float32" / "policy.onnx"))
    assert quantize_weights(model, min_elements=10**9) == []  # nothing large enough
    done = quantize_weights(model, min_elements=1)
    kinds = {n.op_type for n in model.graph.node for i in n.input if i in done}
    assert kinds <= {"MatMul", "Gemm"}
    onnx.checker.check_model(model)
    with pytest.raises(ValueError, match="weights must be one of"):
        export_run(ensemble_run, exports / "bad", weights="fp16")
