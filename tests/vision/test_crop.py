"""Hand crops: from keypoints, from depth alone, and the shared normalisation."""

import numpy as np
import pytest

from shadowmap.data.noise import DepthNoise, composite, plane_depth
from shadowmap.vision import BIGHAND_INTRINSICS as INTR
from shadowmap.vision import (
    DEFAULT_CROP,
    crop_from_keypoints,
    keypoint_center,
    locate_hand,
    normalize_depth,
)


def _scene(center_uv=(400.0, 200.0), z=550.0, radius_px=60, clutter=True):
    """A hand-sized blob of depth ``z`` in front of a body plane and a floor."""
    v, u = np.mgrid[: INTR.height, : INTR.width]
    r2 = (u - center_uv[0]) ** 2 + (v - center_uv[1]) ** 2
    blob = np.where(
        r2 < radius_px**2, z - 30 * np.sqrt(np.clip(1 - r2 / radius_px**2, 0, 1)), 0
    ).astype(np.float32)
    if not clutter:
        return blob
    body = plane_depth(INTR, (0.0, 0.1, -1.0), -(z + 350))
    floor = plane_depth(INTR, (0.0, -1.0, 0.2), -400.0)
    return composite(blob, composite(floor, body))


def test_locate_hand_from_depth_alone_with_clutter_and_noise():
    rng = np.random.default_rng(0)
    clean = _scene()
    noisy = DepthNoise.structured_light().apply(clean, rng, INTR.fx)
    for d in (clean, noisy):
        c = locate_hand(d, INTR)
        assert c is not None
        assert np.hypot(c[0] - 400, c[1] - 200) < 8 and abs(c[2] - 535) < 25
    assert locate_hand(np.zeros((480, 640), np.float32), INTR) is None


def test_crop_from_keypoints_maps_keypoints_into_the_crop():
    rng = np.random.default_rng(1)
    kp = rng.normal([30, -20, 550], [25, 25, 15], (21, 3))
    depth = _scene(tuple(INTR.project(keypoint_center(kp))[:2]), 550.0, clutter=False)
    crop, affine, center = crop_from_keypoints(depth, kp, INTR)
    assert crop.shape == (DEFAULT_CROP.size,) * 2
    np.testing.assert_allclose(center, INTR.project(kp.mean(0)))
    uv = INTR.project(kp)[:, :2]
    in_crop = uv @ affine[:, :2].T + affine[:, 2]
    # The cube spans the crop: keypoints within +-125 mm of the centre land inside.
    assert (in_crop > 0).all() and (in_crop < DEFAULT_CROP.size).all()
    mid = affine @ [center[0], center[1], 1.0]
    np.testing.assert_allclose(mid, [DEFAULT_CROP.size / 2 - 0.5] * 2, atol=1e-9)
    norm = normalize_depth(crop, center[2], DEFAULT_CROP.cube[2])
    assert norm.min() >= -1 and norm.max() <= 1
    assert norm[crop == 0].min() == 1.0  # background
    with pytest.raises(ValueError, match="21, 3"):
        crop_from_keypoints(depth, kp[:20], INTR)
