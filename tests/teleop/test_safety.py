"""The safety guard: whatever the network says, every command is safe."""

import numpy as np
import pytest

from shadowmap.teleop import (
    Command,
    JointLimits,
    OneEuroFilter,
    SafetyGuard,
    VelocityLimiter,
    command_violations,
    make_guard,
)
from tests.support.teleop import BallCollision, colliding_pose, guard, limits, real_collision


def run_guard(g: SafetyGuard, outputs, rng, dt=1 / 60):
    """Feeds outputs at jittered times (some repeated), returns the emitted commands."""
    t = 10.0
    cmds = [Command(0, t, 0.0, g.reset(t).q, g.limits.names, "hold")]
    for i, q in enumerate(outputs):
        t += 0.0 if i % 17 == 5 else dt * rng.uniform(0.5, 1.5)
        v = g.step(q, t)
        cmds.append(Command(i + 1, t, 0.0, v.q, g.limits.names, v.status, v.reason))
    return cmds


def check(cmds, g, margin=0.0):
    for a, b in zip(cmds, cmds[1:], strict=False):
        bad = command_violations(
            b.q, a.q, b.t - a.t, g.limits, g.velocity.vmax, g.collision, margin
        )
        assert not bad, f"command {b.seq} ({b.status} {b.reason}): {bad}"


def adversarial(lim: JointLimits, bad_pose, rng, n=400):
    # first a long push into the colliding region (the limited speed needs time to get there)
    out = [bad_pose + rng.normal(0, 0.02, lim.dof) for _ in range(n // 3)]
    for i in range(n):
        k = i % 8
        if k == 0:
            q = np.full(lim.dof, np.nan)
        elif k == 1:
            q = rng.uniform(lim.lower, lim.upper)
            q[rng.integers(lim.dof)] = np.inf
        elif k == 2:
            q = rng.normal(0, 1e30, lim.dof)
        elif k == 3:
            q = bad_pose + rng.normal(0, 0.05, lim.dof)  # colliding
        elif k == 4:
            q = rng.uniform(-10, 10, lim.dof)  # noise far outside the limits
        elif k == 5:
            q = lim.upper if i % 16 < 8 else lim.lower  # extremes: max speed demand
        elif k == 6:
            q = rng.uniform(-1, 1, 3)  # wrong shape
        else:
            q = bad_pose.copy()
        out.append(q)
    return out


@pytest.mark.parametrize("project", [True, False])
def test_adversarial_outputs_never_unsafe(project, rng):
    lim = limits()
    bad = colliding_pose(lim)
    g = guard(lim, BallCollision(bad, project=project))
    cmds = run_guard(g, adversarial(lim, bad, rng), rng)
    check(cmds, g)
    statuses = {c.status for c in cmds}
    assert "hold" in statuses and ("projected" in statuses or "backed-off" in statuses)
    assert all(np.isfinite(c.q).all() for c in cmds)


def test_adversarial_with_the_core_checker(hand, rng):
    col = real_collision(hand)
    assert col is not None, "the core's self-collision check must be available"
    lim = limits(hand)
    # colliding poses of the real hand: full abduction towards each other
    bad = np.zeros(lim.dof)
    for n, v in (("FFJ4", -0.349), ("MFJ4", 0.349), ("RFJ4", -0.349), ("LFJ4", 0.349)):
        bad[lim.names.index(n)] = v
    assert hand.min_distance(bad) < -0.01  # really colliding: 20 mm interpenetration
    g = SafetyGuard(lim, col, smoothing=OneEuroFilter())
    # and random in-limit poses, most of which collide somewhere
    noise = list(rng.uniform(lim.lower, lim.upper, (150, lim.dof)).repeat(4, axis=0))
    cmds = run_guard(g, adversarial(lim, bad, rng, 200) + noise, rng)
    check(cmds, g)
    statuses = {c.status for c in cmds}
    assert {"projected", "hold"} <= statuses, statuses  # make_safe was used, and holds happened


def test_in_range_outputs_pass_through_unchanged(rng):
    lim = limits()
    g = guard(lim, BallCollision(colliding_pose(lim)), smoothing=False)
    g.reset(0.0)
    q = lim.project(rng.uniform(lim.lower, lim.upper) * 0.1)  # within vmax * max_dt of home
    v = g.step(q, 0.1)
    assert v.status == "ok"
    np.testing.assert_allclose(v.q, q)


def test_velocity_limit_resumes_slowly_after_a_pause():
    lim = limits()
    g = guard(lim, BallCollision(np.full(lim.dof, 5.0)), vmax=2.0, smoothing=False)
    g.reset(0.0)
    v = g.step(lim.upper, 5.0)  # five seconds later: still at most vmax * max_dt
    assert np.abs(v.q - g.home).max() <= 2.0 * 0.1 + 1e-12
    assert v.q[lim.names.index("FFJ3")] > 0  # it does move toward the target


def test_hold_keeps_the_last_safe_pose(rng):
    lim = limits()
    g = guard(lim, BallCollision(colliding_pose(lim)), smoothing=False)
    g.reset(0.0)
    v1 = g.step(lim.project(np.full(lim.dof, 0.1)), 0.02)
    v2 = g.step(np.full(lim.dof, np.nan), 0.04)
    assert v2.status == "hold" and "non-finite" in v2.reason
    np.testing.assert_array_equal(v1.q, v2.q)


def test_coupling_and_limits_projection():
    lim = limits()
    q = np.zeros(lim.dof)
    j1, j2 = lim.names.index("FFJ1"), lim.names.index("FFJ2")
    t1 = lim.names.index("THJ1")
    q[j1], q[j2], q[t1] = 1.2, 0.4, 1.0  # FF J1 > J2 breaks the tendon coupling; the thumb is free
    p = lim.project(q.copy())
    assert p[j1] == pytest.approx(0.8) and p[j2] == pytest.approx(0.8)
    assert p[t1] == pytest.approx(1.0)
    assert lim.violations(p) == []
    assert any("coupling" in s for s in lim.violations(q))
    np.testing.assert_allclose(lim.project(p.copy()), p)  # idempotent
    assert len(lim.j1) == 4


def test_velocity_limiter_keeps_coupling(rng):
    lim = limits()
    vl = VelocityLimiter(lim, rng.uniform(0.5, 2.0, lim.dof))
    for _ in range(200):
        a = lim.project(rng.uniform(lim.lower, lim.upper))
        b = lim.project(rng.uniform(lim.lower, lim.upper))
        out = vl.apply(a, b, 0.03, np.empty(lim.dof))
        assert lim.violations(out) == []
        assert np.all(np.abs(out - a) <= vl.vmax * 0.03 + 1e-12)


def test_one_euro_smooths_jitter_without_lagging_motion(rng):
    t = np.arange(600) / 60.0
    noise = rng.normal(0, 0.02, t.size)
    f = OneEuroFilter(min_cutoff=1.0, beta=0.0)
    still = np.array([f(np.array([0.5 + e]), ti)[0] for e, ti in zip(noise, t, strict=True)])
    assert still[60:].std() < noise.std() / 3
    ramp = 1.5 * t  # 1.5 rad/s
    lag = {}
    for beta in (0.0, 2.0):
        f = OneEuroFilter(min_cutoff=1.0, beta=beta)
        out = np.array([f(np.array([r]), ti)[0] for r, ti in zip(ramp, t, strict=True)])
        lag[beta] = np.abs(out[300:] - ramp[300:]).mean()
    assert lag[2.0] < lag[0.0] / 3  # the speed term removes most of the lag
    assert lag[2.0] < 0.05


def test_bad_guard_settings_are_rejected():
    lim = limits()
    with pytest.raises(ValueError, match="velocity"):
        VelocityLimiter(lim, 0.0)
    with pytest.raises(ValueError, match="min_cutoff"):
        OneEuroFilter(min_cutoff=-1)
    with pytest.raises(ValueError, match="self-collision"):
        SafetyGuard(lim, BallCollision(np.zeros(lim.dof)))  # home collides
    with pytest.raises(ValueError, match="JointLimits"):
        JointLimits(["a", "b"], [0.0], [1.0])


def test_a_colliding_target_is_approached_not_frozen_at_first_contact(hand):
    """The guard slides to the safe pose nearest the target instead of stopping on contact."""
    lim = limits(hand)
    rng = np.random.default_rng(0)
    qs = rng.uniform(lim.lower, lim.upper, (500, lim.dof))
    checkers = [("ball", BallCollision(colliding_pose(lim), radius=0.6))]
    target = {"ball": colliding_pose(lim) + 0.1 * (lim.upper - lim.lower) / 4}
    if real_collision(hand) is not None:
        checkers.append(("core", real_collision(hand)))
        target["core"] = qs[np.argmin(hand.min_distance(qs))]
    for name, col in checkers:
        g = SafetyGuard(lim, col, smoothing=OneEuroFilter())
        cmds = run_guard(g, [target[name]] * 600, np.random.default_rng(1))
        check(cmds, g)
        goal = lim.project(np.asarray(col.make_safe(target[name])[0], float))
        assert sum(c.status == "hold" for c in cmds) < 60, name
        assert np.abs(cmds[-1].q - goal).mean() < 0.08, name


def test_the_hands_velocity_limits_are_the_default_and_the_ceiling(hand):
    """The URDF's velocity="2.0" per joint, not a 3 rad/s default; faster is refused."""
    assert hand.velocity.shape == (hand.dof,) and np.all(hand.velocity == 2.0)
    g = make_guard(hand)
    np.testing.assert_array_equal(g.velocity.vmax, hand.velocity)
    assert np.all(make_guard(hand, vmax=1.0).velocity.vmax == 1.0)
    lim = limits(hand)
    for fast in (2.5, 1e300, np.r_[np.ones(23), 3.0]):
        with pytest.raises(ValueError, match="above the hand model's"):
            SafetyGuard(lim, BallCollision(np.full(lim.dof, 5.0)), vmax=fast)
    with pytest.raises(ValueError, match="no velocity limit"):
        VelocityLimiter(JointLimits(lim.names, lim.lower, lim.upper))
    with pytest.raises(ValueError, match="velocity"):
        JointLimits(lim.names, lim.lower, lim.upper, np.zeros(lim.dof))


def test_a_joint_without_a_velocity_limit_gets_the_conservative_default():
    import shadowmap

    urdf = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
    <joint name="j1" type="continuous"><parent link="a"/><child link="b"/>
    <axis xyz="1 0 0"/></joint>
    <joint name="j2" type="revolute"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="1" velocity="0.5"/></joint></robot>"""
    np.testing.assert_array_equal(shadowmap.ShadowHand(urdf).velocity, [1.0, 0.5])


def test_the_default_margin_accepts_labels_of_touching_fingers():
    # Retargeted labels of real hand poses sit in contact (fingers together, a fist):
    # the guard must pass them unchanged, not hold the hand at the last other pose.
    import shadowmap
    from shadowmap.data.synthetic import SyntheticHands
    from shadowmap.teleop.safety import MARGIN_M

    hand = shadowmap.ShadowHand()
    kp = SyntheticHands(seed=5, noise=None).ground_truth(0, 48).keypoints
    q = shadowmap.Retargeter().retarget(kp, independent=True)
    d = np.asarray(hand.min_distance(q))
    touching = q[(d < 0.001) & (d >= MARGIN_M)]
    assert len(touching) >= 3, "no label within 1 mm of contact among 48 frames"
    g = make_guard(hand, smoothing=False)
    for p in touching:
        g.resync(p, 0.0)
        v = g.step(p, 1 / 30)
        assert v.status == "ok", v.reason
        np.testing.assert_array_equal(v.q, p)
