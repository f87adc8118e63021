"""Cameras: one pinhole type whose mapping matches the renderer camera's, facts from spec."""

from __future__ import annotations

import numpy as np
import pytest

from shadowmap import spec, teachnet_views
from shadowmap.vision import (
    BIGHAND_INTRINSICS,
    DEFAULT_CROP,
    TEACHNET_INTRINSICS,
    Camera,
    Intrinsics,
)


def test_intrinsics_map_like_the_renderer_camera():
    k = BIGHAND_INTRINSICS
    cam = k.camera()
    assert isinstance(cam, Camera) and Intrinsics.of_camera(cam) == k
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.2, -0.2, 0.3], [0.2, 0.2, 0.9], (50, 3))
    np.testing.assert_allclose(k.project(pts), cam.project(pts), rtol=1e-12)
    uvz = k.project(pts)
    np.testing.assert_allclose(k.back_project(uvz), pts, atol=1e-12)
    np.testing.assert_allclose(k.back_project(uvz), cam.back_project(uvz), atol=1e-12)


def test_a_window_is_a_camera_of_its_own():
    k = BIGHAND_INTRINSICS
    win = k.window(100, 50, 300, 250)
    assert (win.width, win.height) == (200, 200)
    p = np.array([[0.05, -0.02, 0.5]])
    np.testing.assert_allclose(win.project(p)[0, :2], k.project(p)[0, :2] - [100, 50])


def test_the_facts_come_from_spec():
    assert Intrinsics.of("bighand") == BIGHAND_INTRINSICS
    assert tuple(BIGHAND_INTRINSICS.__dict__.values()) == tuple(spec.SENSORS["bighand"])
    assert DEFAULT_CROP.size == spec.CROP.size and DEFAULT_CROP.cube == (spec.CROP.cube_mm,) * 3
    assert all(Intrinsics.of_camera(c) == TEACHNET_INTRINSICS for c in teachnet_views())
    assert spec.camera_set(spec.ROBOT_VIEWS)["intrinsics"] == spec.TEACHNET._asdict()
    with pytest.raises(ValueError, match="unknown sensor"):
        Intrinsics.of("kinect")
    with pytest.raises(ValueError, match="unknown camera set"):
        spec.camera_set("gopro")
