"""HandTracker: finds the hand, keeps to it while tracking, and cuts the dataset's crop."""

from __future__ import annotations

import numpy as np
import pytest

from shadowmap.data.synthetic import SyntheticHands
from shadowmap.vision import (
    BIGHAND_INTRINSICS,
    DEFAULT_CROP,
    HandTracker,
    crop_depth,
    hand_crop,
    keypoint_center,
    locate_hand,
    normalize_depth,
)
from tests.support.teleop import blob_frame

INTR = BIGHAND_INTRINSICS


def _two_objects(hand_u: float, other_u: float = 540.0) -> np.ndarray:
    """The hand at 550 mm and, 1.5 cubes or more to the side, a nearer object (450 mm)."""
    d = blob_frame(hand_u, 240, 550.0)
    other = blob_frame(other_u, 240, 450.0)
    return np.where(other > 0, other, d)


def test_locates_a_synthetic_hand():
    f = SyntheticHands(seed=4, subjects=2).frames(0, 4)
    tracker = HandTracker(INTR)
    for depth, kp in zip(f.depth, f.keypoints, strict=True):
        tracker.reset()
        c = tracker.locate(depth)
        assert c is not None
        truth = keypoint_center(kp)
        assert np.linalg.norm(INTR.back_project(c) - truth) < 60.0  # mm, well inside the cube
    c = HandTracker(INTR).locate(blob_frame(400, 200, 550.0))
    assert np.hypot(c[0] - 400, c[1] - 200) < 3 and abs(c[2] - 550) < 30


def test_keeps_to_the_tracked_hand_and_falls_back_to_the_whole_frame():
    tracker = HandTracker(INTR)
    first = tracker.locate(blob_frame(200, 240, 550.0))
    assert abs(first[0] - 200) < 3
    # Searched around the previous centre first: a nearer object elsewhere is not taken...
    c = tracker.locate(_two_objects(215.0))
    assert abs(c[0] - 215) < 3 and abs(c[2] - 550) < 30
    # ...as it is when the whole frame is searched (no track, or tracking off).
    assert abs(HandTracker(INTR).locate(_two_objects(215.0))[0] - 540) < 3
    assert abs(HandTracker(INTR, track_scale=0).locate(_two_objects(215.0))[0] - 540) < 3
    # Nothing left around the previous centre: the whole frame is searched.
    jumped = tracker.locate(blob_frame(560, 300, 550.0))
    assert abs(jumped[0] - 560) < 3 and np.array_equal(tracker.centre, jumped)


def test_an_empty_frame_loses_the_hand_and_ends_the_track():
    tracker = HandTracker(INTR)
    tracker.locate(blob_frame(200, 240, 550.0))
    assert tracker.crop(np.zeros((480, 640), np.uint16)) is None
    assert tracker.centre is None
    # The next frame is searched whole, like a fresh tracker's first frame.
    assert abs(tracker.locate(_two_objects(215.0))[0] - 540) < 3


def test_the_crop_is_the_datasets_crop_of_the_frame():
    f = SyntheticHands(seed=5, subjects=2).frames(0, 3)
    for depth in f.depth:
        got = HandTracker(INTR).crop(depth)
        assert got is not None
        crop, c = got
        # dataset/pipeline.py: locate in the whole frame, crop_depth, normalize_depth
        d = depth.astype(np.float32)
        ref_c = locate_hand(d, INTR, DEFAULT_CROP)
        cut = crop_depth(d, ref_c, INTR, DEFAULT_CROP)[0]
        ref = normalize_depth(cut, ref_c[2], DEFAULT_CROP.cube[2])
        np.testing.assert_array_equal(c, ref_c)
        np.testing.assert_array_equal(crop, ref)
        np.testing.assert_array_equal(hand_crop(depth, c, INTR), ref)
        assert crop.shape == (DEFAULT_CROP.size,) * 2 and crop.dtype == np.float32


def test_bad_settings_are_refused():
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="track_scale"):
            HandTracker(INTR, track_scale=bad)
