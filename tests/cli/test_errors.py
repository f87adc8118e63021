"""The CLI's one error path: messages naming the option and path, not tracebacks.

Exit 2 for usage errors, 1 for failures, 130 for Ctrl-C. Most cases run
in-process through ``shadowmap.cli.main`` (what prints the message); a few
run as ``python -m shadowmap`` to check the real exit code and stderr.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shadowmap.cli
from shadowmap.cli import main
from shadowmap.dataset.store import MANIFEST, Field, PairStore

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def world(tmp_path, monkeypatch):
    """Bad inputs of every kind, in a folder that is also the working directory."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "export").mkdir()
    (tmp_path / "export" / "policy.pt").write_text("not a model")
    (tmp_path / "junk.onnx").write_text("not a model")
    (tmp_path / "afile").write_text("")
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    (tmp_path / "ds" / "pairs.zarr").mkdir(parents=True)
    (tmp_path / "ds" / MANIFEST).write_text("{}")
    fields = [Field("joints", (24,), "float32"), Field("valid", (), "bool")]
    PairStore.create(tmp_path / "corrupt", fields, n_slots=4, chunk=4, spec={}, attrs={})
    (tmp_path / "corrupt" / "pairs.zarr" / "joints" / "zarr.json").write_text("{not json")
    return tmp_path


# (argv, exit code, what stderr must name)
CASES = {
    "teleop-policy-not-torchscript": (
        ["teleop", "--model", "export", "--frames", "1"],
        1,
        ["not TorchScript", "export/policy.pt", "torch.jit.load said"],
    ),
    "teleop-junk-onnx": (["teleop", "--model", "junk.onnx"], 1, ["ONNX", "junk.onnx"]),
    "teleop-no-model": (["teleop", "--model", "nothing.onnx"], 1, ["nothing.onnx"]),
    "teleop-backend-choices": (["teleop", "--model", "home", "--backend", "tpu"], 2, ["--backend"]),
    "teleop-bad-source": (["teleop", "--model", "home", "--source", "webcam"], 2, ["webcam"]),
    "teleop-bad-sink": (["teleop", "--model", "home", "--sink", "udp:host:port"], 2, ["udp"]),
    "build-root-missing": (
        ["build-dataset", "--source", "bighand", "--root", "nowhere", "--out", "d"],
        1,
        ["--root", "nowhere"],
    ),
    "build-bighand-needs-root": (
        ["build-dataset", "--source", "bighand", "--out", "d"],
        2,
        ["--root", "--source bighand"],
    ),
    "build-synthetic-needs-n": (
        ["build-dataset", "--source", "synthetic", "--out", "d"],
        2,
        ["--n", "--source synthetic"],
    ),
    "build-out-under-a-file": (
        ["build-dataset", "--source", "synthetic", "--n", "4", "--out", "afile/d"],
        1,
        ["--out", "afile"],
    ),
    "build-out-symlink": (
        ["build-dataset", "--source", "synthetic", "--n", "4", "--out", "link"],
        2,
        ["--out", "link", "symlink", "real"],
    ),
    "build-retarget-unknown-key": (
        ["build-dataset", "--source", "synthetic", "--n", "4", "--out", "d", "--retarget", "x=1"],
        2,
        ["--retarget", "x", "distal"],
    ),
    "build-retarget-no-value": (
        ["build-dataset", "--source", "synthetic", "--n", "4", "--out", "d", "--retarget", "x"],
        2,
        ["--retarget", "KEY=VALUE"],
    ),
    "build-source-choices": (["build-dataset", "--source", "kinect", "--out", "d"], 2, ["kinect"]),
    "train-data-missing": (["train", "--data", "gone", "--out", "r"], 1, ["--data gone"]),
    "train-data-pairs-zarr": (
        ["train", "--data", "ds/pairs.zarr", "--out", "r"],
        1,
        ["--data", "ds/pairs.zarr", "no dataset.json", "parent"],
    ),
    "train-variant-choices": (["train", "--data", "fake:8", "--out", "r", "--variant", "x"], 2, []),
    "train-missing-out": (["train", "--data", "fake:8"], 2, ["--out"]),
    "train-config-missing": (["train", "--config", "no.json"], 1, ["--config", "no.json"]),
    "train-corrupt-zarr-json": (
        ["train", "--data", "corrupt", "--out", "r"],
        1,
        [os.path.join("corrupt", "pairs.zarr", "joints", "zarr.json")],
    ),
    "render-gesture-choices": (["render", "--gesture", "wave"], 2, ["--gesture", "fist"]),
    "render-q-not-a-number": (["render", "--q", "FFJ3=abc"], 2, ["--q", "abc"]),
    "render-q-outside-limits": (["render", "--q", "FFJ3=9"], 2, ["--q", "FFJ3"]),
    "info-urdf-missing": (["info", "--urdf", "/missing.urdf"], 1, ["--urdf", "/missing.urdf"]),
    "synth-frames": (["synth", "--out", "s", "--frames", "0"], 2, ["--frames"]),
    "export-run-missing": (["export", "norun", "--out", "e"], 1, ["no training run at norun"]),
    "export-not-a-run": (["export", "real", "--out", "e"], 1, ["real is not a training run"]),
    "export-junk-checkpoint": (
        ["export", "afile", "--out", "e"],
        1,
        ["afile is not a loadable shadowmap checkpoint"],
    ),
}


def run_main(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as e:  # argparse's own errors
        return int(e.code)


@pytest.mark.parametrize("name", CASES)
def test_bad_input_gives_a_message_and_an_exit_code(name, world, capsys):
    argv, code, names = CASES[name]
    assert run_main(argv) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err and "weights_only" not in err  # no library boilerplate
    assert "error:" in err
    for text in names:
        assert text in err, f"{text!r} not in {err!r}"


def test_the_message_form_and_no_traceback_from_the_entry_point(world):
    env = {**os.environ, "PYTHONPATH": str(REPO / "python")}
    env.pop("SHADOWMAP_DEBUG", None)

    def run(*argv, **extra):
        cmd = [sys.executable, "-m", "shadowmap", *argv]
        p = subprocess.run(cmd, env={**env, **extra}, capture_output=True, text=True, timeout=120)
        return p.returncode, p.stderr

    rc, err = run("build-dataset", "--source", "bighand", "--out", "d")
    assert rc == 2 and "Traceback" not in err
    assert "shadowmap build-dataset: error: --source bighand needs --root" in err
    rc, err = run("info", "--urdf", "/missing.urdf")
    assert rc == 1 and err.strip() == "shadowmap info: error: --urdf /missing.urdf: no such file"
    rc, err = run("info", "--urdf", "/missing.urdf", SHADOWMAP_DEBUG="1")
    assert rc == 1 and "Traceback" in err and "FileNotFoundError" in err
    assert not (world / "d").exists()


def test_debug_shows_the_traceback(world, monkeypatch):
    with pytest.raises(FileNotFoundError, match="--urdf"):
        main(["--debug", "info", "--urdf", "/missing.urdf"])
    with pytest.raises(FileNotFoundError, match="--urdf"):
        main(["info", "--urdf", "/missing.urdf", "--debug"])
    monkeypatch.setenv("SHADOWMAP_DEBUG", "1")
    with pytest.raises(FileNotFoundError):
        main(["info", "--urdf", "/missing.urdf"])


def test_unwritable_out_names_the_option(world, monkeypatch, capsys):
    # os.access is what the check asks; root may write anywhere, so fake a read-only folder
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == world else real(p, m))
    argv = ["build-dataset", "--source", "synthetic", "--n", "4", "--out", str(world / "d")]
    assert main(argv) == 1
    assert f"--out {world / 'd'}: {world} is not writable" in capsys.readouterr().err


def _verb_raising(monkeypatch, exc: BaseException) -> None:
    from shadowmap.cli import info

    def run(args):
        raise exc

    monkeypatch.setattr(info, "run", run)


def test_ctrl_c_exits_130_quietly(monkeypatch, capsys):
    _verb_raising(monkeypatch, KeyboardInterrupt())
    assert main(["info"]) == 130
    assert capsys.readouterr().err == "shadowmap info: interrupted\n"


def test_bugs_keep_their_traceback(monkeypatch):
    # raised here (not by shadowmap) or inside numpy: a bug, not a message
    _verb_raising(monkeypatch, ValueError("from a library"))
    with pytest.raises(ValueError, match="library"):
        main(["info"])
    from shadowmap.cli import info

    monkeypatch.setattr(info, "run", lambda args: np.stack([]))
    with pytest.raises(ValueError):
        main(["info"])
    _verb_raising(monkeypatch, ZeroDivisionError())
    with pytest.raises(ZeroDivisionError):
        main(["info"])


def test_exit_codes_by_kind():
    def raised(e: BaseException) -> BaseException:
        try:
            raise e
        except BaseException as caught:
            return caught

    from shadowmap import ShadowmapError

    assert shadowmap.cli.exit_code(shadowmap.cli.UsageError("x")) == 2
    assert shadowmap.cli.exit_code(raised(PermissionError(13, "denied", "f"))) == 1
    assert shadowmap.cli.exit_code(raised(ShadowmapError("core"))) == 1
    assert shadowmap.cli.exit_code(raised(RuntimeError("not ours"))) is None
    assert shadowmap.cli.message(PermissionError(13, "Permission denied", "f")) == (
        "Permission denied: f"
    )
