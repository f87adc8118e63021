"""Dataset builds: store format, determinism, resume after SIGKILL, refusals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zarr

from shadowmap.dataset import PairStore, StoreError, build
from shadowmap.dataset.reader import ImageReader
from tests.support.standin import StandIn

HERE = Path(__file__).resolve().parents[2]  # the repo root: tests.support


def arrays(root: Path) -> dict[str, np.ndarray]:
    group = zarr.open_group(Path(root) / "pairs.zarr", mode="r")
    return {name: group[name][:] for name in group.array_keys()}


def assert_same(a: Path, b: Path) -> None:
    x, y = arrays(a), arrays(b)
    assert sorted(x) == sorted(y)
    for name in x:
        assert x[name].dtype == y[name].dtype
        assert np.array_equal(x[name], y[name], equal_nan=True), name


def test_store_holds_what_the_producer_made(tmp_path):
    producer = StandIn(300, seed=3)
    summary = build(tmp_path / "d", producer, chunk=128, progress=False)
    got = arrays(tmp_path / "d")
    for k, start in enumerate(range(0, 300, 128)):
        slots = range(start, min(start + 128, 300))
        made = producer.produce(k, slots).arrays
        for name, values in made.items():
            assert np.array_equal(got[name][slots.start : slots.stop], values, equal_nan=True), name
    assert summary["complete"] and summary["pairs"] == 300
    assert got["valid"].all()
    # Rejected candidates were replaced, and counted by reason.
    assert summary["attempts"] == 300 + sum(summary["rejects"].values())
    assert set(summary["rejects"]) == {"not_collision_free", "empty_human_crop"}
    assert summary["rejects"]["not_collision_free"] > 0


def test_fast_reader_matches_zarr(tmp_path):
    build(tmp_path / "d", StandIn(200, finite=True), chunk=64, progress=False)
    store = PairStore.open(tmp_path / "d")
    got = arrays(tmp_path / "d")
    human, robot = ImageReader(store, "human"), ImageReader(store, "robot")
    for i in [0, 1, 63, 64, 150, 199]:
        assert np.array_equal(human.read(i), got["human"][i], equal_nan=True)
        assert np.array_equal(robot.read_pair(i), got["robot"][i], equal_nan=True)
        assert np.array_equal(robot.read(i, 7), got["robot"][i, 7], equal_nan=True)
    with pytest.raises(IndexError):
        robot.read(0, 9)


def test_finite_source_leaves_rejected_slots_empty(tmp_path):
    summary = build(tmp_path / "d", StandIn(256, finite=True), chunk=64, progress=False)
    got = arrays(tmp_path / "d")
    valid = got["valid"]
    assert valid.sum() == summary["pairs"] == 256 - sum(summary["rejects"].values()) < 256
    assert np.isnan(got["human"][~valid]).all() and np.isnan(got["joints"][~valid]).all()
    assert np.isfinite(got["robot"][valid]).all()
    src = got["source_index"][valid]
    assert len(np.unique(src)) == len(src) and src.max() < 256


def test_bit_identical_whatever_the_worker_count(tmp_path):
    build(tmp_path / "one", StandIn(600, seed=5), chunk=100, progress=False)
    build(tmp_path / "three", StandIn(600, seed=5), chunk=100, workers=3, progress=False)
    assert_same(tmp_path / "one", tmp_path / "three")
    other = build(tmp_path / "seed6", StandIn(600, seed=6), chunk=100, progress=False)
    assert other["complete"]
    assert not np.array_equal(
        arrays(tmp_path / "one")["joints"], arrays(tmp_path / "seed6")["joints"]
    )


def _start_build(out: Path, n: int, delay: float, **kwargs) -> subprocess.Popen:
    code = (
        "import sys; from tests.support.standin import StandIn; "
        "from shadowmap.dataset import build; "
        f"build(sys.argv[1], StandIn({n}, seed=9, delay={delay}), chunk=50, progress=False)"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), *sys.path])}
    return subprocess.Popen([sys.executable, "-c", code, str(out)], env=env, **kwargs)


def _wait_for_markers(out: Path, count: int) -> None:
    deadline = time.time() + 60
    while time.time() < deadline and len(list((out / "build").glob("chunk-*.json"))) < count:
        time.sleep(0.02)


def test_resume_after_sigkill_gives_the_uninterrupted_result(tmp_path):
    out = tmp_path / "killed"
    proc = _start_build(out, 1000, delay=0.15)
    markers = out / "build"
    deadline = time.time() + 60
    while time.time() < deadline and len(list(markers.glob("chunk-*.json"))) < 4:
        time.sleep(0.02)
    time.sleep(0.07)  # likely mid-chunk
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_done = len(list(markers.glob("chunk-*.json")))
    assert 4 <= n_done < 20, "the build should have been killed part-way"
    assert not (out / "summary.json").exists()
    # The same command again finishes the job.
    proc = _start_build(out, 1000, delay=0.0)
    assert proc.wait(timeout=120) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["pairs"] == 1000
    assert summary["chunks_resumed"] == n_done
    build(tmp_path / "straight", StandIn(1000, seed=9), chunk=50, progress=False)
    assert_same(out, tmp_path / "straight")
    assert not list(out.rglob("*.tmp-*"))


def test_foreign_or_mismatched_out_is_refused(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(StoreError, match="not a shadowmap dataset"):
        build(foreign, StandIn(100), chunk=50, progress=False)
    assert (foreign / "thesis.tex").read_text() == "precious"
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(StoreError):
        build(afile, StandIn(100), chunk=50, progress=False)
    build(tmp_path / "d", StandIn(100, seed=1), chunk=50, progress=False)
    with pytest.raises(StoreError, match="seed"):
        build(tmp_path / "d", StandIn(100, seed=2), chunk=50, progress=False)
    with pytest.raises(StoreError, match="chunk"):
        build(tmp_path / "d", StandIn(100, seed=1), chunk=25, progress=False)


def test_corrupted_out_is_refused(tmp_path):
    out = tmp_path / "d"
    build(out, StandIn(100), chunk=50, progress=False)
    victim = out / "pairs.zarr" / "joints" / "c" / "1" / "0"
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    with pytest.raises(StoreError, match="chunk 1.*does not match"):
        build(out, StandIn(100), chunk=50, progress=False)
    (out / "dataset.json").write_text("{not json")
    with pytest.raises(StoreError, match="unreadable manifest"):
        build(out, StandIn(100), chunk=50, progress=False)


def test_partial_build_resumes_in_process(tmp_path):
    first = build(tmp_path / "d", StandIn(500), chunk=100, progress=False, max_chunks=2)
    assert not first["complete"] and first["chunks_done"] == 2
    second = build(tmp_path / "d", StandIn(500), chunk=100, progress=False)
    assert second["complete"] and second["chunks_resumed"] == 2
    build(tmp_path / "e", StandIn(500), chunk=100, progress=False)
    assert_same(tmp_path / "d", tmp_path / "e")


def test_summary_and_figures(tmp_path):
    summary = build(tmp_path / "d", StandIn(400, subjects=12), chunk=100, progress=False)
    assert (tmp_path / "d" / "contact_sheet.png").stat().st_size > 1000
    assert (tmp_path / "d" / "joint_histograms.png").stat().st_size > 1000
    stats = summary["stats"]["residual"]
    assert 0 < stats["p50"] <= stats["p95"] <= stats["max"]
    assert summary["bytes_per_pair"] > 0
    attrs = zarr.open_group(tmp_path / "d" / "pairs.zarr", mode="r").attrs["shadowmap"]
    assert attrs["summary"]["pairs"] == 400 and attrs["seed"] == 0


def test_a_second_builder_is_refused_while_the_first_runs(tmp_path):
    out = tmp_path / "d"
    proc = _start_build(out, 400, delay=0.3)
    _wait_for_markers(out, 1)
    with pytest.raises(StoreError, match=rf"busy.*PID {proc.pid}.*build.lock"):
        build(out, StandIn(400, seed=9), chunk=50, progress=False)
    with pytest.raises(StoreError, match="busy"):
        build(out, StandIn(400, seed=1), chunk=50, progress=False)
    assert proc.wait(timeout=120) == 0  # its temporary files were left alone
    assert json.loads((out / "summary.json").read_text())["pairs"] == 400
    assert build(out, StandIn(400, seed=9), chunk=50, progress=False)["chunks_resumed"] == 8
    build(out, StandIn(400, seed=9), chunk=50, progress=False)  # the lock was released
    build(tmp_path / "straight", StandIn(400, seed=9), chunk=50, progress=False)
    assert_same(out, tmp_path / "straight")


def test_racing_builders_on_a_new_out_one_wins(tmp_path):
    out = tmp_path / "new"
    procs = [_start_build(out, 400, delay=0.5, stderr=subprocess.PIPE) for _ in range(2)]
    results = [(p.wait(timeout=120), p.stderr.read().decode()) for p in procs]
    assert sorted(rc for rc, _ in results) == [0, 1], results
    loser = next(err for rc, err in results if rc)
    assert "busy" in loser and str(out) in loser
    assert not list(tmp_path.glob(".new.creating-*"))
    build(tmp_path / "straight", StandIn(400, seed=9), chunk=50, progress=False)
    assert_same(out, tmp_path / "straight")


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_creation_folders_are_removed(tmp_path):
    import fcntl

    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead, locked = _dead_pid(), _dead_pid()
        keep = [tmp_path / f".d.creating-{sleeper.pid}", tmp_path / f".other.creating-{dead}"]
        keep.append(tmp_path / f".d.creating-{locked}")  # e.g. a creator on another host
        stale = tmp_path / f".d.creating-{dead}"
        for folder in [stale, *keep]:
            (folder / "pairs.zarr").mkdir(parents=True)
            (folder / "build.lock").write_text("")
        with open(keep[2] / "build.lock") as held:
            fcntl.flock(held, fcntl.LOCK_EX)
            build(tmp_path / "d", StandIn(100), chunk=50, progress=False)
        assert not stale.exists()
        assert all(folder.is_dir() for folder in keep)
    finally:
        sleeper.kill()
        sleeper.wait()
