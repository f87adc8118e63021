"""BigHand2.2M reader and writer: round trips, layouts and malformed input."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from shadowmap.data.bighand import (
    BIGHAND_JOINTS,
    BigHandFormatError,
    BigHandReader,
    write_bighand,
)
from shadowmap.data.camera import Intrinsics


def _frames(rng, n):
    kp = rng.uniform(-100, 100, (n, 21, 3))
    kp[..., 2] = rng.uniform(200, 800, (n, 21))
    depth = rng.integers(0, 2000, (n, 480, 640)).astype(np.uint16)
    return kp, depth


def test_round_trip_subjects_layout(tmp_path, rng):
    kp, depth = _frames(rng, 6)
    subjects = [3, 3, 7, 3, 7, 7]
    write_bighand(tmp_path, kp, depth, subjects)
    reader = BigHandReader(tmp_path)
    frames = list(reader)
    assert len(frames) == len(reader) == 6
    by_subject = {3: [0, 1, 3], 7: [2, 4, 5]}
    order = by_subject[3] + by_subject[7]  # files are read in sorted order
    for fr, i in zip(frames, order, strict=True):
        assert fr.subject == subjects[i]
        np.testing.assert_allclose(fr.keypoints, kp[i], atol=1e-4)
        np.testing.assert_array_equal(fr.depth(), depth[i])
    # Random access agrees with streaming, line numbers included.
    for j in (0, 4, -1):
        assert reader[j].source == frames[j].source
        np.testing.assert_array_equal(reader[j].keypoints, frames[j].keypoints)
    with pytest.raises(IndexError):
        reader[6]


def test_round_trip_single_layout(tmp_path, rng):
    kp, depth = _frames(rng, 3)
    write_bighand(tmp_path, kp, depth, layout="single")
    assert (tmp_path / "Training_Annotation.txt").is_file()
    assert (tmp_path / "images" / "image_D00000001.png").is_file()
    frames = list(BigHandReader(tmp_path / "Training_Annotation.txt"))
    assert [f.name for f in frames] == [f"image_D{i:08d}.png" for i in (1, 2, 3)]
    assert all(f.subject is None for f in frames)
    np.testing.assert_allclose(np.stack([f.keypoints for f in frames]), kp, atol=1e-4)


def _write_line(path: Path, name: str, values) -> None:
    with open(path, "a") as f:
        f.write(name + " " + " ".join(str(v) for v in values) + "\n")


def test_any_file_name_blank_lines_and_subject_from_file_name(tmp_path, rng):
    ann = tmp_path / "subject_12.txt"
    vals = np.abs(rng.normal(300, 10, 63))
    _write_line(ann, "a.png", vals)
    with open(ann, "a") as f:
        f.write("\n\n")
    _write_line(ann, "b.png", vals)
    reader = BigHandReader(ann, check_images=False)
    frames = list(reader)
    assert [f.source[1] for f in frames] == [1, 4]
    assert reader[1].source[1] == 4
    assert frames[0].subject == 12
    assert len(BIGHAND_JOINTS) == 21


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("x.png " + " ".join(["1"] * 62), "expected 64 tokens"),
        ("x.png " + " ".join(["1"] * 61 + ["abc", "1"]), "non-numeric value 'abc'"),
        ("x.png " + " ".join(["1"] * 62 + ["nan"]), "non-finite"),
        ("x.png " + " ".join(["1"] * 62 + ["-5"]), "non-positive depth"),
    ],
)
def test_malformed_lines_name_file_and_line(tmp_path, line, message):
    ann = tmp_path / "Training_Annotation.txt"
    ok = "ok.png " + " ".join(["100"] * 63)
    ann.write_text(ok + "\n" + line + "\n" + ok + "\n")
    with pytest.raises(BigHandFormatError, match=message) as e:
        list(BigHandReader(ann, check_images=False))
    assert f"{ann}:2:" in str(e.value)
    reader = BigHandReader(ann, check_images=False, errors="skip")
    assert len(list(reader)) == 2
    assert reader.skipped == 1
    assert f"{ann}:2:" in reader.summary() and message.split()[0] in reader.summary()


def test_missing_image(tmp_path, rng):
    kp, depth = _frames(rng, 2)
    write_bighand(tmp_path, kp, depth, layout="single")
    (tmp_path / "images" / "image_D00000002.png").unlink()
    with pytest.raises(BigHandFormatError, match=r"Training_Annotation.txt:2: missing depth image"):
        list(BigHandReader(tmp_path))
    reader = BigHandReader(tmp_path, errors="skip")
    assert [f.name for f in reader] == ["image_D00000001.png"]
    assert reader.skipped == 1


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((480, 640), np.uint8), "16-bit"),
        (np.zeros((480, 640, 3), np.uint16), "single-channel"),
        (np.zeros((240, 320), np.uint16), "expected 640x480, got 320x240"),
    ],
)
def test_bad_pngs_rejected(tmp_path, rng, image, message):
    kp, depth = _frames(rng, 2)
    write_bighand(tmp_path, kp, depth, subjects=[1, 1])
    cv2.imwrite(str(tmp_path / "Subject_1" / "image_D00000002.png"), image)
    reader = BigHandReader(tmp_path)
    with pytest.raises(BigHandFormatError, match=message) as e:
        list(reader.iter_with_depth())
    assert "annotation.txt:2:" in str(e.value)
    skip = BigHandReader(tmp_path, errors="skip")
    assert len(list(skip.iter_with_depth())) == 1 and skip.skipped == 1


def test_intrinsics_override_and_image_dir(tmp_path, rng):
    small = Intrinsics(200.0, 200.0, 80.0, 60.0, 160, 120)
    kp, _ = _frames(rng, 1)
    d = rng.integers(0, 900, (1, 120, 160)).astype(np.uint16)
    write_bighand(tmp_path / "a", kp, d, layout="single", intrinsics=small)
    reader = BigHandReader(
        tmp_path / "a" / "Training_Annotation.txt",
        intrinsics=small,
        image_dir=tmp_path / "a" / "images",
    )
    np.testing.assert_array_equal(next(iter(reader)).depth(), d[0])
    with pytest.raises(BigHandFormatError, match="expected 640x480"):
        next(iter(BigHandReader(tmp_path / "a"))).depth()


def test_writer_rejects_bad_frames(tmp_path, rng):
    kp, depth = _frames(rng, 1)
    with pytest.raises(ValueError, match="uint16"):
        write_bighand(tmp_path, kp, depth.astype(np.float32))
    with pytest.raises(ValueError, match=r"\(21, 3\)"):
        write_bighand(tmp_path, kp[:, :20], depth)
    bad = kp.copy()
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        write_bighand(tmp_path / "b", bad, depth)
    with pytest.raises(ValueError, match="subject"):
        write_bighand(tmp_path / "c", kp, depth, subjects=[None])


def test_missing_source(tmp_path):
    with pytest.raises(FileNotFoundError):
        BigHandReader(tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="no annotation"):
        BigHandReader(tmp_path)
