"""Self-collision: which pairs are checked, true distances, bad input."""

import numpy as np
import pytest

from shadowmap import JOINT_NAMES, ShadowmapError


def q_with(hand, **values):
    q = np.clip(np.zeros(24), hand.lower, hand.upper)
    for name, v in values.items():
        q[JOINT_NAMES.index(name)] = v
    return q


def test_pairs_and_exemptions(hand):
    pairs, allowed = set(hand.collision_pairs), set(hand.allowed_collisions)
    assert not pairs & allowed
    for a, b in [("ffproximal", "ffmiddle"), ("palm", "ffproximal"), ("palm", "thproximal")]:
        assert (a, b) in allowed
    for a, b in [
        ("palm", "thdistal"),
        ("palm", "thmiddle"),
        ("ffproximal", "mfproximal"),
        ("mfproximal", "rfproximal"),
        ("rfproximal", "lfproximal"),
        ("ffdistal", "thdistal"),
    ]:
        assert (a, b) in pairs


def segment_distance(p0, p1, q0, q1, n=801):
    s = np.linspace(0, 1, n)[:, None]
    a = p0 + s * (p1 - p0)
    b = q0 + s * (q1 - q0)
    return np.min(np.linalg.norm(a[:, None] - b[None], axis=-1))


def test_capsule_distance_matches_independent_geometry(hand, rng):
    # FF and MF proximal capsules: radius 10 mm, axis from the link origin to 45 mm along z.
    for _ in range(5):
        q = q_with(
            hand,
            FFJ4=rng.uniform(0.0, 0.349),
            MFJ4=rng.uniform(-0.349, 0.0),
            FFJ3=rng.uniform(0, 1.5),
            MFJ3=rng.uniform(0, 1.5),
        )
        poses = hand.link_poses(q, ["ffproximal", "mfproximal"])
        ends = [P[:3, 3] + np.outer([0, 0.045], P[:3, 2]) for P in poses]
        ref = segment_distance(ends[0][0], ends[0][1], ends[1][0], ends[1][1]) - 0.02
        found = {(a, b): d for a, b, d in hand.self_collision(q, margin=1.0)}
        assert found[("ffproximal", "mfproximal")] == pytest.approx(ref, abs=2e-5)


def test_distances_crossed_fingers_and_thumb_in_palm(hand):
    assert hand.min_distance(q_with(hand)) > 0
    assert hand.self_collision(q_with(hand)) == []
    # Neighbouring proximal phalanges have a 2 mm gap at the zero pose.
    near = hand.self_collision(q_with(hand), margin=0.0025)
    assert ("ffproximal", "mfproximal", pytest.approx(0.002, abs=1e-9)) in near
    crossed = q_with(hand, FFJ4=0.349, MFJ4=-0.349)
    hits = hand.self_collision(crossed)
    assert hits[0][:2] == ("ffproximal", "mfproximal") and hits[0][2] < -0.01
    assert [h[2] for h in hits] == sorted(h[2] for h in hits)
    assert hand.min_distance(crossed) == pytest.approx(hits[0][2])
    thumb = q_with(hand, THJ5=0.5, THJ2=0.69, THJ1=1.5)
    assert any(a == "palm" and b == "thdistal" for a, b, _ in hand.self_collision(thumb))


def test_batch_matches_single(hand, rng):
    qs = rng.uniform(hand.lower, hand.upper, size=(50, 24))
    batch = hand.min_distance(qs)
    assert batch.shape == (50,)
    np.testing.assert_array_equal(batch, [hand.min_distance(q) for q in qs])


def test_bad_input(hand):
    with pytest.raises(ShadowmapError, match=r"expected shape \(24,\)"):
        hand.min_distance(np.zeros(23))
    q = np.zeros(24)
    q[5] = np.nan
    with pytest.raises(ShadowmapError, match=r"NaN or inf at index \[5\]"):
        hand.self_collision(q)
    with pytest.raises(ShadowmapError, match="one configuration"):
        hand.self_collision(np.zeros((2, 24)))
    with pytest.raises(ShadowmapError, match="margin"):
        hand.self_collision(np.zeros(24), margin=float("inf"))


def test_make_safe_projects_out_of_collision(hand):
    q = np.zeros(24)
    q[JOINT_NAMES.index("FFJ4")], q[JOINT_NAMES.index("MFJ4")] = 0.349, -0.349
    q[JOINT_NAMES.index("THJ4")] = 5.0  # out of limits: clamped
    safe, ok = hand.make_safe(q)
    assert ok and hand.min_distance(safe) >= -5e-4
    assert np.all((safe >= hand.lower) & (safe <= hand.upper))
    strict, ok = hand.make_safe(q, margin=0.003, tolerance=0.0)
    assert ok and hand.min_distance(strict) >= 0.0
    free = np.clip(np.zeros(24), hand.lower, hand.upper)
    same, ok = hand.make_safe(free)
    assert ok and np.array_equal(same, free)
    qs, oks = hand.make_safe(np.stack([q, free]))
    assert qs.shape == (2, 24) and oks.tolist() == [True, True]
    with pytest.raises(ShadowmapError, match="margin must be finite and >= 0"):
        hand.make_safe(q, margin=-1.0)
    with pytest.raises(ShadowmapError, match="max_iterations"):
        hand.make_safe(q, max_iterations=0)
