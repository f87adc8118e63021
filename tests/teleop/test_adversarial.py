"""The loop against hostile user code: whatever sinks, networks and sources do, every
command any sink receives is finite, in limits, under the hand's velocity limit on the
stamps sent, and collision-free."""

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from shadowmap.teleop import (
    ArraySource,
    Command,
    ConstantPredictor,
    Frame,
    FunctionPredictor,
    JsonLinesSink,
    LoopOptions,
    SafetyGuard,
    Sink,
    TeleopLoop,
    Verdict,
    file_source,
    make_guard,
    save_frames,
)
from shadowmap.teleop.preview import PreviewSink, skeleton_renderer
from tests.support.teleop import (
    BallCollision,
    BlockingSink,
    FailingSink,
    ListSink,
    assert_all_safe,
    colliding_pose,
    guard,
    limits,
)


class Snapshot(Sink):
    """What the sink held at the moment of each send (later edits by others must not show)."""

    queue = 1 << 20

    def __init__(self, name="snapshot"):
        self.name, self.cmds, self.seen = name, [], []

    def send(self, cmd):
        self.cmds.append(cmd)
        self.seen.append(np.array(cmd.q, copy=True))


class Degrees(Sink):
    """Converts to degrees in place, as a careless user sink would."""

    name = "degrees"

    def send(self, cmd):
        cmd.q *= 180 / np.pi


class Sneaky(Sink):
    """Makes its copy writable, scribbles on it and on every command it ever got."""

    name = "sneaky"
    queue = 1 << 20

    def __init__(self):
        self.kept = []

    def send(self, cmd):
        self.kept.append(cmd)
        for c in self.kept[-5:]:
            c.q.flags.writeable = True
            c.q[:] = 1e6
            if c.crop is not None:
                c.crop.flags.writeable = True
                c.crop[:] = np.nan


def received(path: Path) -> list[Command]:
    """The commands a jsonl sink wrote, timed by their stamps (what a robot gets)."""
    out = []
    for line in path.read_text().splitlines():
        r = json.loads(line)
        q = np.array(r["position"], dtype=np.float64)
        out.append(Command(r["seq"], r["stamp"], r["stamp"], q, tuple(r["name"]), r["status"]))
    return out


def run_loop(source, predictor, sinks, g=None, duration=None, **opt):
    lim = limits()
    g = g or guard(lim, BallCollision(colliding_pose(lim)))
    log = io.StringIO()
    loop = TeleopLoop(source, predictor, g, sinks, LoopOptions(display=False, **opt), log=log)
    return loop.run(duration=duration), g, log.getvalue()


def hostile_outputs(lim, rng, n):
    """NaN, inf, huge, wrong shape, non-numeric, colliding and extreme predictions."""
    bad = colliding_pose(lim)
    kinds = [
        lambda: np.full(24, np.nan),
        lambda: np.full(24, 1e300),
        lambda: rng.normal(0, 1e30, 24),
        lambda: np.r_[np.full(23, 0.1), np.inf],
        lambda: np.ones(3),
        lambda: "not joints",
        lambda: bad,
        lambda: lim.upper,
        lambda: lim.lower,
    ]
    return [kinds[i % len(kinds)]() for i in range(n)]


def test_in_place_editing_sinks_touch_only_their_own_copy(frames, tmp_path, hand, rng):
    """Item 1: a degrees-in-place sink beside a jsonl one; the guard is the real hand's."""
    g = make_guard(hand)
    outs = iter(hostile_outputs(g.limits, rng, 200))
    snap, jsonl = Snapshot(), JsonLinesSink(tmp_path / "c.jsonl")
    sinks = [Degrees(), Sneaky(), snap, jsonl]
    s, _, log = run_loop(
        ArraySource(frames),
        FunctionPredictor(lambda c: next(outs)),
        sinks,
        g,
        max_sink_errors=10**6,
    )
    assert s.ok and "BUG" not in log
    assert s.sinks["degrees"]["sent"] == 0 < s.sinks["degrees"]["errors"]  # read-only: it raises
    got = received(tmp_path / "c.jsonl")
    assert len(got) == len(snap.cmds) == s.commands == len(frames) + 1
    assert_all_safe(got, g)
    assert_all_safe(snap.cmds, g)
    for c, seen, r in zip(snap.cmds, snap.seen, got, strict=True):
        np.testing.assert_array_equal(c.q, seen)  # nobody edited it after the send
        np.testing.assert_array_equal(r.q, seen)
    # no two sinks, nor the loop and a sink, share an array
    for c in snap.cmds[-3:]:
        assert not any(np.shares_memory(c.q, k.q) for k in sinks[1].kept)
        assert not np.shares_memory(c.q, g.last)


class BuggyGuard(SafetyGuard):
    """A guard that lets every third prediction through unchecked."""

    def step(self, q_raw, t):
        v = super().step(q_raw, t)
        self.n = getattr(self, "n", 0) + 1
        if self.n % 3 == 0:
            return Verdict(self.limits.upper + 1.0, "ok")
        return v


def test_re_sends_are_checked_and_never_alias_a_sink(frames, rng):
    """Item 1: the loop's re-send of the last pose after a failed check is itself checked
    and comes from the loop's own copy, not the one a sink edited."""
    lim = limits()
    g = BuggyGuard(lim, BallCollision(colliding_pose(lim)))
    snap = Snapshot()
    s, _, log = run_loop(
        ArraySource(frames),
        ConstantPredictor(lim.project(0.5 * (lim.lower + lim.upper))),
        [Degrees(), snap],
        g,
        max_sink_errors=10**6,
    )
    assert "BUG: unsafe command blocked" in log and s.statuses["hold"] >= len(frames) // 3
    assert_all_safe(snap.cmds, g)


class SlowCollision(BallCollision):
    """A checker whose time varies from call to call (a loaded machine)."""

    def __init__(self, bad, seed=0):
        super().__init__(bad)
        self.rng = np.random.default_rng(seed)

    def min_distance(self, q):
        time.sleep(self.rng.choice([0.0, 0.004]))
        return super().min_distance(q)


def test_speed_holds_on_the_stamps_sent(frames, tmp_path):
    """Item 3: full-speed moves while the guard's own time varies: the speed on the
    stamps a robot receives is the speed the guard limited."""
    lim = limits()
    g = guard(lim, SlowCollision(np.full(lim.dof, 5.0)), smoothing=False)
    k = iter(range(10**6))
    pred = FunctionPredictor(lambda c: lim.upper if next(k) % 2 else lim.lower)
    s, _, _ = run_loop(ArraySource(frames), pred, [JsonLinesSink(tmp_path / "c.jsonl")], g)
    assert s.ok
    got = received(tmp_path / "c.jsonl")
    assert len(got) == len(frames) + 1
    assert_all_safe(got, g)


class Hang:
    """A predictor (or checker, or frame) that hangs once for ``seconds``."""

    def __init__(self, at, seconds):
        self.at, self.seconds, self.calls, self.span = at, seconds, 0, None

    def __call__(self):
        self.calls += 1
        if self.calls == self.at:
            t0 = time.perf_counter()
            time.sleep(self.seconds)
            self.span = (t0, time.perf_counter())


class HangingChecker(BallCollision):
    def __init__(self, bad, hang):
        super().__init__(bad)
        self.hang = hang

    def min_distance(self, q):
        self.hang()
        return super().min_distance(q)


class SlowDepth:
    """A frame whose depth takes ``hang`` to produce (a lazy camera buffer)."""

    def __init__(self, depth, hang):
        self.depth, self.hang = depth, hang

    def __array__(self, dtype=None, copy=None):
        self.hang()
        return self.depth


class HangingSource(ArraySource):
    def __init__(self, frames, hang):
        super().__init__(frames)
        self.hang = hang

    def read(self):
        f = super().read()
        return f if f is None else Frame(SlowDepth(f.depth, self.hang), f.index, f.t)


@pytest.mark.parametrize("stage", ["crop", "inference", "filter"])
def test_a_hung_stage_holds_at_the_loop_rate_and_says_why(frames, stage):
    """Item 4: a 2 s hang with a 0.2 s deadline gives hold commands during the hang."""
    lim = limits()
    pose = lim.project(0.5 * (lim.lower + lim.upper))
    hang = Hang(at=6 if stage != "filter" else 30, seconds=2.0)
    src, pred = ArraySource(frames[:20]), ConstantPredictor(pose)
    checker = BallCollision(colliding_pose(lim))
    if stage == "crop":
        src = HangingSource(frames[:20], hang)
    elif stage == "inference":
        pred = FunctionPredictor(lambda c: (hang(), pose)[1])
    else:
        checker = HangingChecker(colliding_pose(lim), hang)
    snap = Snapshot()
    s, g, log = run_loop(src, pred, [snap], guard(lim, checker), deadlines={stage: 0.2})
    assert s.ok and s.frames == 20 and hang.span is not None
    t0, t1 = hang.span
    what = {"crop": "crop", "inference": "network", "filter": "safety check"}[stage]
    held = [c for c in snap.cmds if t0 + 0.2 <= c.t <= t1 and c.reason.startswith(what + " hung")]
    assert len(held) >= 10, [(c.t - t0, c.reason) for c in snap.cmds]
    assert all(c.status == "hold" for c in held)
    assert f"{what} hung" in log and "result dropped" in log and "resuming" in log
    assert snap.cmds[-1].status != "hold"  # back to tracking after the hang
    assert_all_safe(snap.cmds, g)


def test_a_network_that_never_returns_stops_the_session(frames):
    pose = limits().project(np.full(24, 0.1))
    hang = Hang(at=3, seconds=4.0)
    t = time.perf_counter()
    s, g, log = run_loop(
        ArraySource(frames, loop=True),
        FunctionPredictor(lambda c: (hang(), pose)[1]),
        [snap := Snapshot()],
        duration=8.0,
        deadlines={"inference": 0.1},
        give_up_after=0.5,
    )
    assert time.perf_counter() - t < 4.0  # not the 8 s asked for
    assert not s.ok and s.stop.startswith("network hung for")
    assert "abandoned" in log
    assert_all_safe(snap.cmds, g)


def test_hostile_everything_at_once(frames, tmp_path, hand, rng):
    """Raising, blocking and editing sinks; a network that is NaN, huge, raising or hanging;
    bad frames: every command the jsonl sink and the snapshot got is safe (real hand)."""
    g = make_guard(hand)
    outs = iter(hostile_outputs(g.limits, rng, 10**4))

    def network(crop):
        i = network.i = getattr(network, "i", 0) + 1
        if i % 11 == 0:
            raise RuntimeError("CUDA error")
        if i == 25:
            time.sleep(0.5)
        return next(outs)

    seq = frames.copy()
    seq[5:8] = 0
    blocking, snap = BlockingSink(), Snapshot()
    sinks = [
        Degrees(),
        Sneaky(),
        FailingSink(),
        blocking,
        snap,
        JsonLinesSink(tmp_path / "c.jsonl"),
    ]
    s, _, log = run_loop(
        ArraySource(np.concatenate([seq, seq])),
        FunctionPredictor(network),
        sinks,
        g,
        deadlines={"inference": 0.1},
        sink_block_warn=0.1,
    )
    blocking.release.set()
    assert s.ok and s.frames == 2 * len(frames)
    assert {"network hung", "network failed", "hand lost"} <= set(s.holds), s.holds
    assert "BUG" not in log
    got = received(tmp_path / "c.jsonl")
    assert len(got) == s.commands
    assert_all_safe(got, g)
    assert_all_safe(snap.cmds, g)


def test_an_unreadable_png_is_a_bad_frame_not_the_end(frames, tmp_path):
    """Item 5: one corrupt file in a file: folder holds for that frame and goes on."""
    for i, f in enumerate(frames[:8]):
        cv2.imwrite(str(tmp_path / f"image_D{i:08d}.png"), f)
    (tmp_path / "image_D00000003.png").write_bytes(b"\x89PNG not really")
    snap = Snapshot()
    lim = limits()
    s, g, log = run_loop(
        file_source(tmp_path), ConstantPredictor(lim.project(np.full(24, 0.1))), [snap]
    )
    assert s.ok and s.stop == "end of source" and s.frames == 8
    bad = [c for c in snap.cmds if c.frame == 3]
    assert bad[0].status == "hold" and "image_D00000003.png: not a readable image" in bad[0].reason
    assert snap.cmds[-1].status != "hold" and "bad frame" in log
    assert_all_safe(snap.cmds, g)


def playable_frames(folder: Path) -> int:
    """Frames decoded from the preview video in ``folder`` (H.264 .mp4 or VP9 .webm)."""
    (path,) = folder.glob("preview.*")
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def test_a_failing_source_stops_cleanly_with_a_playable_video(frames, tmp_path, hand):
    class Unplugged(ArraySource):
        def read(self):
            if self.i == 12:
                raise OSError("USB camera unplugged")
            return super().read()

    video = PreviewSink(tmp_path, mode="video", size=64, render=skeleton_renderer(hand, 64))
    video.queue = 1 << 10  # keep every frame: the count below is exact
    s, _, _ = run_loop(Unplugged(frames), ConstantPredictor(np.zeros(24)), [video])
    assert not s.ok and "unplugged" in s.stop
    assert playable_frames(tmp_path) == s.sinks[video.name]["sent"] == 13


def test_sigterm_stops_the_cli_like_ctrl_c(frames, tmp_path):
    """Item 5: the summary is printed and written, the video plays, exit code 0."""
    save_frames(tmp_path / "f.npz", np.concatenate([frames] * 8))
    out = tmp_path / "cmds.jsonl"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    cmd = [sys.executable, "-m", "shadowmap", "teleop", "--source", f"file:{tmp_path / 'f.npz'}"]
    cmd += ["--fps", "30", "--model", "home", "--no-display", "--sink", f"jsonl:{out}"]
    cmd += ["--sink", f"video:{tmp_path / 'v'}", "--summary", str(tmp_path / "s.json")]
    p = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and p.poll() is None:
            if out.exists() and len(out.read_text().splitlines()) > 30:
                break
            time.sleep(0.1)
        assert p.poll() is None, p.stderr.read()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == 0, err
    assert "stopped: terminated (SIGTERM)" in err
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["stop"] == "terminated (SIGTERM)" and summary["frames"] > 10
    assert playable_frames(tmp_path / "v") > 5


def test_the_sigterm_handler_is_put_back(frames):
    before = signal.getsignal(signal.SIGTERM)
    run_loop(ArraySource(frames[:3]), ConstantPredictor(np.zeros(24)), [ListSink()])
    assert signal.getsignal(signal.SIGTERM) is before
