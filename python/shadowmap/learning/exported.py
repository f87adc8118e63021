"""An exported model (``policy.onnx`` or its folder) as a run: what ``evaluate`` scores.

The joint space travels inside the ONNX file (metadata written by
``export_run``), so a bare ``.onnx`` is enough; onnxruntime runs it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .joints import JointSpace
from .runs import Run, load_run

META_PREFIX = "shadowmap."


def onnx_path_of(path: str | Path) -> Path | None:
    """The ONNX file a path names (the file, or an export folder's policy.onnx), else None."""
    p = Path(path)
    if p.is_file() and p.suffix == ".onnx":
        return p
    if p.is_dir() and (p / "policy.onnx").is_file() and not (p / "best.pt").is_file():
        return p / "policy.onnx"
    return None


def onnx_metadata(path: str | Path) -> dict[str, Any]:
    """The ``shadowmap.*`` metadata of an exported ONNX model, values decoded from JSON."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    raw = sess.get_modelmeta().custom_metadata_map
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k.startswith(META_PREFIX):
            try:
                out[k[len(META_PREFIX) :]] = json.loads(v)
            except ValueError:
                out[k[len(META_PREFIX) :]] = v
    return out


class _OnnxPolicy:
    """(N, 1, 100, 100) torch crops -> (N, 24) torch joints, through onnxruntime."""

    def __init__(self, path: Path) -> None:
        import onnxruntime as ort

        self.sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        self.takes_center = "center" in [i.name for i in self.sess.get_inputs()]

    def __call__(self, x: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
        feed = {"crop": x.float().contiguous().numpy()}
        if self.takes_center:
            if center is None:
                raise ValueError("this model reads the crop's centre (mm) beside the crop")
            feed["center"] = center.float().contiguous().numpy()
        out = self.sess.run(None, feed)[0]
        return torch.from_numpy(np.asarray(out, np.float32))

    def eval(self) -> _OnnxPolicy:
        return self


class _OnnxModel:
    """The part of a TeachNet-like model that evaluation uses."""

    robot = None

    def __init__(self, path: Path) -> None:
        self.human = _OnnxPolicy(path)

    def policy(self, side: str = "human") -> _OnnxPolicy:
        if side != "human":
            raise ValueError("an exported model has only its human branch")
        return self.human

    def joints(self, b: Mapping[str, torch.Tensor], retarget: object = None) -> np.ndarray:
        center = b["human_center"] if self.human.takes_center else None
        return self.human(b["human"], center).numpy()

    def eval(self) -> _OnnxModel:
        return self


def load_model(path: str | Path) -> Run:
    """A training run (folder or checkpoint), or an exported ONNX model (file or folder)."""
    onnx_file = onnx_path_of(path)
    if onnx_file is None:
        return load_run(path)
    meta = onnx_metadata(onnx_file)
    if "joint_space" not in meta:
        raise ValueError(
            f"{onnx_file} carries no shadowmap joint space (export it with `shadowmap export`)"
        )
    config = {"variant": meta.get("variant", "exported"), "name": meta.get("name", "")}
    config["name"] = config["name"] or Path(path).stem
    space = JointSpace.from_dict(meta["joint_space"])
    return Run(Path(path), config, space, _OnnxModel(onnx_file), -1, {})  # type: ignore[arg-type]
