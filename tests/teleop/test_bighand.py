"""The teleop ``file:`` source on BigHand trees: every layout, in annotation order, with truth."""

import cv2
import numpy as np
import pytest

from shadowmap.data.bighand import write_bighand
from shadowmap.teleop import PngFolderSource, file_source, open_source
from shadowmap.teleop.sources import BigHandSource
from tests.data.test_bighand import _frames, _write_line, write_per_sequence


def _play(src, n=100):
    out = []
    for _ in range(n):
        f = src.read()
        if f is None:
            return out
        out.append(f)
    raise AssertionError("the source did not end")


def test_file_source_on_a_per_sequence_bighand_root(tmp_path, rng):
    truth = write_per_sequence(tmp_path, rng)
    src = open_source(f"file:{tmp_path}")
    assert isinstance(src, BigHandSource) and len(src) == len(truth)
    got = _play(src)
    assert [f.index for f in got] == list(range(len(truth)))
    for f, (_, kp, depth) in zip(got, truth, strict=True):
        assert not f.error
        np.testing.assert_array_equal(f.depth, depth)
        np.testing.assert_allclose(f.keypoints, kp, atol=1e-4)
    # one annotation file
    ann = tmp_path / "full_annotation" / "Subject_2" / "1 75_loc_shift_made_by_qi_20180112_v2.txt"
    one = _play(file_source(ann))
    assert len(one) == 1
    np.testing.assert_array_equal(one[0].depth, truth[-1][2])


@pytest.mark.parametrize("layout", ["subjects", "single"])
def test_file_source_on_the_written_layouts(tmp_path, rng, layout):
    kp, depth = _frames(rng, 3)
    write_bighand(tmp_path, kp, depth, [5, 5, 5] if layout == "subjects" else None, layout)
    part = "Subject_5" if layout == "subjects" else "Training_Annotation.txt"
    for spec in (tmp_path, tmp_path / part):
        got = _play(file_source(spec))
        assert len(got) == 3
        np.testing.assert_allclose(np.stack([f.keypoints for f in got]), kp, atol=1e-4)
        np.testing.assert_array_equal(np.stack([f.depth for f in got]), depth)


def test_bad_bighand_frames_are_frames_with_an_error(tmp_path, rng):
    truth = write_per_sequence(tmp_path, rng)
    (tmp_path / "Subject_1" / "1 75" / "image_D00000001.png").unlink()
    ann = tmp_path / "full_annotation" / "Subject_1" / "1 75_loc_shift_made_by_qi_20180112_v2.txt"
    with open(ann, "a") as f:
        f.write("image_D00000009.png 1 2 3\n")
    got = _play(file_source(tmp_path))
    assert len(got) == len(truth) + 1
    assert ".txt:1: missing depth image" in got[0].error and got[0].keypoints is None
    assert "expected 64 tokens" in got[2].error and ".txt:3" in got[2].error
    np.testing.assert_array_equal(got[1].depth, truth[1][2])  # the session goes on
    assert not got[3].error and not got[4].error


def test_wrong_size_png_and_loop(tmp_path, rng):
    kp, _ = _frames(rng, 1)
    (tmp_path / "Subject_1").mkdir()
    cv2.imwrite(str(tmp_path / "Subject_1" / "a.png"), np.ones((240, 320), np.uint16))
    _write_line(tmp_path / "Subject_1" / "annotation.txt", "a.png", kp[0].ravel())
    src = file_source(tmp_path, loop=True)
    got = [src.read() for _ in range(3)]
    assert [f.index for f in got] == [0, 1, 2]
    assert all("expected 640x480, got 320x240" in f.error for f in got)


def test_plain_png_folders_stay_png_folders(tmp_path):
    cv2.imwrite(str(tmp_path / "image_D00000001.png"), np.ones((480, 640), np.uint16))
    (tmp_path / "notes.txt").write_text("not an annotation\n")
    src = file_source(tmp_path)
    assert isinstance(src, PngFolderSource) and len(src) == 1
    with pytest.raises(ValueError, match="neither"):
        file_source(tmp_path / "notes.txt")
    empty = tmp_path / "empty"
    (empty / "Subject_1").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no .png"):
        file_source(empty)
