"""`shadowmap export`: a trained branch as ONNX and TorchScript, checked against PyTorch.

The exported graph is the deployable `JointPolicy`: (N, 1, 100, 100) crop in,
(N, 24) joints out, canonical order, inside the limits (bounded in the graph).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from shadowmap._core import __version__
from shadowmap.hand import JOINT_NAMES
from shadowmap.vision import DEFAULT_CROP

from .choices import ONNX_WEIGHTS
from .models import CROP
from .runs import Run, run_config


def policy_of(run: Run, side: str = "human") -> torch.nn.Module:
    return run.model.policy(side).eval()


def _example(batch: int = 2) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return torch.rand(batch, 1, CROP, CROP, generator=g) * 2 - 1


def takes_center(policy: torch.nn.Module) -> bool:
    """Whether ``policy`` reads the crop's centre beside the crop (a second input)."""
    return bool(getattr(policy, "takes_center", False))


def example_inputs(policy: torch.nn.Module, batch: int = 2) -> tuple[torch.Tensor, ...]:
    """Random crops, and for a policy that reads it a plausible crop centre (mm)."""
    x = _example(batch)
    if not takes_center(policy):
        return (x,)
    g = torch.Generator().manual_seed(1)
    lateral = (torch.rand(batch, 2, generator=g) - 0.5) * 400.0  # within 200 mm of the axis
    depth = 400.0 + torch.rand(batch, 1, generator=g) * 400.0
    return x, torch.cat([lateral, depth], 1)


def input_feed(policy: torch.nn.Module, inputs: tuple[torch.Tensor, ...]) -> dict:
    """The onnxruntime feed for ``inputs`` (:func:`example_inputs`)."""
    return dict(zip(INPUT_NAMES, (v.numpy() for v in inputs), strict=False))


#: How the exported model's input is encoded (also written into every ONNX file).
_CUBE = DEFAULT_CROP.cube[2]
INPUT_ENCODING = (
    f"crop: float32 (N, 1, {CROP}, {CROP}), the hand's {_CUBE:g} mm cube around its "
    f"depth-located centre (shadowmap.vision.locate_hand), depth normalised "
    f"(d - zc) / {_CUBE / 2:g} mm, clipped to [-1, 1], background and missing depth +1"
)
#: the second input of models that read it (train --crop-center)
CENTER_ENCODING = (
    "center: float32 (N, 3), the crop's centre (xc, yc, zc) in mm, camera frame "
    "(x right, y down, z along the optical axis; shadowmap.HandTracker.crop gives it "
    "as (u, v, z): x = (u - cx) z / fx, y = (v - cy) z / fy)"
)
INPUT_NAMES = ("crop", "center")


def export_onnx(
    policy: torch.nn.Module, path: str | Path, opset: int = 17, metadata: dict | None = None
) -> Path:
    """``policy`` as ONNX; ``metadata`` values (JSON-encoded) go in as ``shadowmap.KEY``."""
    path = Path(path)
    with warnings.catch_warnings():  # the legacy exporter warns that it is legacy
        warnings.simplefilter("ignore", DeprecationWarning)
        _onnx_export(policy, path, opset)
    import onnx

    training = policy.training
    try:  # in eval mode: a forward pass must not move batch-norm statistics
        with torch.no_grad():
            width = int(policy.eval()(*example_inputs(policy)).shape[1])
    finally:
        policy.train(training)
    model = onnx.load(str(path))
    # the exporter leaves a symbolic width after the in-graph limits (ScatterElements):
    # declare the fixed output size, (batch, 24), for consumers that read the signature
    (out,) = model.graph.output
    dim = out.type.tensor_type.shape.dim[1]
    dim.ClearField("dim_param")
    dim.dim_value = width
    for k, v in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = f"shadowmap.{k}", json.dumps(v)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _onnx_export(policy: torch.nn.Module, path: Path, opset: int) -> None:
    inputs = example_inputs(policy)
    names = list(INPUT_NAMES[: len(inputs)])
    torch.onnx.export(
        policy,
        inputs,
        str(path),
        input_names=names,
        output_names=["joints"],
        dynamic_axes={**{n: {0: "batch"} for n in names}, "joints": {0: "batch"}},
        opset_version=opset,
        dynamo=False,  # the TorchScript-based exporter: no onnxscript dependency
    )


def export_torchscript(policy: torch.nn.Module, path: str | Path) -> Path:
    path = Path(path)
    with torch.no_grad(), warnings.catch_warnings():  # deprecated in torch 2.x, still supported
        warnings.simplefilter("ignore", FutureWarning)
        torch.jit.trace(policy, example_inputs(policy)).save(str(path))
    return path


def check_outputs(
    policy: torch.nn.Module, onnx_path: Path | None, ts_path: Path | None, batch: int = 8
) -> dict[str, float]:
    """Largest absolute difference (rad) of each export from PyTorch on random crops."""
    x = example_inputs(policy, batch)
    with torch.no_grad():
        ref = policy(*x).numpy()
    diffs: dict[str, float] = {}
    if onnx_path is not None:
        import onnxruntime as ort

        sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
        diffs["onnx"] = float(np.abs(sess.run(None, input_feed(policy, x))[0] - ref).max())
    if ts_path is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            ts = torch.jit.load(str(ts_path))
        with torch.no_grad():
            diffs["torchscript"] = float(np.abs(ts(*x).numpy() - ref).max())
    return diffs


def _store_int8(policy: torch.nn.Module, path: Path) -> tuple[torch.nn.Module, float]:
    """Rewrite the ONNX at ``path`` with int8 weights; the policy with exactly those
    (rounded) weights, and how far it moved from ``policy`` on random crops (rad)."""
    import copy

    from .onnx_weights import load_policy_weights
    from .quantize import quantize_file

    quantize_file(path)
    rounded = copy.deepcopy(policy)
    load_policy_weights(rounded, path)  # checks the file against it (1e-4 rad)
    x = example_inputs(policy, 8)
    with torch.no_grad():
        moved = float((policy.eval()(*x) - rounded.eval()(*x)).abs().max())
    return rounded, moved


def export_run(
    run: Run,
    out: str | Path,
    side: str = "human",
    onnx: bool = True,
    torchscript: bool = True,
    tol: float = 1e-4,
    weights: str = "float32",
) -> dict[str, object]:
    """Write `policy.onnx` / `policy.pt` and `policy.json` (joint space, checks) into `out`.

    ``weights="int8"`` stores the ONNX linear-layer weights as int8 (a file about
    a third the size); the TorchScript file then carries the same rounded weights,
    so both exports compute the same function."""
    if weights not in ONNX_WEIGHTS:
        raise ValueError(f"weights must be one of {ONNX_WEIGHTS}, not {weights!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    policy = policy_of(run, side)
    about = {
        "name": run.name,
        "variant": run.variant,
        "joint_names": list(JOINT_NAMES),
        "units": "rad",
        "output": "joints: float32 (N, 24), shadowmap.JOINT_NAMES order, within the limits",
        "input": INPUT_ENCODING + ("; " + CENTER_ENCODING if takes_center(policy) else ""),
        "joint_space": run.space.to_dict(),
        "model": asdict(run_config(run.config).model),  # what `train --init FILE` rebuilds
        "version": __version__,
        "weights": weights,
    }
    onnx_path = export_onnx(policy, out / "policy.onnx", metadata=about) if onnx else None
    moved = None
    if onnx_path is not None and weights == "int8":
        policy, moved = _store_int8(policy, onnx_path)  # the rounded model from here on
    ts_path = export_torchscript(policy, out / "policy.pt") if torchscript else None
    diffs = check_outputs(policy, onnx_path, ts_path)
    bad = {k: v for k, v in diffs.items() if not v <= tol}
    if bad:
        raise RuntimeError(f"exported model differs from PyTorch by {bad} rad (tolerance {tol})")
    meta = {
        "run": str(run.path),
        "variant": run.variant,
        "side": side,
        "joint_space": run.space.to_dict(),
        "max_abs_diff": diffs,
        "weights": weights,
    }
    if moved is not None:
        meta["int8_vs_float32_random_crops"] = moved
    (out / "policy.json").write_text(json.dumps(meta, indent=1))
    return meta
