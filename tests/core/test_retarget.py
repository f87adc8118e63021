"""Retargeting: round trips, human-like input, collisions, options, bad input."""

import os
import subprocess
import sys

import numpy as np
import pytest

import shadowmap
from shadowmap import JOINT_NAMES, Retargeter, RetargetOptions, ShadowmapError

TIPS = ["fftip", "mftip", "rftip", "lftip", "thtip"]
J1 = [JOINT_NAMES.index(f"{f}J1") for f in ("FF", "MF", "RF", "LF", "TH")]
J2 = [JOINT_NAMES.index(f"{f}J2") for f in ("FF", "MF", "RF", "LF", "TH")]
WRIST = [0, 1]


@pytest.fixture(scope="module")
def r():
    return Retargeter()


def random_free(hand, rng, n, distal=None):
    """Random configurations (wrist 0) clear of collision by 1 mm: FF-LF J1 = J2 and
    THJ1 0.3491 as the default coupled mapping has them, or every J1 at ``distal``."""
    out = []
    while len(out) < n:
        q = rng.uniform(hand.lower, hand.upper)
        q[WRIST] = 0.0
        if distal is None:
            q[J1[:4]] = q[J2[:4]]
            q[J1[4]] = 0.3491
        else:
            q[J1] = distal
        if hand.min_distance(q) > 1e-3:
            out.append(q)
    return np.array(out)


def tip_error(hand, q, truth):
    return np.linalg.norm(hand.link_positions(q, TIPS) - hand.link_positions(truth, TIPS), axis=-1)


def fk_goals(hand, q):
    """The default goals of a configuration, as `solve` targets in the palm frame."""
    targets = {}
    for f in ("ff", "mf", "rf", "lf", "th"):
        tip, pip = hand.link_positions(q, [f"{f}tip", f"{f}middle"], frame="palm")
        prox = hand.link_poses(q, f"{f}proximal", frame="palm")[0]
        targets[f"{f}tip"] = tip
        targets[f"{f}middle"] = {"position": pip, "weight": 0.2}
        targets[f"{f}proximal"] = {"direction": prox[:3, 2]}
    targets["thdistal"] = {"direction": hand.link_poses(q, "thdistal", frame="palm")[0][:3, 2]}
    return targets


def rot(rx, ry, rz):
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    rxm = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rym = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rzm = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rzm @ rym @ rxm


CAM_R, CAM_T = rot(2.6, -0.3, 0.7), np.array([20.0, -35.0, 520.0])


def to_camera(kp_palm_mm):
    return kp_palm_mm @ CAM_R.T + CAM_T


def test_cold_round_trip_on_reachable_targets(hand, r, rng):
    errs = []
    for truth in random_free(hand, rng, 40):
        r.reset()
        q, d = r.solve(fk_goals(hand, truth), return_diagnostics=True)
        assert np.all((q >= hand.lower) & (q <= hand.upper)) and bool(d.collision_free)
        errs.append(tip_error(hand, q, truth))
    errs = np.concatenate(errs)
    assert errs.mean() < 5e-4 and errs.max() < 2e-3, (errs.mean(), errs.max())


def smooth_trajectory(hand, rng, keys=4, per=30, distal=None):
    k = random_free(hand, rng, keys, distal)
    t = np.linspace(0, 1, per, endpoint=False)[:, None]
    return np.concatenate([a + t * (b - a) for a, b in zip(k[:-1], k[1:], strict=True)])


def test_warm_trajectory_from_keypoints(hand, rng):
    r = Retargeter()
    truth = smooth_trajectory(hand, rng)
    kp = to_camera(r.robot_keypoints(truth))
    free = hand.min_distance(truth) >= 0
    q = np.array([r.retarget(k) for k in kp])
    assert np.all(hand.min_distance(q) >= -5e-4)
    err = tip_error(hand, q[free], truth[free])
    assert err.mean() < 1e-4, err.mean()
    # The batch call agrees with the stream (one chunk, same warm starts).
    r.reset()
    np.testing.assert_allclose(r.retarget(kp), q, atol=1e-9)


def test_robot_keypoints_reproduce_the_pose(hand, r, rng):
    for truth in random_free(hand, rng, 10):
        r.reset()
        q = r.retarget(to_camera(r.robot_keypoints(truth)))
        assert np.abs(q - truth).max() < 0.05
        assert tip_error(hand, q, truth).max() < 2e-3


def test_handedness_thumb_side_is_robot_plus_x(hand, r, rng):
    truth = random_free(hand, rng, 1)[0]
    kp = r.robot_keypoints(truth) + [0, 0, 500.0]
    left = kp * [-1, 1, 1]
    wrong = tip_error(hand, shadowmap.retarget(left), truth).max()
    right = tip_error(hand, shadowmap.retarget(left, mirror=True), truth).max()
    assert right < 2e-3 < 1e-2 < wrong
    # The thumb tip of the result is on the palm frame's +x side, as the input's.
    q = shadowmap.retarget(kp)
    assert hand.link_positions(q, "thtip", frame="palm")[0, 0] > 0


def humanlike(hand, r, truth, rng, noise=0.0):
    """Robot keypoints made human: other bone lengths, thumb, index and
    little MCPs elsewhere, sensor noise (mm). (The middle and ring MCPs
    define the wrist frame: moving them out of the palm plane tilts it.)"""
    kp = r.robot_keypoints(truth)
    fingers = [[1, 6, 7, 8], [2, 9, 10, 11], [3, 12, 13, 14], [4, 15, 16, 17], [5, 18, 19, 20]]
    scale = [1.15, 0.9, 1.1, 0.85, 0.95]
    shift = [[-3, 4, -6], [2, 3, 5], [0, 0, 0], [0, 0, 0], [-2, -4, -7]]
    out = kp.copy()
    for f, s, d in zip(fingers, scale, shift, strict=True):
        base = kp[..., [f[0]], :] + d
        out[..., f, :] = base + (kp[..., f, :] - kp[..., [f[0]], :]) * s
    return to_camera(out + rng.normal(0, noise, out.shape) if noise else out)


def test_humanlike_input_is_safe_and_stable(hand, rng):
    r = Retargeter()
    truth = smooth_trajectory(hand, rng, keys=5, distal=0.3491)
    q = r.retarget(humanlike(hand, r, truth, rng))
    assert np.all(np.isfinite(q)) and np.all((q >= hand.lower) & (q <= hand.upper))
    assert np.all(hand.min_distance(q) >= -5e-4)
    # No jumps between neighbouring frames beyond what the input itself does.
    step_in = np.abs(np.diff(truth, axis=0)).max()
    assert np.abs(np.diff(q, axis=0)).max() < 3 * step_in + 0.02
    # Half a millimetre of sensor noise moves the answer a little.
    r.reset()
    noisy = r.retarget(humanlike(hand, r, truth, rng, noise=0.5))
    assert np.median(np.abs(noisy - q)) < 0.02
    moved = tip_error(hand, noisy, q)
    assert np.median(moved) < 3e-3 and moved.max() < 1e-2


def test_colliding_poses_come_out_separated(hand):
    r = Retargeter()
    crossed = np.clip(np.zeros(24), hand.lower, hand.upper)
    crossed[J1] = 0.3491
    for name, v in dict(FFJ4=0.349, MFJ4=-0.349, FFJ3=0.3, MFJ3=0.3).items():
        crossed[JOINT_NAMES.index(name)] = v
    thumb = crossed.copy()
    thumb[[JOINT_NAMES.index(n) for n in ("THJ5", "THJ2")]] = [0.5, 0.69]
    thumb[JOINT_NAMES.index("THJ1")] = 0.3491
    for truth in (crossed, thumb):
        assert hand.min_distance(truth) < -3e-3
        kp = to_camera(r.robot_keypoints(truth))
        free = shadowmap.retarget(kp, return_diagnostics=True)
        loose = shadowmap.retarget(kp, collision=False, return_diagnostics=True)
        assert bool(free[1].collision_free) and hand.min_distance(free[0]) >= -5e-4
        assert not bool(loose[1].collision_free) and hand.min_distance(loose[0]) < -3e-3


def test_distal_modes(hand, rng):
    truth = random_free(hand, rng, 3)
    for mode in ("fixed", "coupled", "free"):
        r = Retargeter(distal=mode, distal_angle=0.2)
        t = truth.copy()
        if mode == "fixed":
            t[:, J1] = 0.2
        elif mode == "coupled":
            t[:, J1[:4]] = t[:, J2[:4]]
            t[:, J1[4]] = 0.2
        q = r.retarget(to_camera(r.robot_keypoints(t)))
        if mode == "fixed":
            np.testing.assert_array_equal(q[:, J1], 0.2)
        if mode == "coupled":
            np.testing.assert_allclose(q[:, J1[:4]], q[:, J2[:4]], atol=1e-12)
            np.testing.assert_array_equal(q[:, J1[4]], 0.2)
        assert tip_error(hand, q, t).max() < 2e-3, mode


def test_options_are_typed_and_checked():
    o = RetargetOptions()
    assert o.distal == "coupled" and o.distal_angle == pytest.approx(0.3491)
    assert o.tip_weight == 1.0 and o.pip_weight == 0.2 and o.direction_weight == 0.2
    with pytest.raises(TypeError, match="unknown retargeting option"):
        Retargeter(tip_wieght=1.0)
    with pytest.raises(ShadowmapError, match="distal"):
        Retargeter(distal="stiff")
    with pytest.raises(ShadowmapError, match="coupling_ratio"):
        Retargeter(coupling_ratio=1.5)
    with pytest.raises(ShadowmapError, match="WRJ2"):
        Retargeter(wrist=(2.0, 0.0))


def test_bad_keypoints(hand, r, rng):
    good = to_camera(r.robot_keypoints(random_free(hand, rng, 1)[0]))
    cases = []
    nan = good.copy()
    nan[11, 2] = np.nan
    cases.append((nan, r"NaN or inf at index \[11, 2\]"))
    cases.append((good[:20], "expected 21 keypoints"))
    cases.append((good[:, :2], r"expected shape \(21, 3\)"))
    cases.append((good / 1000, "metres"))
    flat = good.copy()
    flat[4] = flat[0] + 0.5 * (flat[3] - flat[0])
    cases.append((flat, "collinear"))
    same = good.copy()
    same[3] = same[0]
    cases.append((same, "coincide"))
    bone = good.copy()
    bone[10] = bone[9]
    cases.append((bone, "IPIP-IDIP"))
    for kp, msg in cases:
        with pytest.raises(ShadowmapError, match=msg):
            r.retarget(kp)
    batch = np.stack([good, good, good * 1e-3, good])
    with pytest.raises(ShadowmapError, match="frame 2: implausible scale"):
        r.retarget(batch)
    with pytest.raises(ShadowmapError, match="unknown link 'fftop'"):
        r.solve({"fftop": [0, 0, 0.1]})
    with pytest.raises(ValueError, match="shape"):
        r.solve({"fftip": [0, 0]})


def test_make_safe(hand, r):
    q = np.zeros(24)
    q[JOINT_NAMES.index("FFJ4")], q[JOINT_NAMES.index("MFJ4")] = 0.349, -0.349
    q[JOINT_NAMES.index("THJ4")] = 5.0
    safe, ok = r.make_safe(q)
    assert ok and hand.min_distance(safe) >= -5e-4
    assert np.all((safe >= hand.lower) & (safe <= hand.upper))
    free = np.clip(np.zeros(24), hand.lower, hand.upper)
    same, ok = r.make_safe(free)
    assert ok and np.array_equal(same, free)
    qs, oks = r.make_safe(np.stack([q, free]))
    assert qs.shape == (2, 24) and oks.tolist() == [True, True]


def test_function_form_and_previous(hand, r, rng):
    truth = random_free(hand, rng, 2)
    kp = to_camera(r.robot_keypoints(truth))
    q = shadowmap.retarget(kp[0], previous=truth[0])
    assert np.abs(q - truth[0]).max() < 1e-6
    assert shadowmap.retarget(kp).shape == (2, 24)
    q, d = shadowmap.retarget(kp, return_diagnostics=True)
    assert d.residuals.shape == (2, len(d.goal_names)) and d.collision_free.all()


def test_batches_do_not_depend_on_thread_count(hand, rng, tmp_path):
    r = Retargeter()
    kp = to_camera(r.robot_keypoints(smooth_trajectory(hand, rng, keys=4, per=100)))
    np.save(tmp_path / "kp.npy", kp)
    code = (
        "import numpy as np, shadowmap, sys; "
        f"np.save(sys.argv[1], shadowmap.retarget(np.load({str(tmp_path / 'kp.npy')!r})))"
    )
    outs = []
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        path = tmp_path / f"q{threads}.npy"
        subprocess.run([sys.executable, "-c", code, str(path)], env=env, check=True)
        outs.append(np.load(path))
    assert kp.shape[0] > 256  # spans several chunks
    np.testing.assert_array_equal(outs[0], outs[1])


def test_fitted_palm_frame_maps_the_robot_onto_itself(hand, r, rng):
    truth = random_free(hand, rng, 20)
    palm = r.robot_keypoints(truth)
    for frame in ("fit", "paper"):
        got = Retargeter(palm_frame=frame).palm_keypoints(to_camera(palm))
        # Same points, wrist at the origin; the palm frame is the robot's own.
        fingers = [2, 3, 4]  # IMCP, MMCP, RMCP are rigid with the palm
        np.testing.assert_allclose(got[:, fingers], palm[:, fingers], atol=1e-6)
        np.testing.assert_allclose(got, palm, atol=1e-6)


def test_fitted_palm_frame_is_far_less_noise_sensitive_than_the_papers(hand):
    from shadowmap.data.synthetic import SyntheticHands

    kp = SyntheticHands(seed=5, noise=None).ground_truth(0, 300).keypoints
    noisy = kp + np.random.default_rng(0).normal(0.0, 0.5, kp.shape)
    moved = {}
    for frame in ("fit", "paper"):
        rt = Retargeter(palm_frame=frame)
        q0, q1 = rt.retarget(kp, independent=True), rt.retarget(noisy, independent=True)
        moved[frame] = (np.abs(q1 - q0).max(axis=1) > 0.1).mean()
    # Measured on 1,500 frames (studies/label_stability.py): 4.7 % against 18.7 %.
    assert moved["fit"] < 0.5 * moved["paper"], moved


def test_independent_labels_depend_on_their_own_frame_only(hand):
    from shadowmap.data.synthetic import SyntheticHands

    kp = SyntheticHands(seed=2, noise=None).ground_truth(0, 40).keypoints
    r = Retargeter()
    q = r.retarget(kp, independent=True)
    perm = np.random.default_rng(1).permutation(len(kp))
    np.testing.assert_array_equal(r.retarget(kp[perm], independent=True), q[perm])
    # Each equals a cold solve of that frame alone, and the stream keeps its warm start.
    r.previous = q[3]
    for i in (0, 17):
        np.testing.assert_array_equal(r.retarget(kp[i : i + 1], independent=True)[0], q[i])
        np.testing.assert_array_equal(r.retarget(kp[i], independent=True), q[i])
    np.testing.assert_array_equal(r.previous, q[3])
    cold = Retargeter()
    np.testing.assert_array_equal(cold.retarget(kp[5]), q[5])


def test_palm_frame_option_is_checked():
    assert RetargetOptions().palm_frame == "fit"
    with pytest.raises(ShadowmapError, match="palm_frame"):
        Retargeter(palm_frame="wrist")


def test_goal_sets_solve_as_the_dict_form_does(hand, rng):
    truth = random_free(hand, rng, 5, distal=0.3491)
    links = TIPS + ["ffmiddle", "thmiddle"]
    a, b = Retargeter(hand, distal="free"), Retargeter(hand, distal="free")
    gs = a.goals([*links, ("ffproximal", "direction")])
    assert gs.names == [*links, "ffproximal_dir"] and len(gs) == 8
    for q in truth:
        pts = hand.link_positions(q, links, frame="palm")
        axis = hand.link_poses(q, "ffproximal", frame="palm")[0][:3, 2]
        qa, da = a.solve(gs, np.vstack([pts, axis]), return_diagnostics=True)
        targets = dict(zip(links, pts, strict=True))
        targets["ffproximal"] = {"direction": axis}
        qb, db = b.solve(targets, return_diagnostics=True)
        np.testing.assert_array_equal(qa, qb)
        np.testing.assert_array_equal(da.residuals, db.residuals)
        assert da.goal_names == db.goal_names
    root = a.solve(gs, np.vstack([hand.link_positions(truth[0], links), axis]), "root")
    assert root.shape == (24,)


def test_goal_sets_reject_bad_input(hand):
    r = Retargeter(hand)
    gs = r.goals(["fftip", ("thdistal", "direction", 0.5)])
    with pytest.raises(ShadowmapError, match="unknown link 'fftop'"):
        r.goals(["fftop"])
    with pytest.raises(ShadowmapError, match="must be positive"):
        r.goals([("fftip", "position", 0.0)])
    with pytest.raises(ShadowmapError, match="at least one goal"):
        r.goals([])
    with pytest.raises(ValueError, match="kind must be"):
        r.goals([("fftip", "orientation")])
    with pytest.raises(ShadowmapError, match=r"2 goals need shape \(2, 3\)"):
        r.solve(gs, np.zeros((3, 3)))
    with pytest.raises(ShadowmapError, match="direction of goal 1 .thdistal_dir. is zero"):
        r.solve(gs, np.zeros((2, 3)))
    with pytest.raises(ShadowmapError, match="NaN or inf"):
        r.solve(gs, [[np.nan, 0, 0], [0, 0, 1]])
    with pytest.raises(ShadowmapError, match="another Retargeter"):
        Retargeter(hand).solve(gs, [[0, 0, 0.1], [0, 0, 1]])
    with pytest.raises(ShadowmapError, match="frame"):
        r.solve(gs, [[0, 0, 0.1], [0, 0, 1]], "world")
    # Any real array layout is read (int, non-contiguous), same as float64.
    t = np.array([[0, 0, 0.1, 9], [0, 0, 1, 9]])[:, :3]
    q1 = r.solve(gs, t)
    r.reset()
    assert np.array_equal(q1, r.solve(gs, np.ascontiguousarray(t)))


def test_warm_human_clip_matches_cold_solves():
    """A smooth human clip (unreachable targets): the warm stream, which
    searches restarts only now and then, lands where cold solves with
    restarts do, and flags the same frames."""
    from shadowmap.data.synthetic import SyntheticHands

    kp = SyntheticHands(seed=3).sequence(8.0, 30.0).keypoints
    r = Retargeter()
    tips = [i for i, n in enumerate(r.goal_names) if n.endswith("_tip")]
    warm = [r.retarget(k, return_diagnostics=True) for k in kp]
    cold_q, cold = r.retarget(kp, return_diagnostics=True, independent=True)
    res = np.array([d.residuals[tips] for _, d in warm])
    assert np.abs(res - cold.residuals[:, tips]).max() < 5e-5  # 0.05 mm
    assert np.abs(np.array([q for q, _ in warm]) - cold_q).max() < 0.02
    assert [bool(d.collision_free) for _, d in warm] == cold.collision_free.tolist()
    # The same frame again: the warm answer stays put.
    q0, _ = warm[-1]
    again = r.retarget(kp[-1])
    assert np.abs(again - q0).max() < 1e-3


def test_the_options_dataclass_has_the_cores_fields():
    import dataclasses

    from shadowmap import _core

    fields = {f.name: f.default for f in dataclasses.fields(RetargetOptions)}
    assert fields == _core.retarget_defaults()
    with pytest.raises(ShadowmapError, match="option anchor: expected one of 'knuckle', 'wrist'"):
        Retargeter(anchor="elbow")
    with pytest.raises(ShadowmapError, match="option restarts: expected a non-negative integer"):
        Retargeter(restarts=-1)
    with pytest.raises(ShadowmapError, match=r"option wrist: expected two real numbers"):
        Retargeter(wrist=0.0)


def test_diagnostics_are_a_frozen_dataclass_with_every_field(hand, r, rng):
    import dataclasses

    kp = r.robot_keypoints(random_free(hand, rng, 1)[0]) + [0, 0, 500.0]
    _, d = r.retarget(kp, True)
    assert isinstance(d, shadowmap.RetargetDiagnostics)
    names = [f.name for f in dataclasses.fields(d)]
    assert set(vars(d)) == set(names)
    assert d.goal_names == tuple(r.goal_names) and len(d.residuals) == len(d.goal_names)
    assert d.iterations.shape == () and d.collision_free.dtype == np.bool_
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.cost = 0.0
    # One tuple of names for the stream, not a new one per frame.
    _, again = r.retarget(kp, True)
    assert again.goal_names is d.goal_names
    _, batch = r.retarget(np.stack([kp, kp]), True)
    assert batch.residuals.shape == (2, len(d.goal_names)) and batch.cost.shape == (2,)
