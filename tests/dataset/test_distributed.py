"""The Dask build: several worker processes, same bytes, same resume."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from shadowmap.dataset import build
from tests.dataset.test_build import assert_same
from tests.support.standin import StandIn

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def client():
    here = str(Path(__file__).resolve().parents[2])  # the repo root: tests.support
    os.environ["PYTHONPATH"] = os.pathsep.join([here, *sys.path])  # for the worker processes
    cluster = distributed.LocalCluster(
        n_workers=3, threads_per_worker=1, processes=True, dashboard_address=None
    )
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


def test_distributed_build_matches_local_and_resumes(tmp_path, client):
    from shadowmap.dataset.distributed import build_distributed

    assert len(client.scheduler_info()["workers"]) == 3
    build(tmp_path / "local", StandIn(700, seed=4), chunk=100, progress=False)
    summary = build_distributed(
        tmp_path / "dask", StandIn(700, seed=4), client, chunk=100, progress=False
    )
    assert summary["complete"] and summary["pairs"] == 700
    assert_same(tmp_path / "local", tmp_path / "dask")
    markers = [json.loads(p.read_text()) for p in (tmp_path / "dask" / "build").glob("*.json")]
    pids = {int(m["worker"].rsplit(":", 1)[1]) for m in markers}
    assert len(pids) >= 2 and pids <= set(client.run(os.getpid).values())
    # Started locally, stopped, finished on the cluster.
    build(tmp_path / "mixed", StandIn(700, seed=4), chunk=100, progress=False, max_chunks=3)
    again = build_distributed(
        tmp_path / "mixed", StandIn(700, seed=4), client, chunk=100, progress=False
    )
    assert again["chunks_resumed"] == 3
    assert_same(tmp_path / "local", tmp_path / "mixed")
