"""The human hand model and pose library: bones, ranges, couplings, poses."""

import numpy as np
import pytest

from shadowmap.data import poses
from shadowmap.data.bighand import BIGHAND_JOINTS
from shadowmap.data.human_hand import (
    ARTICULATION_JOINTS,
    BIGHAND_BONES,
    FINGER_RANGES,
    FINGERS,
    THUMB_PRONATION,
    THUMB_RANGES,
    HandParams,
    HumanHand,
    _frame_along,
    base_from_pose,
    finger_rest_direction,
    palm_layout,
)
from shadowmap.data.synthetic import random_rotations

K = {n: i for i, n in enumerate(BIGHAND_JOINTS)}
A = {n: i for i, n in enumerate(ARTICULATION_JOINTS)}


@pytest.fixture(scope="module")
def subjects():
    rng = np.random.default_rng(7)
    return [HumanHand()] + [HumanHand(HandParams.sample(rng)) for _ in range(3)]


def _angle(a, b):
    cos = np.sum(a * b, -1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.arccos(np.clip(cos, -1, 1))


_rotations = random_rotations


def test_urdf_is_clean_and_joint_limits_are_the_claimed_ranges(subjects):
    for h in subjects:
        assert h.model.geometry_warnings == []
        assert set(BIGHAND_JOINTS) <= set(h.model.link_names)
        lo, hi = h.articulation_lower, h.articulation_upper
        for f in FINGERS:
            for k, (a, b) in FINGER_RANGES.items():
                assert (lo[A[f"{f}_{k}"]], hi[A[f"{f}_{k}"]]) == pytest.approx((a, b))
        for k, (a, b) in THUMB_RANGES.items():
            assert (lo[A[f"T_{k}"]], hi[A[f"T_{k}"]]) == pytest.approx((a, b))


def test_keypoints_keep_the_claimed_bone_lengths_in_any_pose(subjects, rng):
    for h in subjects:
        art = poses.random_poses(rng, 200, poses.library())
        rot = _rotations(rng, 200)
        base = base_from_pose(rot, rng.uniform([-0.2, -0.2, 0.3], [0.2, 0.2, 0.8], (200, 3)))
        kp = h.keypoints(h.q(art, base))
        a, b = np.array(BIGHAND_BONES).T
        lengths = np.linalg.norm(kp[:, b] - kp[:, a], axis=-1)
        np.testing.assert_allclose(
            lengths, np.broadcast_to(h.bone_lengths_mm, lengths.shape), atol=1e-5
        )
    # Subjects differ in size, within the +-10 % (plus proportions) they claim.
    sizes = np.array([h.bone_lengths_mm.sum() for h in subjects])
    assert np.ptp(sizes) > 1.0 and np.all(np.abs(sizes / sizes[0] - 1) < 0.2)


def test_base_places_the_wrist_and_orientation(subjects, rng):
    h = subjects[0]
    rot = _rotations(rng, 50)
    t = rng.uniform(-0.3, 0.3, (50, 3)) + [0, 0, 0.6]
    q = h.q(np.zeros((50, 22)), base_from_pose(rot, t))
    np.testing.assert_allclose(h.keypoints(q)[:, K["Wrist"]], t * 1000, atol=1e-9)
    np.testing.assert_allclose(h.model.link_poses(q, "forearm")[:, 0, :3, :3], rot, atol=1e-9)


def _palm_frame(h, q):
    return h.model.link_poses(q, "Wrist")[..., 0, :, :]


def test_keypoints_obey_the_claimed_joint_ranges(subjects, rng):
    """Joint angles measured back from keypoints stay within the claimed ranges and coupling."""
    h = subjects[1]
    n = 2000
    art = poses.random_poses(rng, n, poses.library(h))
    q = h.q(art, [0, 0, 0.5, 0, 0, 0])
    kp = h.keypoints(q)
    tol = 1e-6
    lay = palm_layout(h.params)
    T = _palm_frame(h, q)
    for f in FINGERS:
        mcp, pip, dip, tip = (kp[:, K[f + j]] for j in ("MCP", "PIP", "DIP", "TIP"))
        a_pip, a_dip = _angle(pip - mcp, dip - pip), _angle(dip - pip, tip - dip)
        np.testing.assert_allclose(a_pip, art[:, A[f"{f}_pip"]], atol=1e-6)
        assert a_pip.max() <= FINGER_RANGES["pip"][1] + tol
        assert a_dip.max() <= FINGER_RANGES["dip"][1] + tol
        coupled = np.abs(a_dip - poses.DIP_PIP_RATIO * a_pip)
        assert coupled.max() <= poses.DIP_TOLERANCE + tol
        # MCP flexion and abduction, recovered in the finger's rest frame
        # (z along the straight finger, y dorsal): seg = Ry(abd) Rx(flex) z.
        seg = np.einsum("nji,nj->ni", T[:, :3, :3], pip - mcp)  # palm frame
        local = seg @ _frame_along(finger_rest_direction(lay, f))
        local /= np.linalg.norm(local, axis=1, keepdims=True)
        flex = np.arcsin(np.clip(-local[:, 1], -1, 1))
        abd = np.arctan2(local[:, 0], local[:, 2])
        lo, hi = FINGER_RANGES["mcp"]
        assert flex.min() >= lo - tol and flex.max() <= hi + tol
        np.testing.assert_allclose(flex, art[:, A[f"{f}_mcp"]], atol=1e-6)
        ok = flex < 1.5  # abduction is undefined with the finger at 90 deg
        lo, hi = FINGER_RANGES["abd"]
        assert abd[ok].min() >= lo - tol and abd[ok].max() <= hi + tol
        np.testing.assert_allclose(abd[ok], art[ok, A[f"{f}_abd"]], atol=1e-6)
    tpip, tdip, ttip = kp[:, K["TPIP"]], kp[:, K["TDIP"]], kp[:, K["TTIP"]]
    assert _angle(tdip - tpip, ttip - tdip).max() <= THUMB_RANGES["ip"][1] + tol
    assert _angle(tpip - kp[:, K["TMCP"]], tdip - tpip).max() <= THUMB_RANGES["mcp"][1] + tol


def test_thumb_opposition_pronates_the_metacarpal(subjects):
    h = subjects[0]
    art = np.zeros((2, 22))
    art[1, A["T_cmc_opp"]] = 0.8
    q = h.q(art, [0, 0, 0.5, 0, 0, 0])
    r_opp = h.model.link_poses(q, ["_Topp", "TMCP"])
    # TMCP turns about its own z by the coupled pronation angle.
    rel = np.linalg.inv(r_opp[1, 0]) @ r_opp[1, 1]
    assert np.arctan2(rel[1, 0], rel[0, 0]) == pytest.approx(THUMB_PRONATION * 0.8)


def test_pose_library_is_valid_and_distinct(subjects):
    h = subjects[0]
    lib = poses.library(h)
    assert set(poses.ASL_DIGITS) | set(poses.GRASPS) | {"open", "relaxed"} <= set(lib)
    arr = np.stack(list(lib.values()))
    assert poses.is_valid(arr).all()
    q = h.q(np.stack([lib[n] for n in poses.ASL_DIGITS]), [0, 0, 0.5, 0, 0, 0])
    kp = h.keypoints(q)
    kp -= kp[:, :1]
    # Every pair of digits differs somewhere by more than 2 cm.
    gap = np.linalg.norm(kp[:, None] - kp[None], axis=-1).max(-1)
    assert gap[~np.eye(10, dtype=bool)].min() > 20.0
    # Extended fingers reach further from the wrist than folded ones.
    reach = {n: np.linalg.norm(kp[i, [K[f + "TIP"] for f in FINGERS]], axis=-1)
             for i, n in enumerate(poses.ASL_DIGITS)}  # fmt: skip
    assert reach["asl_1"][0] > reach["asl_1"][1:].max() + 40
    assert reach["asl_5"].min() > reach["asl_0"].max()


TOUCHES = [("asl_0", "I"), ("asl_6", "P"), ("asl_7", "R"), ("asl_8", "M"), ("asl_9", "I"),
           ("pinch", "I")]  # fmt: skip


@pytest.mark.parametrize(("name", "finger"), TOUCHES)
def test_touch_poses_bring_the_thumb_to_the_fingertip(subjects, name, finger):
    for h in subjects[:2]:
        kp = h.keypoints(h.q(poses.library(h)[name], [0, 0, 0.5, 0, 0, 0]))
        d = np.linalg.norm(kp[K["TTIP"]] - kp[K[finger + "TIP"]])
        assert 5.0 < d < 20.0, (name, d)


def test_random_poses_cover_the_range_with_correlated_fingers(rng):
    p = poses.random_poses(rng, 5000)
    assert poses.is_valid(p).all()
    mcp = p[:, [A[f"{f}_mcp"] for f in FINGERS]]
    assert mcp.min() < 0.05 and mcp.max() > 1.3
    c = np.corrcoef(mcp.T)
    assert c[0, 1] > 0.3 and c[1, 2] > 0.3  # neighbours move together
    assert c[0, 1] > c[0, 3]  # more than distant fingers do
    # Deterministic for a seed.
    a = poses.random_poses(np.random.default_rng(3), 10)
    np.testing.assert_array_equal(a, poses.random_poses(np.random.default_rng(3), 10))


@pytest.mark.parametrize("rate", [30.0, 60.0])
def test_sequences_are_smooth_and_valid(rng, rate):
    seq = poses.pose_sequence(rng, 4.0, rate)
    assert seq.shape == (int(4 * rate), 22)
    assert poses.is_valid(seq).all()
    vel = np.diff(seq, axis=0) * rate
    assert np.abs(vel).max() < 6.0  # rad/s: a quick but human move
    acc = np.diff(vel, axis=0) * rate
    assert np.abs(acc).max() < 60.0
    named = poses.pose_sequence(rng, 3.0, rate, keyframes=["asl_1", "asl_2"])
    lib = poses.library()
    assert min(np.abs(named - lib["asl_2"]).max(1)) < 1e-9  # reaches the keyframe


def test_bad_arguments():
    with pytest.raises(ValueError, match="HandParams"):
        HandParams(scale=0.1)
    with pytest.raises(KeyError, match="unknown pose"):
        poses.template("asl_10")
    with pytest.raises(ValueError, match="rate"):
        poses.pose_sequence(np.random.default_rng(0), 1.0, 0.0)
    with pytest.raises(ValueError, match="articulation"):
        HumanHand().q(np.zeros(21), np.zeros(6))
