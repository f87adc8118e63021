"""The light install: the CLI's front door and the teleop path run without torch.

Each check runs in a fresh interpreter (``sys.modules`` of this one already
holds torch): either watching that torch is never imported, or with torch
blocked outright, as on an install without ``shadowmap[train]``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# Makes `import torch` (and torch.*) fail as if it were not installed.
BLOCK_TORCH = """
import sys

class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
        return None

sys.meta_path.insert(0, _NoTorch())
"""


def _python(code: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO / "python")}
    env.pop("SHADOWMAP_DEBUG", None)
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def test_cli_help_imports_no_torch():
    r = _python(
        """
        import contextlib, io, sys
        import shadowmap.cli
        assert "torch" not in sys.modules, "import shadowmap.cli imported torch"
        from shadowmap.cli import VERBS, build_parser
        for argv in (["--help"], *([v.replace("_", "-"), "--help"] for v in VERBS)):
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                try:
                    build_parser().parse_args(argv)
                except SystemExit as e:
                    assert e.code == 0, (argv, e.code)
            assert "usage: shadowmap" in out.getvalue(), argv
            heavy = [m for m in ("torch", "onnxruntime", "matplotlib") if m in sys.modules]
            assert not heavy, f"{argv} imported {heavy}"
        print("ok")
        """
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


def test_version():
    r = _python("from shadowmap.cli import main; raise SystemExit(main(['--version']))")
    import shadowmap

    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"shadowmap {shadowmap.__version__}"


def test_evaluate_splits_match_the_dataset():
    from shadowmap.cli.evaluate import SPLITS
    from shadowmap.dataset.splits import SPLITS as DATASET_SPLITS

    assert SPLITS == DATASET_SPLITS


@pytest.fixture(scope="module")
def onnx_model(tmp_path_factory) -> Path:
    """A tiny policy (crop -> 24 joints) exported with shadowmap's own exporter."""
    pytest.importorskip("onnxruntime")
    torch = pytest.importorskip("torch")
    from shadowmap.learning.export import export_onnx

    class Tiny(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.head = torch.nn.Linear(1, 24)

        def forward(self, x):
            return self.head(x.mean(dim=(2, 3)))

    return export_onnx(Tiny().eval(), tmp_path_factory.mktemp("onnx") / "policy.onnx")


def test_without_torch(onnx_model, tmp_path):
    r = _python(
        BLOCK_TORCH
        + """
import sys
import numpy as np

import shadowmap
from shadowmap import ShadowHand
hand = ShadowHand()
points = hand.keypoints(np.zeros(hand.dof))
assert np.all(np.isfinite(points)) and points.shape[-1] == 3, points.shape

import shadowmap.teleop
from shadowmap.teleop import load_predictor
predictor, times = load_predictor(sys.argv[1])
joints = predictor.predict(np.zeros((100, 100), np.float32))
assert joints.shape == (24,), joints.shape
assert "torch" not in sys.modules

from shadowmap.cli import main
code = main(["train", "--data", "fake:8", "--out", sys.argv[2]])
assert code == 1, code
print("ok")
""",
        str(onnx_model),
        str(tmp_path / "run"),
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("ok")
    assert "pip install 'shadowmap[train]'" in r.stderr
    assert "Traceback" not in r.stderr


def test_torchscript_loads_without_future_warning(tmp_path):
    """Loading a TorchScript export (``policy.pt``) prints no FutureWarning on every run."""
    import warnings

    torch = pytest.importorskip("torch")
    from shadowmap.learning.export import export_torchscript
    from shadowmap.teleop import load_predictor

    class Tiny(torch.nn.Module):
        def forward(self, x):
            return x.mean(dim=(2, 3)).repeat(1, 24)

    path = export_torchscript(Tiny().eval(), tmp_path / "policy.pt")
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        predictor, _ = load_predictor(path, "torch")
    assert predictor.name == "torchscript"


def test_wheel_metadata_splits_the_extras_and_carries_the_license(tmp_path):
    """The metadata maturin writes into the wheel (its PEP 517 metadata step, no compile)."""
    import shutil
    import subprocess
    from pathlib import Path

    maturin = shutil.which("maturin") or str(Path(sys.executable).parent / "maturin")
    root = Path(__file__).resolve().parents[2]
    subprocess.run(
        [maturin, "pep517", "write-dist-info", "--metadata-directory", str(tmp_path)],
        cwd=root, check=True, capture_output=True,
    )  # fmt: skip
    (info,) = tmp_path.glob("shadowmap-*.dist-info")
    meta = (info / "METADATA").read_text()
    base = [
        line.split(":", 1)[1].strip()
        for line in meta.splitlines()
        if line.startswith("Requires-Dist:") and "extra ==" not in line
    ]
    assert not any(r.startswith(("torch", "onnxruntime", "matplotlib")) for r in base), base
    for extra in ("teleop", "train", "distributed", "video", "realsense", "all"):
        assert f"Provides-Extra: {extra}" in meta
    assert "torch>=2.2 ; extra == 'train'" in meta
    assert "onnxruntime>=1.17 ; extra == 'teleop'" in meta
    assert "License-Expression: Apache-2.0" in meta
    assert "Apache License" in (info / "licenses" / "LICENSE").read_text()
