"""The hand model: loading, forward kinematics, Jacobians, bad input."""

from pathlib import Path

import numpy as np
import pytest

import shadowmap
from shadowmap import JOINT_NAMES, ShadowHand, ShadowmapError
from tests.support.urdf_numpy import NumpyFK

ASSET = Path(__file__).parents[2] / "assets" / "shadow_hand_right.urdf"


def test_joint_order_and_limits(hand):
    assert tuple(hand.joint_names) == JOINT_NAMES
    assert len(JOINT_NAMES) == 24
    assert hand.lower.shape == hand.upper.shape == (24,)
    assert np.all(hand.lower < hand.upper)
    i = JOINT_NAMES.index("THJ4")
    assert hand.lower[i] == 0.0 and hand.upper[i] == pytest.approx(1.221730)
    assert hand.geometry_warnings == []


def test_zero_pose_reference_positions(hand):
    q = np.zeros(24)
    tips = hand.link_positions(q, ["fftip", "mftip", "rftip"], frame="palm")
    np.testing.assert_allclose(tips[0], [0.033, 0, 0.191], atol=1e-12)
    np.testing.assert_allclose(tips[1], [0.011, 0, 0.195], atol=1e-12)
    np.testing.assert_allclose(tips[2], [-0.011, 0, 0.191], atol=1e-12)
    # The LF knuckle sits on a tilted metacarpal: rotate and translate by hand.
    c, s = np.cos(-0.9599), np.sin(-0.9599)
    k = np.array([-0.033, 0, 0.02071]) + np.array(
        [c * 0.05397275 + s * 0.03779463, 0, -s * 0.05397275 + c * 0.03779463]
    )
    np.testing.assert_allclose(hand.link_positions(q, "lfknuckle", frame="palm")[0], k, atol=1e-9)


def test_matches_independent_numpy_fk(hand, rng):
    ref = NumpyFK(ASSET.read_text())
    links = hand.link_names
    for _ in range(20):
        q = rng.uniform(hand.lower, hand.upper)
        poses = ref.poses(dict(zip(JOINT_NAMES, q, strict=True)))
        got = hand.link_poses(q, links)
        want = np.stack([poses[name] for name in links])
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_batch_shapes_and_frames(hand, rng):
    q = rng.uniform(hand.lower, hand.upper, size=(7, 24))
    kp = hand.keypoints(q)
    assert kp.shape == (7, 20, 3)
    single = hand.keypoints(q[3])
    np.testing.assert_allclose(single, kp[3])
    world = hand.link_positions(q, shadowmap.KEYPOINT_LINKS)
    palm = hand.link_poses(q, "palm")[:, 0]
    back = np.einsum("nij,nkj->nki", palm[:, :3, :3], kp) + palm[:, None, :3, 3]
    np.testing.assert_allclose(back, world, atol=1e-12)
    assert hand.link_poses(q, ["palm", "fftip"]).shape == (7, 2, 4, 4)
    assert hand.link_positions(np.zeros((0, 24)), ["fftip"]).shape == (0, 1, 3)


@pytest.mark.parametrize("frame", [None, "palm", "ffproximal"])
def test_jacobians_match_finite_differences(hand, rng, frame):
    for _ in range(5):
        q = rng.uniform(hand.lower, hand.upper)
        for link in ("fftip", "thdistal", "lfmiddle"):
            jac = hand.jacobian(q, link, frame=frame)
            djac = hand.direction_jacobian(q, link, axis=(0, 0, 1), frame=frame)
            assert jac.shape == (6, 24) and djac.shape == (3, 24)
            h = 1e-6
            for k in range(24):
                dq = np.zeros(24)
                dq[k] = h
                pp, pm = (hand.link_poses(q + s * dq, link, frame=frame)[0] for s in (1, -1))
                np.testing.assert_allclose(jac[:3, k], (pp[:3, 3] - pm[:3, 3]) / (2 * h), atol=1e-7)
                np.testing.assert_allclose(djac[:, k], (pp[:3, 2] - pm[:3, 2]) / (2 * h), atol=1e-7)
                # Angular part: d R / dq = [w]x R.
                dr = (pp[:3, :3] - pm[:3, :3]) / (2 * h)
                w = dr @ pp[:3, :3].T
                np.testing.assert_allclose(jac[3:, k], [w[2, 1], w[0, 2], w[1, 0]], atol=1e-6)


def test_teachnet_order_round_trip(rng):
    q = rng.normal(size=(3, 24))
    q[:, :2] = 0
    q22 = shadowmap.to_teachnet(q)
    assert q22.shape == (3, 22)
    assert q22[0, 4] == q[0, JOINT_NAMES.index("LFJ5")]
    np.testing.assert_array_equal(shadowmap.from_teachnet(q22), q)


MIMIC = """<robot name="m">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/>
    <mimic joint="j1" multiplier="0.5" offset="0.1"/></joint>
</robot>"""


def test_mimic_joints_follow_their_source():
    m = shadowmap.HandModel(MIMIC)
    assert m.joint_names == ["j1"]
    ref = NumpyFK(MIMIC)
    for t in (0.0, 0.7, 1.4):
        want = ref.poses({"j1": t, "j2": 0.5 * t + 0.1})["b"]
        np.testing.assert_allclose(m.link_poses([t], "b")[0], want, atol=1e-12)
        jac = m.jacobian([t], "b")
        # b's origin is on j2's axis: it moves only through j1.
        h = 1e-6
        fd = (m.link_positions([t + h], "b")[0] - m.link_positions([t - h], "b")[0]) / (2 * h)
        np.testing.assert_allclose(jac[:3, 0], fd, atol=1e-8)
        np.testing.assert_allclose(jac[3:, 0], [1.5, 0, 0], atol=1e-12)


def sr_description_style(tmp_path: Path) -> str:
    """The bundled URDF dressed as an official description: rh_ prefix, a world
    root, package:// meshes and extra fixed joints."""
    xml = ASSET.read_text()
    for link in ShadowHand().link_names:
        xml = xml.replace(f'"{link}"', f'"rh_{link}"')
    for j in JOINT_NAMES:
        xml = xml.replace(f'name="{j}"', f'name="rh_{j}"')
    extra = (
        '<link name="world"/><joint name="world_joint" type="fixed"><parent link="world"/>'
        '<child link="rh_forearm"/><origin xyz="0 0 0.1"/></joint>'
        '<link name="rh_imu"><visual><geometry><mesh filename="package://sr_description/'
        'meshes/imu.dae" scale="0.001 0.001 0.001"/></geometry></visual></link>'
        '<joint name="rh_palm_to_imu" type="fixed"><parent link="rh_palm"/>'
        '<child link="rh_imu"/></joint>'
    )
    return xml.replace("</robot>", extra + "</robot>")


def test_official_style_urdf_loads_with_missing_meshes(tmp_path):
    m = ShadowHand(sr_description_style(tmp_path), package_paths=[tmp_path])
    assert m.shadow_prefix == "rh_"
    assert m.joint_names == [f"rh_{j}" for j in JOINT_NAMES]
    assert any("imu.dae" in w for w in m.geometry_warnings)
    # Names resolve with or without the prefix; FK includes the world offset.
    tip = m.link_positions(np.zeros(24), "fftip", frame="world")[0]
    np.testing.assert_allclose(
        tip, ShadowHand().link_positions(np.zeros(24), "fftip")[0] + [0, 0, 0.1], atol=1e-12
    )


def test_load_from_file(tmp_path):
    p = tmp_path / "hand.urdf"
    p.write_text(ASSET.read_text())
    assert ShadowHand(p).joint_names == ShadowHand(str(p)).joint_names == list(JOINT_NAMES)


@pytest.mark.parametrize(
    "q, message",
    [
        (np.zeros(23), "expected shape"),
        (np.zeros((2, 3, 24)), "expected shape"),
        (np.array([np.nan] + [0.0] * 23), "NaN"),
        (np.full(24, np.inf), "NaN or inf"),
        (np.zeros(24, dtype=complex), "real-valued"),
        (["a"] * 24, "real-valued"),
    ],
)
def test_bad_configurations(hand, q, message):
    with pytest.raises((ShadowmapError, TypeError), match=message):
        hand.link_positions(q, ["fftip"])


def test_bad_names(hand):
    with pytest.raises(ShadowmapError, match="unknown link 'nope'"):
        hand.link_positions(np.zeros(24), ["nope"])
    with pytest.raises(ShadowmapError, match="unknown link 'wat'"):
        hand.link_positions(np.zeros(24), ["fftip"], frame="wat")
    with pytest.raises(ShadowmapError, match="batch"):
        hand.jacobian(np.zeros((2, 24)), "fftip")
    with pytest.raises(ShadowmapError, match="axis"):
        hand.direction_jacobian(np.zeros(24), "fftip", axis=(0, 0, 0))


@pytest.mark.parametrize(
    "xml, message",
    [
        ("", "empty"),
        ("<robot name='x'><link name='a'>", "malformed"),
        ("<not xml at all", "malformed"),
        ("<robot name='x'><link name='a'/></robot>", "no movable joints"),
        (
            "<robot name='x'><link name='a'/><link name='b'/>"
            "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint></robot>",
            "no movable joints",
        ),
        (
            "<robot name='x'><link name='a'/><link name='b'/>"
            "<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
            "<limit lower='0' upper='1' effort='1' velocity='1'/></joint>"
            "<joint name='k' type='revolute'><parent link='b'/><child link='a'/>"
            "<limit lower='0' upper='1' effort='1' velocity='1'/></joint></robot>",
            "cycle",
        ),
        (
            "<robot name='x'><link name='a'/>"
            "<joint name='j' type='revolute'><parent link='a'/><child link='zz'/>"
            "<limit lower='0' upper='1' effort='1' velocity='1'/></joint></robot>",
            "unknown link 'zz'",
        ),
        (
            "<robot name='x'><link name='a'/><link name='b'/>"
            "<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
            "<limit lower='1' upper='0' effort='1' velocity='1'/></joint></robot>",
            "invalid limits",
        ),
        (
            "<robot name='x'><link name='a'/><link name='b'/><link name='c'/>"
            "<joint name='i' type='revolute'><parent link='a'/><child link='c'/>"
            "<limit lower='0' upper='1' effort='1' velocity='1'/></joint>"
            "<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
            "<limit lower='0' upper='1' effort='1' velocity='1'/><mimic joint='ghost'/>"
            "</joint></robot>",
            "mimics 'ghost'",
        ),
    ],
)
def test_bad_urdfs(xml, message):
    with pytest.raises(ShadowmapError, match=message):
        shadowmap.HandModel(xml)


def test_missing_file():
    with pytest.raises(ShadowmapError, match="cannot read"):
        ShadowHand("/nonexistent/hand.urdf")
