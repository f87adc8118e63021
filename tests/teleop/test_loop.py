"""The loop under faults: lost hand, bad frames, stalled source, failing or blocking sinks."""

import io
import time

import numpy as np

from shadowmap.teleop import (
    ArraySource,
    ConstantPredictor,
    Frame,
    FunctionPredictor,
    LoopOptions,
    Source,
    TeleopLoop,
)
from shadowmap.vision import BIGHAND_INTRINSICS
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


def make_loop(source, predictor, sinks, **opt):
    lim = limits()
    g = guard(lim, BallCollision(colliding_pose(lim)))
    log = io.StringIO()
    options = LoopOptions(display=False, **opt)
    return TeleopLoop(source, predictor, g, sinks, options, log=log), g, log


def mid_pose():
    lim = limits()
    return lim.project(0.5 * (lim.lower + lim.upper))


def test_every_frame_gives_a_safe_command(frames):
    sink = ListSink()
    loop, g, _ = make_loop(ArraySource(frames), ConstantPredictor(mid_pose()), [sink])
    s = loop.run()
    assert s.ok and s.stop == "end of source" and s.frames == len(frames)
    assert len(sink.cmds) == s.commands == len(frames) + 1  # the home pose first
    assert sink.cmds[0].status == "hold" and sink.cmds[1].status in ("ok", "clamped")
    assert [c.frame for c in sink.cmds[1:]] == list(range(len(frames)))
    assert_all_safe(sink.cmds, g)
    for k in ("crop", "inference", "filter", "send", "capture"):
        assert s.stages[k]["n"] > 0 and s.stages[k]["p99"] >= s.stages[k]["p50"] > 0
    assert s.latency["n"] == len(sink.cmds) - 1
    # the network saw real crops of the blob: normalised, not all background
    assert sink.cmds[1].crop.shape == (100, 100) and sink.cmds[1].crop.min() < 0.5


def test_adversarial_network_through_the_whole_loop(frames, rng):
    lim = limits()
    bad = colliding_pose(lim)
    outs = [
        np.full(24, np.nan),
        rng.normal(0, 1e9, 24),
        bad,
        rng.uniform(-5, 5, 24),
        np.ones(3),
        bad,
    ]
    seq = [bad] * 30 + outs * 10
    sink = ListSink()
    it = iter(seq * 2)
    loop, g, _ = make_loop(
        ArraySource(np.concatenate([frames] * 3)), FunctionPredictor(lambda crop: next(it)), [sink]
    )
    s = loop.run()
    assert s.ok
    assert_all_safe(sink.cmds, g)
    assert s.statuses["hold"] > 10


def test_lost_hand_and_empty_frames_hold_then_resume(frames):
    seq = frames.copy()
    seq[10:20] = 0  # hand gone: empty frames
    sink = ListSink()
    pose = mid_pose()
    loop, g, log = make_loop(ArraySource(seq), ConstantPredictor(pose), [sink])
    s = loop.run()
    assert s.ok
    by_frame = {c.frame: c for c in sink.cmds}
    assert all(
        by_frame[i].status == "hold" and "hand lost" in by_frame[i].reason for i in range(10, 20)
    )
    np.testing.assert_array_equal(by_frame[10].q, by_frame[19].q)  # held still
    assert by_frame[20].status != "hold"
    assert "hand lost" in log.getvalue() and "resuming" in log.getvalue()
    assert_all_safe(sink.cmds, g)


class OddSource(Source):
    """Frames of the wrong shape and dtype, non-arrays and non-frames between good ones."""

    def __init__(self, good):
        self.items = [
            Frame(good[0], 0),
            Frame(np.zeros((10, 10), np.uint16), 1),
            Frame(good[1].astype(np.uint8), 2),
            Frame(good[2] > 0, 3),
            Frame(np.full((480, 640), np.nan, np.float32), 4),
            Frame(good[3].astype(np.float32), 5),
            Frame(None, 6),
            Frame(good[4][None], 7),
            "not a frame",
            Frame(good[5], 8),
        ]
        self.intrinsics = BIGHAND_INTRINSICS

    def read(self):
        return self.items.pop(0) if self.items else None


def test_bad_frames_are_reported_not_fatal(frames):
    sink = ListSink()
    loop, g, log = make_loop(OddSource(frames), ConstantPredictor(mid_pose()), [sink])
    s = loop.run()
    assert s.ok and s.frames == 9
    st = {c.frame: (c.status, c.reason) for c in sink.cmds}
    for i in (1, 2, 3, 6, 7):
        assert st[i][0] == "hold" and "bad frame" in st[i][1], st[i]
    assert "hand lost" in st[4][1]  # all-NaN: nothing to find
    assert st[5][0] != "hold" and st[8][0] != "hold"  # float mm frames work
    assert "not a Frame" in log.getvalue()
    assert_all_safe(sink.cmds, g)


class StallingSource(ArraySource):
    def __init__(self, frames, stall_at, stall_s):
        super().__init__(frames)
        self.stall_at, self.stall_s = stall_at, stall_s

    def read(self):
        if self.i == self.stall_at:
            time.sleep(self.stall_s)
        return super().read()


def test_stalled_source_holds_and_resumes(frames):
    sink = ListSink()
    loop, g, log = make_loop(
        StallingSource(frames[:12], 5, 0.5),
        ConstantPredictor(mid_pose()),
        [sink],
        stall_timeout=0.1,
    )
    s = loop.run()
    assert s.ok and s.frames == 12
    stalls = [c for c in sink.cmds if c.frame == -1 and "stalled" in c.reason]
    assert len(stalls) >= 3
    assert "source stalled" in log.getvalue() and "resuming" in log.getvalue()
    assert_all_safe(sink.cmds, g)


def test_dead_source_stops_cleanly(frames):
    loop, _, log = make_loop(
        StallingSource(frames[:4], 2, 30.0),
        ConstantPredictor(mid_pose()),
        [ListSink()],
        stall_timeout=0.05,
        give_up_after=0.4,
    )
    t = time.perf_counter()
    s = loop.run()
    assert time.perf_counter() - t < 5
    assert not s.ok and "stalled" in s.stop


class RaisingSource(ArraySource):
    def read(self):
        if self.i == 3:
            raise OSError("USB camera unplugged")
        return super().read()


def test_failing_source_stops_with_its_message(frames):
    loop, _, _ = make_loop(RaisingSource(frames), ConstantPredictor(mid_pose()), [ListSink()])
    s = loop.run()
    assert not s.ok and "USB camera unplugged" in s.stop and s.frames == 3


def test_failing_sink_does_not_stop_the_others(frames):
    good, bad = ListSink(), FailingSink()
    loop, g, log = make_loop(
        ArraySource(frames), ConstantPredictor(mid_pose()), [bad, good], max_sink_errors=5
    )
    s = loop.run()
    assert s.ok and len(good.cmds) == len(frames) + 1
    assert s.sinks["failing"]["failed"] and "unreachable" in s.sinks["failing"]["last_error"]
    assert "sink failing failed" in log.getvalue()


def test_only_failing_sinks_stop_the_session(frames):
    loop, _, _ = make_loop(
        ArraySource(frames, loop=True),
        ConstantPredictor(mid_pose()),
        [FailingSink()],
        max_sink_errors=5,
    )
    s = loop.run(duration=10)
    assert not s.ok and s.stop == "every sink failed"


def test_blocking_sink_does_not_stall_the_loop(frames):
    good, blocking = ListSink(), BlockingSink()
    loop, g, log = make_loop(
        ArraySource(frames, fps=100),
        ConstantPredictor(mid_pose()),
        [blocking, good],
        sink_block_warn=0.1,
        live=False,
    )
    t = time.perf_counter()
    s = loop.run()
    blocking.release.set()
    assert time.perf_counter() - t < 3.0  # 40 frames at 100 fps, not 40 blocked sends
    assert s.ok and len(good.cmds) == len(frames) + 1
    assert s.sinks["blocking"]["dropped"] > 0
    assert "sink blocking blocked" in log.getvalue()
    assert_all_safe(good.cmds, g)


def test_failing_network_holds_then_stops(frames):
    def boom(crop):
        raise RuntimeError("CUDA out of memory")

    sink = ListSink()
    loop, _, log = make_loop(
        ArraySource(frames, loop=True), FunctionPredictor(boom), [sink], max_predictor_errors=20
    )
    s = loop.run(duration=10)
    assert not s.ok and "network failed" in s.stop
    assert all(c.status == "hold" for c in sink.cmds) and "CUDA out of memory" in log.getvalue()


def test_live_source_drops_old_frames_when_behind(frames):
    slow = FunctionPredictor(lambda c: (time.sleep(0.03), mid_pose())[1])
    loop, _, _ = make_loop(ArraySource(frames, fps=200), slow, [ListSink()], live=True)
    s = loop.run()
    assert s.ok and s.frames < len(frames)  # frames were dropped, not queued up
    assert loop.capture.dropped > 0


def test_tracking_window_finds_the_same_hand_as_a_full_search(frames):
    crops = {}
    for scale in (0.0, 1.5):
        sink = ListSink()
        loop, _, _ = make_loop(
            ArraySource(frames), ConstantPredictor(mid_pose()), [sink], track_scale=scale
        )
        loop.run()
        crops[scale] = np.stack([c.crop for c in sink.cmds[1:]])
    # same centre up to the mean of a window: depth crops agree almost everywhere
    assert np.mean(np.abs(crops[0.0] - crops[1.5]) < 1e-3) > 0.97


def test_live_rate_display_and_preview_in_the_loop(frames, tmp_path, hand):
    from shadowmap.teleop.preview import PreviewSink

    preview = PreviewSink(tmp_path, hand, size=64)
    lim = limits()
    g = guard(lim, BallCollision(colliding_pose(lim)))
    log = io.StringIO()
    opts = LoopOptions(display=True, display_period=0.01)
    src = ArraySource(frames[:20], fps=100)
    s = TeleopLoop(src, ConstantPredictor(mid_pose()), g, [preview], opts, log=log).run()
    assert s.ok and "fps |" in log.getvalue() and "crop" in log.getvalue()
    assert len(list(tmp_path.glob("preview_*.png"))) == s.sinks[preview.name]["sent"] > 0


def test_memory_stays_flat_over_a_long_run(frames):
    """The loop keeps fixed-size statistics: memory that shadowmap's teleop code holds after
    300 and after 1500 frames agrees. (Only its own allocations count: threads that earlier
    tests left hanging on purpose may allocate meanwhile.)"""
    import tracemalloc

    sizes = {}
    ours = [tracemalloc.Filter(True, "*shadowmap/teleop/*")]

    class Probe(ListSink):
        queue = 1

        def send(self, cmd):
            if cmd.seq in (300, 1500):
                snap = tracemalloc.take_snapshot().filter_traces(ours)
                sizes[cmd.seq] = sum(t.size for t in snap.traces)

    tracemalloc.start()
    try:
        src = ArraySource(frames, loop=True)
        loop, _, _ = make_loop(src, ConstantPredictor(mid_pose()), [Probe()], live=False)
        loop.run(max_frames=1600)
    finally:
        tracemalloc.stop()
    assert set(sizes) == {300, 1500}
    # 1 kB kept per frame would exceed this; one kept crop per frame would be 48 MB
    assert sizes[300] > 0 and sizes[1500] - sizes[300] < 1024 * 1024, sizes


class CentreProbe:
    """A model that reads the crop's centre: records what the loop gives it."""

    name, takes_center = "centre-probe", True

    def __init__(self):
        self.centers = []

    def predict(self, crop, center=None):
        self.centers.append(np.array(center, dtype=float))
        return mid_pose()


def test_a_model_that_reads_the_crop_centre_gets_it_in_mm(frames):
    probe = CentreProbe()
    loop, _, _ = make_loop(ArraySource(frames), probe, [ListSink()])
    assert loop.run().ok
    c = np.array(probe.centers)
    assert c.shape == (len(frames), 3) and np.isfinite(c).all()
    # camera-frame mm: it projects onto the blob, and its depth is the blob's there
    for f, (u, v, z) in zip(frames, BIGHAND_INTRINSICS.project(c), strict=True):
        d = f[int(round(v)), int(round(u))]
        assert 0 < d and abs(float(d) - z) < 60.0
