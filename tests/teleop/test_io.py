"""Sources, sinks, the preview, predictors, record and replay, the CLI."""

import io
import json
import socket
import sys

import cv2
import numpy as np
import pytest
import torch

import shadowmap
from shadowmap.teleop import (
    ArraySource,
    Command,
    ConstantPredictor,
    JsonLinesSink,
    LoopOptions,
    OnnxPredictor,
    Recorder,
    TeleopLoop,
    TorchPredictor,
    UdpSink,
    file_source,
    load_predictor,
    load_session,
    open_sink,
    open_source,
    save_frames,
)
from shadowmap.teleop.preview import PreviewSink, skeleton_renderer
from tests.support.teleop import (
    BallCollision,
    ListSink,
    assert_all_safe,
    blob_sequence,
    colliding_pose,
    guard,
    limits,
)


def cmd(q=None, seq=3):
    q = np.linspace(0, 0.3, 24) if q is None else q
    return Command(
        seq,
        1.0,
        1700000000.25,
        q,
        shadowmap.JOINT_NAMES,
        "ok",
        crop=np.zeros((100, 100), np.float32),
    )


def test_file_sources_png_folder_npy_npz(tmp_path):
    frames = blob_sequence(3)
    for i, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"image_D{i:08d}.png"), f)
    src = file_source(tmp_path)
    got = [src.read() for _ in range(4)]
    assert got[3] is None
    assert all(g.depth.dtype == np.uint16 for g in got[:3])
    np.testing.assert_array_equal(got[1].depth, frames[1])
    np.save(tmp_path / "d.npy", frames)
    assert open_source(f"file:{tmp_path / 'd.npy'}").read().depth.shape == (480, 640)
    joints = np.zeros((3, 24))
    save_frames(tmp_path / "d.npz", frames, joints=joints)
    f = open_source(f"file:{tmp_path / 'd.npz'}").read()
    assert f.joints.shape == (24,)


def test_bad_source_specs_say_what_is_wrong(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        open_source(f"file:{tmp_path / 'nope.npy'}")
    with pytest.raises(FileNotFoundError, match="no .png"):
        open_source(f"file:{tmp_path}")
    with pytest.raises(ValueError, match="unknown source"):
        open_source("kinect")
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(ValueError, match="neither"):
        open_source(f"file:{tmp_path / 'x.txt'}")
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # not installed
    with pytest.raises(RuntimeError, match="pyrealsense2"):
        open_source("realsense")


def test_jsonl_and_udp_sinks():
    buf = io.StringIO()
    JsonLinesSink(buf).send(cmd())
    rec = json.loads(buf.getvalue())
    assert (
        rec["name"] == list(shadowmap.JOINT_NAMES)
        and len(rec["position"]) == 24
        and rec["seq"] == 3
    )
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    sink = open_sink(f"udp:127.0.0.1:{rx.getsockname()[1]}")
    sink.send(cmd())
    msg = json.loads(rx.recv(65536))["joint_state"]  # the schema: tests/test_teleop_ros.py
    assert msg["name"][2] == "rh_FFJ4" and msg["position"][-1] == pytest.approx(0.3)
    assert msg["header"]["stamp"] == {"sec": 1700000000, "nanosec": 250000000}
    sink.close()
    rx.close()
    UdpSink("127.0.0.1", 9).send(cmd())  # nobody listening: not an error for UDP
    with pytest.raises(ValueError, match="port"):
        open_sink("udp:127.0.0.1:99999")


def test_preview_png_and_video(tmp_path, hand):
    render = skeleton_renderer(hand, 120)
    img = render(np.zeros(24))
    assert img.shape == (120, 120, 3) and img.any()
    bent = np.zeros(24)
    bent[shadowmap.JOINT_NAMES.index("FFJ3")] = 1.4
    assert (render(bent) != img).any()  # the drawing follows the command
    p = PreviewSink(tmp_path / "png", hand, size=120)
    p.send(cmd())
    out = cv2.imread(str(tmp_path / "png" / "preview_000003.png"))
    assert out.shape == (120, 240, 3)  # the video: tests/test_teleop_files.py


class Tiny(torch.nn.Module):
    """(N, 1, 100, 100) -> (N, 24): a stand-in policy with real weights."""

    def __init__(self):
        super().__init__()
        self.conv = torch.nn.Conv2d(1, 4, 5, stride=4)
        self.fc = torch.nn.Linear(4 * 24 * 24, 24)

    def forward(self, x):
        return torch.sigmoid(self.fc(torch.relu(self.conv(x)).flatten(1)))


def test_torch_and_onnx_predictors_agree_and_the_faster_is_picked(tmp_path):
    torch.manual_seed(0)
    m = Tiny().eval()
    x = torch.zeros(2, 1, 100, 100)
    torch.onnx.export(
        m,
        (x,),
        str(tmp_path / "policy.onnx"),
        input_names=["crop"],
        output_names=["joints"],
        dynamic_axes={"crop": {0: "b"}},
        dynamo=False,
    )
    torch.jit.trace(m, (x,)).save(str(tmp_path / "policy.pt"))
    crop = np.random.default_rng(0).uniform(-1, 1, (100, 100)).astype(np.float32)
    a = TorchPredictor(m).predict(crop)
    b = OnnxPredictor(tmp_path / "policy.onnx").predict(crop)
    assert a.shape == b.shape == (24,) and a.dtype == np.float64
    np.testing.assert_allclose(a, b, atol=1e-5)
    p, times = load_predictor(tmp_path)
    assert set(times) == {"onnx", "onnx-1thread", "torchscript"}
    assert p.name == min(times, key=times.get)
    np.testing.assert_allclose(p.predict(crop), a, atol=1e-5)
    with pytest.raises(FileNotFoundError):
        load_predictor(tmp_path / "missing.onnx")


def test_record_and_replay(tmp_path):
    lim = limits()
    frames = blob_sequence(15)
    rng = np.random.default_rng(3)
    outs = iter(
        [
            lim.project(rng.uniform(lim.lower, lim.upper)) if i % 5 else np.full(24, np.nan)
            for i in range(15)
        ]
    )
    from shadowmap.teleop import FunctionPredictor

    intr = shadowmap.vision.BIGHAND_INTRINSICS
    meta = {
        "intrinsics": {k: getattr(intr, k) for k in ("fx", "fy", "cx", "cy", "width", "height")}
    }
    rec = Recorder(tmp_path / "s", meta, 100, (480, 640))
    sink = ListSink()
    g = guard(lim, BallCollision(colliding_pose(lim)))
    TeleopLoop(
        ArraySource(frames),
        FunctionPredictor(lambda c: next(outs)),
        g,
        [sink],
        LoopOptions(display=False),
        rec,
        log=io.StringIO(),
    ).run()
    s = load_session(tmp_path / "s")
    assert (
        len(s.records) == 16
        and s.q.shape == (16, 24)
        and len(s.crops) == 15
        and len(s.frames) == 15
    )
    np.testing.assert_array_equal(s.frames[4], frames[4])
    np.testing.assert_allclose(s.q, np.array([c.q for c in sink.cmds]))
    assert np.isnan(s.raw(1)).all() and s.records[1]["status"] == "hold"
    assert set(s.records[2]["times"]) >= {"crop", "inference", "filter", "dispatch"}
    # offline: the same raw outputs at the same times through a fresh guard give the same commands
    g2 = guard(lim, BallCollision(colliding_pose(lim)))
    g2.reset(s.t[0])
    replayed = [g2.step(s.raw(i), s.t[i]).q for i in range(1, 16)]
    np.testing.assert_allclose(np.array(replayed), s.q[1:], atol=1e-12)
    # the recorded frames run again through the loop
    sink2 = ListSink()
    TeleopLoop(
        s.source(),
        ConstantPredictor(lim.project(np.full(24, 0.2))),
        g2,
        [sink2],
        LoopOptions(display=False),
        log=io.StringIO(),
    ).run()
    assert len(sink2.cmds) == 16
    assert_all_safe(sink2.cmds, g2)


def test_cli_dry_run(tmp_path, hand):
    from shadowmap.cli import main

    save_frames(tmp_path / "f.npz", blob_sequence(10))
    out = tmp_path / "cmds.jsonl"
    rc = main(
        [
            "teleop",
            "--source",
            f"file:{tmp_path / 'f.npz'}",
            "--model",
            "home",
            "--sink",
            f"jsonl:{out}",
            "--no-display",
            "--summary",
            str(tmp_path / "s.json"),
            "--record",
            str(tmp_path / "rec"),
        ]
    )
    assert rc == 0
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(lines) == 11
    assert json.loads((tmp_path / "s.json").read_text())["frames"] == 10
    assert len(load_session(tmp_path / "rec").records) == 11


def test_a_killed_session_loads_up_to_its_last_whole_record(tmp_path):
    intr = shadowmap.vision.BIGHAND_INTRINSICS
    meta = {
        "intrinsics": {k: getattr(intr, k) for k in ("fx", "fy", "cx", "cy", "width", "height")}
    }
    rec = Recorder(tmp_path / "s", meta, 100)
    for i in range(3):
        rec.command(cmd(seq=i), np.zeros(24), {"crop": 0.001})
    rec.close()
    with open(tmp_path / "s" / "commands.jsonl", "a") as f:
        f.write('{"seq": 3, "stamp": 17')  # killed mid-write
    s = load_session(tmp_path / "s")
    assert len(s.records) == 3 and len(s.crops) == 3 and s.frames is None
    with pytest.raises(ValueError, match="without frames"):
        s.source()
    with pytest.raises(FileNotFoundError, match="not a recorded"):
        load_session(tmp_path)


def test_joint_errors_against_truth():
    from shadowmap.teleop import JointErrors

    e = JointErrors(("a", "b", "c"), 0.2, active=[0, 1])
    e.add(np.array([0.0, 0.1, 5.0]), np.zeros(3))  # c is not active: ignored
    e.add(np.array([0.3, 0.1, 0.0]), np.zeros(3))
    d = e.to_dict()
    assert d["frames"] == 2 and d["fraction_max_under_threshold"] == 0.5
    assert d["per_joint_rad"] == pytest.approx({"a": 0.15, "b": 0.1})
    assert d["mean_abs_rad"] == pytest.approx(0.125)


def test_preview_with_the_depth_renderer(hand):
    from shadowmap.teleop.preview import depth_renderer

    render = depth_renderer(hand, 96)
    assert render is not None, "the renderer must be available"
    open_img = render(np.zeros(24))
    fist = np.zeros(24)
    for n in ("FFJ3", "MFJ3", "RFJ3", "LFJ3"):
        fist[shadowmap.JOINT_NAMES.index(n)] = 1.4
    assert open_img.shape == (96, 96, 3) and open_img.any()
    assert (render(fist) != open_img).mean() > 0.02  # the fingers visibly moved


def test_load_predictor_from_a_training_run(tmp_path, hand):
    import shadowmap.learning as learning
    from shadowmap.learning.config import ModelConfig
    from shadowmap.learning.fake import shadow_space
    from shadowmap.learning.models import branch_config
    from shadowmap.learning.runs import build_model

    space = shadow_space(hand)
    model = build_model("hard-late", ModelConfig(upright=False), space)  # as its old config says
    torch.save(
        {
            "epoch": 0,
            "config": {"variant": "hard-late", "model": "light"},
            "joint_space": space.to_dict(),
            "branch": branch_config("light").to_dict(),
            "model": model.state_dict(),
            "metrics": {},
        },
        tmp_path / "best.pt",
    )
    p, times = load_predictor(tmp_path)
    assert {"torch", "onnx", "onnx-1thread"} == set(times), learning.__name__
    crop = np.random.default_rng(1).uniform(-1, 1, (100, 100)).astype(np.float32)
    q = p.predict(crop)
    ref = TorchPredictor(model.policy("human")).predict(crop)
    np.testing.assert_allclose(q, ref, atol=1e-4)
    assert np.all(q >= hand.lower - 1e-6) and np.all(q <= hand.upper + 1e-6)


def test_synthetic_source_through_the_loop():
    from shadowmap.teleop import SyntheticSource

    src = SyntheticSource(seed=0, clip_s=0.5, rate_hz=30.0, fps=1000.0, clips=2)
    lim = limits()
    g = guard(lim, BallCollision(colliding_pose(lim)))
    sink = ListSink()
    pose = lim.project(np.full(24, 0.2))
    loop = TeleopLoop(
        src,
        ConstantPredictor(pose),
        g,
        [sink],
        LoopOptions(display=False, live=False),
        log=io.StringIO(),
    )
    s = loop.run()
    assert s.ok and s.frames == 30 and s.stop == "end of source"
    assert s.statuses["hold"] <= 2  # the hand is found in (nearly) every frame
    assert_all_safe(sink.cmds, g)


@pytest.mark.parametrize(
    "bad",
    [["--frames", "0"], ["--frames", "-3"], ["--duration", "-1"], ["--duration", "nan"]]
    + [["--vmax", "0"], ["--vmax", "inf"]],
)
def test_cli_rejects_bad_counts_and_durations(bad, tmp_path, capsys):
    """No frame is processed: a usage error, exit code 2."""
    from shadowmap.cli import main

    out = tmp_path / "c.jsonl"
    with pytest.raises(SystemExit) as e:
        main(["teleop", "--model", "home", "--sink", f"jsonl:{out}", *bad])
    assert e.value.code == 2 and not out.exists()
    assert "must be positive" in capsys.readouterr().err


def test_cli_vmax_defaults_to_the_urdf_and_refuses_more(tmp_path, capsys):
    from shadowmap.cli import main

    save_frames(tmp_path / "f.npz", blob_sequence(3))
    args = ["teleop", "--source", f"file:{tmp_path / 'f.npz'}", "--model", "home", "--no-display"]
    args += ["--sink", f"jsonl:{tmp_path / 'c.jsonl'}"]
    assert main([*args, "--vmax", "1e300"]) == 2
    assert "above the hand model's" in capsys.readouterr().err
    assert main([*args, "--record", str(tmp_path / "r")]) == 0
    assert load_session(tmp_path / "r").meta["vmax"] == [2.0] * 24
    assert main([*args, "--vmax", "1.5", "--record", str(tmp_path / "r")]) == 0
    assert load_session(tmp_path / "r").meta["vmax"] == [1.5] * 24


def test_loop_run_rejects_bad_limits():
    lim = limits()
    loop = TeleopLoop(
        ArraySource(blob_sequence(2)),
        ConstantPredictor(np.zeros(24)),
        guard(lim, BallCollision(colliding_pose(lim))),
        [ListSink()],
        LoopOptions(display=False),
        log=io.StringIO(),
    )
    for kw in ({"max_frames": 0}, {"max_frames": -1}, {"duration": -1.0}, {"duration": 0.0}):
        with pytest.raises(ValueError, match="max_frames|duration"):
            loop.run(**kw)


def test_a_rolled_predictor_averages_the_models_joints_over_the_rolled_copies():
    from shadowmap.spec import BUNDLED_MODEL
    from shadowmap.teleop import RollAveraged
    from shadowmap.vision import rolled_copies

    crop = np.random.default_rng(2).uniform(-1, 1, (100, 100)).astype(np.float32)
    center = np.array([60.0, -40.0, 550.0])
    plain = OnnxPredictor(BUNDLED_MODEL, threads=1)
    p, times = load_predictor(BUNDLED_MODEL, "onnx", rolls=[0.0, 3.0, -3.0])
    assert isinstance(p, RollAveraged) and "rolls 0,3,-3" in p.name and p.takes_center
    crops, centers = rolled_copies(crop, center, [0.0, 3.0, -3.0])
    each = np.array([plain.predict(c, cc) for c, cc in zip(crops, centers, strict=True)])
    got = p.predict(crop, center)
    assert got.shape == (24,) and np.all(np.isfinite(got))
    np.testing.assert_allclose(got, each.mean(0), atol=1e-5)
    assert np.abs(each[1] - each[0]).max() > 0  # the copies do differ
    np.testing.assert_allclose(RollAveraged(plain, [0]).predict(crop, center),
                               plain.predict(crop, center), atol=1e-6)  # fmt: skip
    with pytest.raises(ValueError, match="reads the crop's centre"):
        p.predict(crop)
    with pytest.raises(ValueError, match="finite angles"):
        RollAveraged(plain, [])
    blind = ConstantPredictor(np.zeros(24))
    with pytest.raises(ValueError, match="rolls need a model that reads the crop's centre"):
        RollAveraged(blind, [0, 3])


def test_teleop_takes_rolls_and_refuses_bad_ones(tmp_path, capsys):
    from shadowmap.cli import main

    out = tmp_path / "c.jsonl"
    rc = main(["teleop", "--source", "synthetic:3", "--frames", "3", "--no-display",
               "--rolls", "0,3,-3", "--backend", "onnx", "--sink", f"jsonl:{out}"])  # fmt: skip
    assert rc == 0 and "rolls 0,3,-3" in capsys.readouterr().err
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert rows and all(len(r["position"]) == 24 for r in rows)
    with pytest.raises(SystemExit) as e:
        main(["teleop", "--rolls", "three", "--frames", "1"])
    assert e.value.code == 2 and "comma-separated angles" in capsys.readouterr().err
