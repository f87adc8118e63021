"""``shadowmap build-dataset``: argument handling and the summary it prints."""

from __future__ import annotations

import pytest

from shadowmap.cli import UsageError
from shadowmap.cli.build_dataset import _options, format_summary
from shadowmap.dataset import build
from shadowmap.dataset.pipeline import PipelineConfig
from tests.support.standin import StandIn


def test_config_and_options_are_checked():
    with pytest.raises(ValueError, match="n >= 1"):
        PipelineConfig("synthetic", n=0)
    with pytest.raises(ValueError, match="root"):
        PipelineConfig("bighand")
    with pytest.raises(ValueError, match="source"):
        PipelineConfig("kinect", n=5)
    assert _options(["weight=0.2", "mode=fixed", "on=true"]) == {
        "weight": 0.2,
        "mode": "fixed",
        "on": True,
    }
    with pytest.raises(UsageError, match="KEY=VALUE"):
        _options(["novalue"])


def test_summary_text_names_rejects_and_splits(tmp_path):
    out = tmp_path / "d"
    text = format_summary(build(out, StandIn(300), chunk=100, progress=False), out)
    assert "300 pairs" in text and "not_collision_free" in text and "train:" in text
    partial = build(tmp_path / "e", StandIn(300), chunk=100, progress=False, max_chunks=1)
    assert "run the same command again" in format_summary(partial, tmp_path / "e")


def test_dask_local_listens_on_loopback_only():
    from shadowmap.cli.build_dataset import local_cluster

    seen = {}
    local_cluster(lambda **kw: seen.update(kw), 3)
    assert seen["n_workers"] == 3 and seen["host"] == "127.0.0.1"
    assert seen["dashboard_address"].startswith("127.0.0.1:")
