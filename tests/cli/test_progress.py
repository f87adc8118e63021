"""Progress bars draw on a terminal only; piped or logged stderr gets plain lines, once a
minute and only for long jobs, never carriage returns."""

from __future__ import annotations

import io
import sys
import time
from types import SimpleNamespace

from shadowmap.progress import progress_bar, show_progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_piped_stderr_has_no_bar(monkeypatch):
    monkeypatch.delenv("SHADOWMAP_PROGRESS", raising=False)
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert not show_progress()
    with progress_bar(total=3, file=err) as bar:
        for _ in range(3):
            bar.update(1)
    assert "\r" not in err.getvalue()
    assert err.getvalue() == ""  # shorter than a minute: nothing


def test_a_long_job_logs_plain_lines(monkeypatch):
    """Past the interval a logged job writes whole lines with its count, rate and time left."""
    from shadowmap import progress

    monkeypatch.delenv("SHADOWMAP_PROGRESS", raising=False)
    monkeypatch.setattr(progress, "LOG_INTERVAL_S", 0.0)
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    with progress_bar(total=4, desc="build, 1 pass", unit="pair") as bar:
        bar.set_postfix(rejects=2, refresh=False)
        for _ in range(4):
            bar.update(1)
    lines = err.getvalue().splitlines()
    assert "\r" not in err.getvalue() and lines
    assert lines[-1].startswith("build, 1 pass: 4/4 (100 %)")
    assert [line.split(": ")[1].split(" ")[0] for line in lines] == [
        f"{i}/4" for i in range(5)
    ]  # each count once
    assert "pair/s" in lines[-1] and "left" in lines[-1] and "rejects=2" in lines[-1]
    monkeypatch.setattr(progress, "LOG_INTERVAL_S", 60.0)
    err.truncate(0), err.seek(0)
    with progress_bar(total=50, desc="epoch 1/1", leave=False) as bar:
        for _ in range(50):  # as training does: a redraw at every step
            bar.update(1)
            bar.set_postfix(loss="0.1")
    assert err.getvalue() == ""  # under a minute: no line, redraws or not
    clock = [0.0]
    monkeypatch.setattr(progress, "time", SimpleNamespace(monotonic=lambda: clock[0]))
    with progress_bar(total=1000, desc="epoch 1/1") as bar:
        for i in range(1000):  # counts 995-999 print as 100 % too: only 1000 is the last
            clock[0] = 61.0 if i else 0.0  # a minute passes after the first count
            bar.update(1)
            bar.set_postfix(loss="0.1")
    lines = err.getvalue().splitlines()
    assert [line.split(" (")[0] for line in lines] == ["epoch 1/1: 2/1000", "epoch 1/1: 1000/1000"]
    monkeypatch.setattr(progress, "time", time)
    err.truncate(0), err.seek(0)
    monkeypatch.setenv("SHADOWMAP_PROGRESS", "0")
    with progress_bar(total=4) as bar:
        bar.update(4)
    assert err.getvalue() == ""


def test_terminal_draws_and_env_overrides(monkeypatch):
    monkeypatch.delenv("SHADOWMAP_PROGRESS", raising=False)
    monkeypatch.setattr(sys, "stderr", _Tty())
    assert show_progress()
    monkeypatch.setenv("SHADOWMAP_PROGRESS", "0")
    assert not show_progress()
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    monkeypatch.setenv("SHADOWMAP_PROGRESS", "1")
    assert show_progress()


def test_build_progress_uses_the_helper(monkeypatch, tmp_path):
    """The dataset build's bar (on by default) stays silent when stderr is piped."""
    from shadowmap.dataset import build
    from tests.support.standin import StandIn

    monkeypatch.delenv("SHADOWMAP_PROGRESS", raising=False)
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    build(tmp_path / "d", StandIn(40), chunk=20, progress=True)
    assert "\r" not in err.getvalue()
