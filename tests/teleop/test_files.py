"""Files others can open: the preview video (H.264 / VP9) and the zarr session recording."""

import io
import json

import cv2
import numpy as np
import pytest

import shadowmap
from shadowmap.teleop import (
    ArraySource,
    Command,
    ConstantPredictor,
    LoopOptions,
    Recorder,
    TeleopLoop,
    load_session,
)
from shadowmap.teleop.preview import PreviewSink, open_video
from tests.support.teleop import (
    BallCollision,
    ListSink,
    blob_sequence,
    colliding_pose,
    guard,
    limits,
)


def cmd(seq, level):
    q = np.full(24, level)
    return Command(
        seq, seq / 30, 1.7e9, q, shadowmap.JOINT_NAMES, "ok", crop=np.zeros((100, 100), np.float32)
    )


def grey(q):
    """A render whose brightness is the command: frames are told apart after decoding."""
    return np.full((64, 64, 3), int(q[0] * 200), np.uint8)


def write_video(out, backends, n=12, size=64):
    sink = PreviewSink(out, mode="video", size=size, render=grey, backends=backends)
    for i in range(n):
        sink.send(cmd(i, i / n))
    sink.close()
    return sink


def decoded(path):
    """(codec fourcc, frames) as OpenCV's own ffmpeg decodes the file."""
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), f"cannot open {path}"
    fourcc = (int(cap.get(cv2.CAP_PROP_FOURCC)) & 0xFFFFFFFF).to_bytes(4, "little").decode()
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    return fourcc, frames


def test_h264_preview_is_playable_h264(tmp_path):
    av = pytest.importorskip("av", reason="PyAV (requirements.txt) is not installed")
    sink = write_video(tmp_path, ("pyav-h264",))
    path = tmp_path / "preview.mp4"
    assert sink.name == f"video:{path} (h264)"
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        assert c.format.name.startswith("mov,mp4")
        assert s.codec_context.name == "h264" and s.codec_context.pix_fmt == "yuv420p"
        frames = [f.to_ndarray(format="bgr24") for f in c.decode(s)]
    assert len(frames) == 12 and frames[0].shape == (64, 128, 3)
    right = [f[:, 64:].mean() for f in frames]  # the rendered half: brighter frame by frame
    assert np.all(np.diff(right) > 0) and abs(right[6] - 100) < 8
    data = path.read_bytes()
    assert data.find(b"moov") < data.find(b"mdat")  # faststart: plays while loading
    fourcc, cv_frames = decoded(path)
    assert fourcc in ("avc1", "h264") and len(cv_frames) == 12


def test_without_pyav_the_preview_is_vp9_webm(tmp_path):
    sink = write_video(tmp_path, ("opencv-h264", "opencv-vp9"))
    assert sink.name.startswith("video:") and sink.name.endswith(")")
    path = tmp_path / ("preview.mp4" if sink.name.endswith("(h264)") else "preview.webm")
    fourcc, frames = decoded(path)
    assert fourcc.lower() in ("vp90", "vp09", "avc1", "h264")
    assert len(frames) == 12 and frames[0].shape == (64, 128, 3)
    assert not (tmp_path / "preview.mp4").exists() or sink.name.endswith("(h264)")
    right = [f[:, 64:].mean() for f in frames]
    assert np.all(np.diff(right) > 0)


def test_odd_sizes_are_padded_even_and_no_encoder_is_an_error(tmp_path):
    sink = write_video(tmp_path / "odd", ("opencv-vp9",), n=3, size=33)
    _, frames = decoded(tmp_path / "odd" / "preview.webm")
    assert sink.frame_size == (66, 34) and frames[0].shape == (34, 66, 3)
    with pytest.raises(OSError, match="no browser-playable"):
        open_video(tmp_path, 30.0, (64, 64), backends=())
    with pytest.raises(ValueError, match="unknown video backend"):
        open_video(tmp_path, 30.0, (64, 64), backends=("mp4v",))


def test_the_recording_is_plain_compressed_zarr(tmp_path):
    zarr = pytest.importorskip("zarr")
    lim = limits()
    frames = blob_sequence(21)
    intr = shadowmap.vision.BIGHAND_INTRINSICS
    meta = {
        "intrinsics": {k: getattr(intr, k) for k in ("fx", "fy", "cx", "cy", "width", "height")}
    }
    rec = Recorder(tmp_path / "s", meta, 100, (480, 640), chunk=8)
    g = guard(lim, BallCollision(colliding_pose(lim)))
    sink = ListSink()
    TeleopLoop(
        ArraySource(frames),
        ConstantPredictor(lim.project(np.full(24, 0.2))),
        g,
        [sink],
        LoopOptions(display=False),
        rec,
        log=io.StringIO(),
    ).run()
    # plain zarr, no shadowmap: the documented layout (docs/teleop.md)
    root = zarr.open_group(tmp_path / "s" / "arrays.zarr", mode="r")
    assert root.attrs["schema"] == "shadowmap.teleop.session" and root.attrs["version"] == 2
    f, c = root["frames"], root["crops"]
    assert f.shape == (21, 480, 640) and f.dtype == np.uint16 and f.chunks == (8, 480, 640)
    assert c.shape == (21, 100, 100) and c.dtype == np.float16
    np.testing.assert_array_equal(f[:], frames)
    assert f.compressors and "blosc" in type(f.compressors[0]).__name__.lower()
    stored = sum(p.stat().st_size for p in (tmp_path / "s" / "arrays.zarr").rglob("*"))
    assert stored < frames.nbytes / 4  # compressed (raw: 12.9 MB)
    lines = [json.loads(x) for x in (tmp_path / "s" / "commands.jsonl").read_text().splitlines()]
    assert [r["frame_index"] for r in lines[1:]] == list(range(21))
    assert json.loads((tmp_path / "s" / "meta.json").read_text())["format"] == 2
    # and through shadowmap
    s = load_session(tmp_path / "s")
    assert len(s.frames) == 21 and len(s.crops) == 21 and s.crops.shape == (21, 100, 100)
    np.testing.assert_array_equal(s.frames[5], frames[5])
    np.testing.assert_array_equal(np.asarray(s.crops), c[:])
    replay = s.source()
    assert np.array_equal(replay.read().depth, frames[0])


def test_format_1_sessions_still_load(tmp_path):
    d = tmp_path / "old"
    d.mkdir()
    frames = blob_sequence(2)
    (d / "meta.json").write_text(
        json.dumps({"crop_size": 4, "frame_shape": [480, 640], "intrinsics": {}})
    )
    (d / "commands.jsonl").write_text('{"seq": 0, "position": [0.0], "t": 0.0}\n')
    (d / "crops.f16").write_bytes(np.ones((3, 4, 4), np.float16).tobytes())
    (d / "frames.u16").write_bytes(frames.tobytes())
    s = load_session(d)
    assert len(s.crops) == 3 and len(s.frames) == 2
    np.testing.assert_array_equal(s.frames[1], frames[1])
