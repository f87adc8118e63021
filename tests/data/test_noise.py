"""Depth noise: the statistics match the model's documented parameters."""

import math

import numpy as np
import pytest

from shadowmap.data.noise import DepthNoise, composite, plane_depth
from shadowmap.vision import BIGHAND_INTRINSICS as INTR

F = INTR.fx
QUIET = dict(lateral_px=0.0, edge_dropout=0.0, disparity_step=0.0)


def _flat(z, n=300):
    return np.full((n, n), z, np.float32)


@pytest.mark.parametrize("z", [350.0, 550.0, 800.0])
def test_structured_light_axial_sigma(z):
    model = DepthNoise.structured_light(**QUIET)
    out = model.apply(_flat(z), np.random.default_rng(0), F)
    expect = 1.2 + 1.9 * (z / 1000 - 0.4) ** 2  # docs/reference.md section 6, in mm
    assert model.axial_sigma(z, F) == pytest.approx(expect)
    assert np.std(out - z) == pytest.approx(expect, rel=0.03)
    assert abs(np.mean(out - z)) < 0.02


@pytest.mark.parametrize("z", [400.0, 800.0])
def test_active_stereo_rms(z):
    model = DepthNoise.active_stereo(**QUIET)
    out = model.apply(_flat(z), np.random.default_rng(1), F)
    expect = z * z * 0.08 / (F * 50.0)
    assert np.sqrt(np.mean((out - z) ** 2)) == pytest.approx(expect, rel=0.03)


def test_grazing_angle_adds_noise_as_modelled():
    model = DepthNoise.structured_light(**QUIET)
    theta = np.deg2rad(65)
    clean = plane_depth(INTR, (0, np.sin(theta), -np.cos(theta)), -600.0 * np.cos(theta))
    clean = clean[200:280, 280:360]
    assert (clean > 0).all()
    out = model.apply(clean, np.random.default_rng(2), F)
    flat_sigma = model.axial_sigma(clean, F)
    tilted_sigma = model.axial_sigma(clean, F, theta)
    assert (tilted_sigma > 1.5 * flat_sigma).all()
    ratio = np.std((out - clean) / tilted_sigma)
    assert ratio == pytest.approx(1.0, abs=0.08)


def test_disparity_quantisation():
    model = DepthNoise.structured_light(axial_mm=(0.0, 0.0, 0.4), grazing_mm=0.0, lateral_px=0.0,
                                        edge_dropout=0.0)  # fmt: skip
    z = np.linspace(300, 900, 5000, dtype=np.float32).reshape(50, 100)
    out = model.apply(z, np.random.default_rng(0), F)
    levels = F * 75.0 / out / (1 / 8)
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-3)
    step = z.astype(np.float64) ** 2 / (F * 75.0) / 8  # depth change of one level
    assert (np.abs(out - z) <= step / 2 * 1.01 + 1e-3).all()
    assert len(np.unique(out)) < len(np.unique(z)) / 2


def test_edge_dropout_rate_and_interior_untouched():
    d = np.zeros((200, 200), np.float32)
    d[50:150, 50:150] = 500.0
    model = DepthNoise.structured_light(axial_mm=(0.0, 0.0, 0.4), grazing_mm=0.0, lateral_px=0.0,
                                        disparity_step=0.0, edge_dropout=0.5)  # fmt: skip
    rims = []
    for seed in range(5):
        out = model.apply(d, np.random.default_rng(seed), F)
        rim = np.zeros_like(d, bool)
        rim[50:150, 50:150] = True
        rim[51:149, 51:149] = False
        rims.append((out[rim] == 0).mean())
        np.testing.assert_array_equal(out[51:149, 51:149], d[51:149, 51:149])
        assert (out[d == 0] == 0).all()
    assert np.mean(rims) == pytest.approx(0.5, abs=0.03)


def test_lateral_jitter_moves_silhouettes_only():
    d = np.zeros((4000, 200), np.float32)
    d[:, 100:] = 500.0
    model = DepthNoise.structured_light(axial_mm=(0.0, 0.0, 0.4), grazing_mm=0.0, edge_dropout=0.0,
                                        disparity_step=0.0)  # fmt: skip
    out = model.apply(d, np.random.default_rng(0), F)
    changed = out != d
    # A pixel beside the edge takes its neighbour's value when its lateral
    # displacement N(0, 0.8 px) rounds to at least one pixel across.
    expect = 0.5 * math.erfc(0.5 / (0.8 * math.sqrt(2)))
    assert changed[:, 99].mean() == pytest.approx(expect, abs=0.02)
    assert changed[:, 100].mean() == pytest.approx(expect, abs=0.02)
    assert not changed[:, :96].any() and not changed[:, 104:].any()


def test_missing_pixels_and_determinism():
    model = DepthNoise.structured_light(missing_rate=0.1, **QUIET)
    out = model.apply(_flat(500.0), np.random.default_rng(5), F)
    assert (out == 0).mean() == pytest.approx(0.1, abs=0.01)
    again = model.apply(_flat(500.0), np.random.default_rng(5), F)
    np.testing.assert_array_equal(out, again)
    batch = model.apply(np.stack([_flat(500.0)] * 3), np.random.default_rng(5), F)
    assert batch.shape == (3, 300, 300) and not np.array_equal(batch[0], batch[1])


def test_clutter_planes():
    table = plane_depth(INTR, (0, -1, 0), -200.0)  # y = 200 mm: a floor below the camera
    assert (table[: int(INTR.cy) - 1] == 0).all() and (table[-1] > 0).all()
    hand = np.zeros_like(table)
    hand[400:, 300:340] = 100.0
    both = composite(hand, table)
    assert (both[400:, 300:340] == 100.0).all() and (both[:200] == 0).all()


def test_bad_parameters():
    with pytest.raises(ValueError, match="edge_dropout"):
        DepthNoise(edge_dropout=1.5)
    with pytest.raises(ValueError, match="kind"):
        DepthNoise(kind="tof")
    with pytest.raises(ValueError, match="focal"):
        DepthNoise().apply(_flat(500.0), np.random.default_rng(0), -1.0)


def test_batch_equals_one_by_one_with_per_image_generators():
    rng = np.random.default_rng(9)
    d = np.zeros((3, 120, 100), np.float32)
    for k in range(3):
        d[k, 20 + 10 * k : 90, 10 : 70 + 5 * k] = 400.0 + 100 * k
        d[k, 40:60, 30:50] -= 30.0
    d[2, :5] = 700.0  # touches the border: images must not leak into each other
    model = DepthNoise.structured_light(missing_rate=0.01)
    scale = np.array([1.0, 0.4, 2.5])
    batch = model.apply(d, [np.random.default_rng(k) for k in range(3)], F, scale)
    for k in range(3):
        one = model.apply(d[k], np.random.default_rng(k), F, scale[k])
        np.testing.assert_array_equal(batch[k], one)
    assert not np.array_equal(batch[0], d[0])
    with pytest.raises(ValueError, match="generator"):
        model.apply(d, [rng, rng], F)
