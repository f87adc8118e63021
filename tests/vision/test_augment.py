"""Crop augmentation: rotation brings in background, keypoints follow the image."""

from __future__ import annotations

import numpy as np

from shadowmap.vision import BACKGROUND, augment


def test_rotation_brings_in_background_not_blends():
    hand = np.full((100, 100), -0.5, np.float32)
    img, _ = augment(hand, None, None, angle_deg=45.0, shift_mm=0.0, cube_z_mm=250.0)
    assert img[0, 0] == BACKGROUND and img[99, 99] == BACKGROUND and img[0, 99] == BACKGROUND
    assert img[50, 50] == -0.5
    assert set(np.unique(img)) == {-0.5, BACKGROUND}  # nearest neighbour: no mixed depths
    shifted, _ = augment(hand, None, None, angle_deg=30.0, shift_mm=25.0, cube_z_mm=250.0)
    assert set(np.unique(shifted)) == {np.float32(-0.5 + 0.2), BACKGROUND}
    far, _ = augment(np.full((100, 100), 0.9, np.float32), None, None, 0.0, 50.0, 250.0)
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
    out, moved = augment(img, kp, center, angle_deg=37.0, shift_mm=10.0, cube_z_mm=cube)
    assert np.allclose(moved[:, 2], kp[:, 2] + 10.0, atol=1e-3)
    new_px = pixels(moved.astype(np.float64), center)
    hand_v, hand_u = np.nonzero(out < 1)
    marks = np.stack([hand_u, hand_v], 1)
    for p in new_px[inside]:
        assert np.min(np.linalg.norm(marks - p, axis=1)) <= 1.0
