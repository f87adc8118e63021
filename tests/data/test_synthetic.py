"""The synthetic BigHand generator: viewpoints, determinism, rendering, format, retargeting."""

import numpy as np
import pytest

import shadowmap
from shadowmap.data import poses
from shadowmap.data.bighand import BIGHAND_JOINTS, BigHandReader
from shadowmap.data.synthetic import CLIP_FRAMES, CLIP_TURN_DEG, SyntheticHands, Viewpoints
from shadowmap.vision import DEFAULT_CROP, crop_from_keypoints

K = {n: i for i, n in enumerate(BIGHAND_JOINTS)}


@pytest.fixture(scope="module")
def gen():
    return SyntheticHands(seed=11, subjects=3)


def _link_poses(gen, gt, link):
    out = np.empty((len(gt.q), 4, 4))
    for s in np.unique(gt.subject):
        m = gt.subject == s
        out[m] = gen.hands[s].model.link_poses(gt.q[m], link)[:, 0]
    return out


def test_viewpoints_like_bighand(gen):
    gt = gen.ground_truth(0, 600)
    intr = gen.intrinsics
    z = gt.keypoints.mean(1)[:, 2]
    assert z.min() >= 300 - 1e-6 and z.max() <= 800 + 1e-6
    assert np.ptp(z) > 400
    u, v = gt.center[:, 0], gt.center[:, 1]
    assert u.min() >= intr.width * 0.15 - 1e-6 and u.max() <= intr.width * 0.85 + 1e-6
    assert np.ptp(u) > 0.5 * intr.width and np.ptp(v) > 0.5 * intr.height  # not always centred
    assert (gt.keypoints[..., 2] > 50).all()
    # Palm orientations: the palm normal (-y of the palm frame) points every way.
    T = _link_poses(gen, gt, "Wrist")
    normal = -T[:, :3, 1]
    assert normal[:, 2].min() < -0.9 and normal[:, 2].max() > 0.9  # palm and back to the camera
    assert np.abs(normal[:, 0]).max() > 0.9 and np.abs(normal[:, 1]).max() > 0.9
    # The forearm never points at the camera by more than the limit.
    fore = _link_poses(gen, gt, "forearm")
    assert (fore[:, 2, 2] <= gen.views.max_toward_camera + 1e-9).all()
    assert set(gt.subject) == {0, 1, 2}
    assert poses.is_valid(gt.pose).all()


def test_deterministic_per_seed_and_chunking(gen):
    a = gen.ground_truth(250, 20)
    b = SyntheticHands(seed=11, subjects=3).ground_truth(240, 40)
    np.testing.assert_array_equal(a.keypoints, b.keypoints[10:30])
    np.testing.assert_array_equal(a.subject, b.subject[10:30])
    c = SyntheticHands(seed=12, subjects=3).ground_truth(250, 20)
    assert not np.allclose(a.keypoints, c.keypoints)


def test_bad_arguments(gen):
    with pytest.raises(ValueError, match="count"):
        gen.ground_truth(0, 0)
    with pytest.raises(ValueError, match="Viewpoints"):
        Viewpoints(depth_mm=(800, 300))
    with pytest.raises(ValueError, match="clutter"):
        SyntheticHands(clutter=2.0)
    with pytest.raises(ValueError, match="motion"):
        SyntheticHands(motion="walk")


def test_sequences_are_continuous_clips_one_per_block():
    gen = SyntheticHands(seed=5, subjects=3, motion="sequences")
    gt = gen.ground_truth(0, 3 * CLIP_FRAMES)
    kp_step = np.linalg.norm(np.diff(gt.keypoints, axis=0), axis=-1).max(-1)
    pose_step = np.abs(np.diff(gt.pose, axis=0)).max(-1)
    inside = np.arange(len(kp_step)) % CLIP_FRAMES != CLIP_FRAMES - 1
    assert kp_step[inside].max() < 40.0  # mm per frame at 30 Hz: quick fingers, no jumps
    assert pose_step[inside].max() < 0.3  # rad per frame
    assert np.median(kp_step[inside]) < 5.0
    assert (kp_step[~inside] > 2 * kp_step[inside].max()).all()  # a new clip starts elsewhere
    for b in range(3):
        clip = slice(b * CLIP_FRAMES, (b + 1) * CLIP_FRAMES)
        assert len(set(gt.subject[clip])) == 1
        fore = _link_poses(gen, gen.ground_truth(b * CLIP_FRAMES, CLIP_FRAMES), "forearm")
        assert (fore[:, 2, 2] <= gen.views.max_toward_camera + 1e-9).all()
        turn = np.arccos(np.clip((np.trace(fore[0, :3, :3].T @ fore[-1, :3, :3]) - 1) / 2, -1, 1))
        assert CLIP_TURN_DEG[0] - 1e-6 <= np.rad2deg(turn) <= CLIP_TURN_DEG[1] + 1e-6
    u, v, z = gt.center.T
    assert u.min() >= 0.15 * gen.intrinsics.width - 1e-6 and u.max() <= 0.85 * gen.intrinsics.width
    assert z.min() >= 300 - 1e-6 and z.max() <= 800 + 1e-6
    assert poses.is_valid(gt.pose).all()
    iid = SyntheticHands(seed=5, subjects=3).ground_truth(0, CLIP_FRAMES)
    assert np.median(np.linalg.norm(np.diff(iid.keypoints, axis=0), axis=-1).max(-1)) > 50.0


def test_sequences_do_not_depend_on_chunking():
    whole = SyntheticHands(seed=6, subjects=2, motion="sequences").ground_truth(0, 2 * CLIP_FRAMES)
    fresh = SyntheticHands(seed=6, subjects=2, motion="sequences")
    parts = [fresh.ground_truth(s, c) for s, c in ((300, 100), (0, 7), (7, 293), (400, 112))]
    got = np.concatenate([p.keypoints for p in sorted(parts, key=lambda p: p.index[0])])
    np.testing.assert_array_equal(got, whole.keypoints)
    other = SyntheticHands(seed=7, subjects=2, motion="sequences").ground_truth(0, 16)
    assert not np.allclose(other.keypoints, whole.keypoints[:16])


@pytest.mark.parametrize("clutter", [0.0, 1.0])
def test_frames_are_bighand_format_and_keypoints_land_on_the_hand(clutter):
    gen = SyntheticHands(seed=3, subjects=2, noise=None, clutter=clutter)
    fr = gen.frames(0, 24)
    assert fr.depth.shape == (24, 480, 640) and fr.depth.dtype == np.uint16
    assert fr.keypoints.shape == (24, 21, 3)
    uvz = gen.intrinsics.project(fr.keypoints)
    hits = 0
    for d, p in zip(fr.depth.astype(np.float64), uvz, strict=True):
        for u, v, z in p:
            iu, iv = int(round(u)), int(round(v))
            if not (1 <= iu < 639 and 1 <= iv < 479):
                continue
            win = d[iv - 1 : iv + 2, iu - 1 : iu + 2]
            # On the hand, and the surface is not behind the joint centre.
            hits += bool((win > 0).any() and win[win > 0].min() <= z + 2.0)
    inside = (
        (uvz[..., 0] >= 1) & (uvz[..., 0] < 639) & (uvz[..., 1] >= 1) & (uvz[..., 1] < 479)
    ).sum()
    assert hits >= 0.98 * inside
    # Nothing lies between the camera and the hand: hand pixels at hand depths.
    hand = fr.depth[fr.depth > 0]
    assert hand.min() > 150
    if clutter:
        assert (fr.depth > 0).mean() > 0.5  # body and table fill the background
        bare = SyntheticHands(seed=3, subjects=2, noise=None).frames(0, 24).depth
        # Never in front of the hand (the forearm may reach into the body plane).
        hand_px = (bare > 0) & (bare <= fr.keypoints[..., 2].max(1)[:, None, None] + 30)
        np.testing.assert_array_equal(fr.depth[hand_px], bare[hand_px])


def test_noise_changes_depth_by_the_model_and_keeps_ground_truth():
    clean = SyntheticHands(seed=5, subjects=1, noise=None).frames(0, 4)
    noisy = SyntheticHands(seed=5, subjects=1).frames(0, 4)
    np.testing.assert_array_equal(clean.keypoints, noisy.keypoints)
    both = (clean.depth > 0) & (noisy.depth > 0)
    diff = noisy.depth[both].astype(float) - clean.depth[both]
    inner = np.abs(diff) < 20  # away from jittered silhouettes
    assert inner.mean() > 0.9
    assert 0.8 < np.std(diff[inner]) < 4.0  # ~1.2-1.8 mm axial + quantisation + mm rounding
    assert ((clean.depth > 0) & (noisy.depth == 0)).any()  # edge dropouts


def test_crop_fast_path_matches_cropping_the_full_frame():
    gen = SyntheticHands(seed=8, subjects=2, noise=None)
    full = gen.frames(0, 6)
    crops = gen.crops(0, 6)
    assert crops.depth.shape == (6, DEFAULT_CROP.size, DEFAULT_CROP.size)
    np.testing.assert_allclose(crops.center, full.center)
    for d, kp, c in zip(full.depth, full.keypoints, crops.depth, strict=True):
        ref, _, _ = crop_from_keypoints(d.astype(np.float32), kp, gen.intrinsics)
        a, b = ref > 0, c > 0
        iou = (a & b).sum() / max((a | b).sum(), 1)
        assert iou > 0.85
        assert np.median(np.abs(ref[a & b] - c[a & b])) < 2.0


def test_written_folder_reads_back(tmp_path):
    gen = SyntheticHands(seed=2, subjects=2)
    gen.write(tmp_path, 5, chunk=2)
    frames = list(BigHandReader(tmp_path).iter_with_depth())
    assert len(frames) == 5
    ref = gen.frames(0, 5)
    for fr, d in frames:
        j = int(np.argmin(np.abs(ref.keypoints - fr.keypoints).max(axis=(1, 2))))
        np.testing.assert_allclose(fr.keypoints, ref.keypoints[j], atol=1e-4)
        np.testing.assert_array_equal(d, ref.depth[j])
        assert fr.subject == ref.subject[j]


def _frontal(gen, names):
    hand = gen.hands[0]
    lib = gen.libraries[0]
    rot = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # palm facing the camera
    from shadowmap.data.human_hand import base_from_pose

    base = base_from_pose(rot, [0.0, 0.08, 0.5])
    return hand.keypoints(hand.q(np.stack([lib[n] for n in names]), base))


def test_asl_digits_retarget_to_distinct_robot_poses_with_flexion_order(gen):
    names = list(poses.ASL_DIGITS)
    kp = _frontal(gen, names)
    q = np.asarray(shadowmap.retarget(kp))
    assert q.shape == (10, 24) and np.isfinite(q).all()
    diff = np.abs(q[:, None] - q[None]).max(-1)
    assert diff[~np.eye(10, dtype=bool)].min() > 0.15
    art = np.stack([gen.libraries[0][n] for n in names])
    from shadowmap.data.human_hand import ARTICULATION_JOINTS as AJ

    for human, robot in zip("IMRP", ("FF", "MF", "RF", "LF"), strict=True):
        h = art[:, AJ.index(f"{human}_mcp")] + art[:, AJ.index(f"{human}_pip")]
        r = (
            q[:, shadowmap.JOINT_NAMES.index(f"{robot}J3")]
            + q[:, shadowmap.JOINT_NAMES.index(f"{robot}J2")]
        )
        # Wherever one digit folds a finger clearly more than another, so does the robot.
        clear = h[:, None] - h[None] > 0.5
        assert ((r[:, None] - r[None])[clear] > 0.3).all(), robot
        assert np.corrcoef(h, r)[0, 1] > 0.9, robot


def test_sequence_is_smooth_and_rendered():
    gen = SyntheticHands(seed=4, subjects=2)
    clip = gen.sequence(2.0, 30.0, subject=1)
    assert clip.depth.shape == (60, 480, 640) and (clip.subject == 1).all()
    step = np.linalg.norm(np.diff(clip.keypoints, axis=0), axis=-1).max()
    assert step < 40.0  # mm per frame at 30 Hz: a quick hand, not a jump
    assert (clip.depth > 0).sum(axis=(1, 2)).min() > 1000


def test_synth_cli_writes_a_bighand_folder(tmp_path, capsys):
    from shadowmap.cli import main

    assert main(["synth", "--out", str(tmp_path), "--frames", "3", "--subjects", "2"]) == 0
    assert "wrote 3 frames" in capsys.readouterr().out
    reader = BigHandReader(tmp_path)
    assert len(reader) == 3 and {f.subject for f in reader} <= {0, 1}


def test_depth_located_crops_match_locating_in_the_full_frame():
    """The dataset's crops centre where the teleop loop would (from depth alone)."""
    from shadowmap.vision import crop_depth, locate_hand

    gen = SyntheticHands(seed=3, subjects=2, noise=None)
    full = gen.frames(0, 6)
    fast = gen.crops(0, 6, center="depth")
    for j in range(6):
        c = locate_hand(full.depth[j].astype(np.float32), gen.intrinsics)
        assert c is not None and np.isfinite(fast.center[j]).all()
        np.testing.assert_allclose(fast.center[j, :2], c[:2], atol=3.0)  # pixels
        assert abs(fast.center[j, 2] - c[2]) < 6.0  # mm
        ref = crop_depth(full.depth[j].astype(np.float32), c, gen.intrinsics)[0]
        hand = (ref > 0) & (fast.depth[j] > 0)
        assert hand.sum() > 0.8 * (ref > 0).sum()
        assert np.median(np.abs(ref[hand] - fast.depth[j][hand])) < 3.0


def test_depth_located_centre_finds_the_hand_not_the_forearm():
    """With the forearm in view, the located centre sits on the hand."""
    gen = SyntheticHands(seed=5)
    f = gen.crops(0, 200, center="depth")
    from shadowmap.vision import keypoint_center

    err = np.linalg.norm(
        gen.intrinsics.back_project(f.center) - keypoint_center(f.keypoints), axis=1
    )
    err = np.where(np.isfinite(err), err, np.inf)
    # Before the hand-end step: median 55 mm, 42 % over 60 mm (half the cube is 125).
    assert np.median(err) < 35.0
    assert np.mean(err > 60.0) < 0.1
