"""Crop augmentation: rotation brings in background, keypoints follow the image,
and the hand turns rigidly (a camera roll)."""

from __future__ import annotations

import numpy as np

from shadowmap.vision import BACKGROUND, augment


def test_rotation_brings_in_background_not_blends():
    hand = np.full((100, 100), -0.5, np.float32)
    img, _, _ = augment(hand, None, None, angle_deg=45.0, shift_mm=0.0, cube_z_mm=250.0)
    assert img[0, 0] == BACKGROUND and img[99, 99] == BACKGROUND and img[0, 99] == BACKGROUND
    assert img[50, 50] == -0.5
    assert set(np.unique(img)) == {-0.5, BACKGROUND}  # nearest neighbour: no mixed depths
    shifted, _, _ = augment(hand, None, None, angle_deg=30.0, shift_mm=25.0, cube_z_mm=250.0)
    assert set(np.unique(shifted)) == {np.float32(-0.5 + 0.2), BACKGROUND}
    far, _, _ = augment(np.full((100, 100), 0.9, np.float32), None, None, 0.0, 50.0, 250.0)
    assert (far == BACKGROUND).all()  # pushed past the far face: background


def test_keypoints_follow_the_rotated_image():
    # Crop geometry: pixel offset from the crop centre = n*zc/cube * (x/z - xc/zc).
    n, cube, center = 100, 250.0, np.array([30.0, -20.0, 500.0])
    rng = np.random.default_rng(0)
    kp = center + rng.uniform(-80, 80, (21, 3))

    def pixels(points, c):
        r = points[:, :2] / points[:, 2:3] - c[:2] / c[2]
        return r * n * c[2] / cube + (n - 1) / 2.0

    img = np.ones((n, n), np.float32)
    px = np.rint(pixels(kp, center)).astype(int)
    inside = ((px >= 2) & (px < n - 2)).all(1)
    img[px[inside, 1], px[inside, 0]] = -0.3
    out, moved, moved_c = augment(img, kp, center, angle_deg=37.0, shift_mm=10.0, cube_z_mm=cube)
    assert np.allclose(moved[:, 2], kp[:, 2] + 10.0, atol=1e-3)
    assert np.allclose(moved_c[2], center[2])  # the shift keeps the crop centre
    new_px = pixels(moved.astype(np.float64), moved_c.astype(np.float64))
    hand_v, hand_u = np.nonzero(out < 1)
    marks = np.stack([hand_u, hand_v], 1)
    for p in new_px[inside]:
        assert np.min(np.linalg.norm(marks - p, axis=1)) <= 1.0


def test_rotation_is_a_rigid_camera_roll():
    # An off-axis hand: turning only the offsets from a fixed centre would shear it.
    center = np.array([150.0, -90.0, 450.0])
    rng = np.random.default_rng(1)
    kp = center + rng.uniform(-90, 90, (21, 3))
    img = np.ones((64, 64), np.float32)
    for angle in (90.0, 180.0, -131.0):
        _, moved, moved_c = augment(img, kp, center, angle, 0.0, 250.0)
        moved, moved_c = moved.astype(np.float64), moved_c.astype(np.float64)
        d0 = np.linalg.norm(kp[:, None] - kp[None], axis=-1)
        d1 = np.linalg.norm(moved[:, None] - moved[None], axis=-1)
        assert np.abs(d1 - d0).max() < 1e-2  # bone lengths and all distances kept
        assert np.allclose(moved[:, 2], kp[:, 2], atol=1e-3)  # a roll keeps depths
        # the same turn about the optical axis for every point, the centre's too
        t = np.radians(angle)
        rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
        rot = rot if np.allclose(moved_c[:2], rot @ center[:2], atol=1e-2) else rot.T
        assert np.allclose(moved_c[:2], rot @ center[:2], atol=1e-2)
        assert np.allclose(moved[:, :2], kp[:, :2] @ rot.T, atol=1e-2)


def test_rolled_copies_are_the_augmentations_turn_without_the_shift():
    from shadowmap.vision import augment_batch, rolled_copies

    rng = np.random.default_rng(1)
    crop = rng.uniform(-1, 1, (100, 100)).astype(np.float32)
    center = np.array([60.0, -40.0, 550.0])
    angles = np.array([0.0, 3.0, -3.0, 90.0])
    crops, centers = rolled_copies(crop, center, angles)
    assert crops.shape == (4, 100, 100) and centers.shape == (4, 3)
    assert np.array_equal(crops[0], crop) and np.allclose(centers[0], center)
    ref = np.repeat(crop[None], 4, axis=0)
    _, ref_c = augment_batch(
        ref, np.repeat(center[None, None], 4, axis=0), np.repeat(center[None], 4, axis=0),
        angles, np.zeros(4), 250.0,
    )  # fmt: skip
    assert np.array_equal(crops, ref) and np.allclose(centers, ref_c, atol=1e-3)
    # a roll keeps the centre's distance from the optical axis and its depth
    assert np.allclose(np.hypot(centers[:, 0], centers[:, 1]), np.hypot(60.0, 40.0), atol=1e-3)
    assert np.allclose(centers[:, 2], 550.0)
    assert np.array_equal(crops[3], np.rot90(crop))  # a quarter turn moves pixels exactly
    assert not np.array_equal(crop, rolled_copies(crop, center, [5.0])[0][0])


def test_rolled_names_a_mismatch():
    import pytest

    from shadowmap.vision import rolled

    with pytest.raises(ValueError, match="2 crops, 1 centres, 2 angles"):
        rolled(np.zeros((2, 8, 8), np.float32), np.ones((1, 3)), np.zeros(2))
