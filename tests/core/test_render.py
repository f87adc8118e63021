"""Depth rendering: analytic scenes, kinematic consistency, crops, views, bad input."""

import json

import cv2
import numpy as np
import pytest

import shadowmap
from shadowmap import Camera, ShadowmapError, render_shapes, teachnet_views
from shadowmap.render import (
    cameras_from_dict,
    contact_sheet,
    depth_preview,
    gesture,
    hand_center,
    load_cameras,
    look_at,
    random_views,
    save_cameras,
    save_depth_png,
)
from shadowmap.vision import CropSpec, Intrinsics, crop_depth


def small_cam(w=81, h=61, f=120.0, pose=None):
    return Camera(f, f, (w - 1) / 2, (h - 1) / 2, w, h, pose=pose)


def translation(x, y, z):
    m = np.eye(4)
    m[:3, 3] = x, y, z
    return m


def test_sphere_exact_depth_and_silhouette():
    c, r = np.array([0.02, -0.03, 0.8]), 0.1
    cam = small_cam()
    depth, labels = render_shapes([("sphere", [r], translation(*c), 4)], cam, return_labels=True)
    assert depth.shape == (61, 81) and depth.dtype == np.float32
    v, u = np.mgrid[0:61, 0:81]
    d = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u, float)], -1)
    a, b, cc = (d * d).sum(-1), d @ c, c @ c - r * r
    disc = b * b - a * cc
    clear = np.abs(disc) > 1e-5  # leave out grazing rays
    hit = disc > 0
    z = (b - np.sqrt(np.where(hit, disc, 0))) / a
    np.testing.assert_allclose(depth[hit & clear], z[hit & clear], atol=1e-4)
    assert np.all(depth[~hit & clear] == 0)
    assert np.all(labels[hit & clear] == 4) and np.all(labels[~hit & clear] == -1)


def test_z_depth_not_ray_length_off_axis():
    # A box face at z = 0.95 facing the camera: z-depth is constant across it.
    cam = small_cam(101, 101, 100.0)
    depth = render_shapes([("box", [0.2, 0.15, 0.05], translation(0, 0, 1.0), 0)], cam)
    inside = depth > 0
    assert inside[50, 50] and inside[36, 68] and not inside[50, 80]
    np.testing.assert_allclose(depth[inside], 0.95, atol=1e-4)
    ray_length = 0.95 * np.hypot(np.hypot((68 - 50) / 100, (36 - 50) / 100), 1)
    assert ray_length - depth[36, 68] > 0.01


def test_units_mm_and_empty_scene():
    cam = small_cam()
    mm = render_shapes([("sphere", [0.1], translation(0, 0, 0.8), 0)], cam, units="mm")
    assert mm.dtype == np.uint16 and mm[30, 40] == 700
    empty = render_shapes([], [cam, cam])
    assert empty.shape == (2, 61, 81) and not empty.any()


def test_camera_inside_geometry_sees_the_inner_wall():
    depth = render_shapes([("sphere", [0.5], np.eye(4), 0)], small_cam())
    assert depth[30, 40] == pytest.approx(0.5, abs=1e-5)
    assert np.all(depth > 0)


def test_gazebo_opencv_and_pose_constructors_agree():
    g = Camera.from_gazebo([0.3, -0.35, 0.12], [0, -0.52, 2.2689])
    inv = np.linalg.inv(g.pose)
    o = Camera.from_opencv(inv[:3, :3], inv[:3, 3], g.fx, g.fy, g.cx, g.cy, 640, 480)
    p = Camera(g.fx, g.fy, g.cx, g.cy, 640, 480, pose=g.pose)
    pts = np.array([[0.0, 0.0, 0.3], [0.02, -0.01, 0.35]])
    for c in (o, p):
        np.testing.assert_allclose(c.project(pts), g.project(pts), atol=1e-9)
    np.testing.assert_allclose(g.back_project(g.project(pts)), pts, atol=1e-12)
    # The frontal view looks along +y: root +x to the right, fingers (+z) up.
    front = teachnet_views()[0]
    u, v, z = front.project([[0.01, 0.0, 0.36]])[0]
    assert z == pytest.approx(0.5, abs=1e-4) and u > front.cx and v < front.cy


def urdf_capsules():
    """Capsule visuals of the bundled URDF, read independently: link -> (xyz, r, half)."""
    import xml.etree.ElementTree as ET

    out = {}
    for link in ET.fromstring(shadowmap._core.SHADOW_HAND_URDF).iter("link"):
        vis = link.find("visual")
        cap = vis.find("geometry/capsule") if vis is not None else None
        # Only capsules along the link's z axis (all finger phalanges).
        if cap is not None and vis.find("origin").get("rpy", "0 0 0").split() == ["0"] * 3:
            xyz = [float(t) for t in vis.find("origin").get("xyz").split()]
            out[link.get("name")] = (
                np.array(xyz),
                float(cap.get("radius")),
                float(cap.get("length")) / 2,
            )
    return out


def test_labelled_pixels_lie_on_their_links(hand, rng):
    q = rng.uniform(hand.lower, hand.upper)
    cam = teachnet_views()[0]
    depth, labels = hand.render_depth(q, cam, return_labels=True)
    v, u = np.nonzero(depth > 0)
    assert len(u) > 3000
    pts = cam.back_project(np.stack([u, v, depth[v, u]], -1))
    poses = hand.link_poses(q, hand.link_names)
    checked = 0
    for name, (xyz, r, half) in urdf_capsules().items():
        link = hand.link_names.index(name)
        sel = labels[v, u] == link
        local = (pts[sel] - poses[link, :3, 3]) @ poses[link, :3, :3] - xyz
        axis = np.clip(local[:, 2], -half, half)
        dist = np.hypot(np.hypot(local[:, 0], local[:, 1]), local[:, 2] - axis)
        assert np.all(np.abs(dist - r) < 1e-3), name
        checked += sel.sum()
    assert checked > 1000
    # Moving the camera 1 mm forward brings the surfaces 1 mm nearer (the
    # rays shift sideways by < 0.6 mm, so sloped pixels differ a little).
    fwd = Camera(cam.fx, cam.fy, cam.cx, cam.cy, 640, 480, pose=cam.pose @ translation(0, 0, 0.001))
    moved = hand.render_depth(q, fwd)
    both = (depth > 0) & (moved > 0)
    diff = depth[both] - moved[both]
    assert np.median(diff) == pytest.approx(0.001, abs=2e-5)
    assert (np.abs(diff - 0.001) < 1e-4).mean() > 0.6


def test_fingertip_moves_where_projection_predicts(hand):
    cam = teachnet_views()[0]
    j3 = shadowmap.JOINT_NAMES.index("FFJ3")
    for flex in (0.0, 0.6, 1.2):
        q = np.zeros(24)
        q[j3] = flex
        pose = hand.link_poses(q, "ffdistal")[0]
        axis_point = pose[:3, :3] @ [0, 0, 0.012] + pose[:3, 3]
        u, v, z = cam.project(axis_point[None])[0]
        depth, labels = hand.render_depth(q, cam, return_labels=True)
        ui, vi = int(round(u)), int(round(v))
        assert hand.link_names[labels[vi, ui]] == "ffdistal", flex
        assert 0 < z - depth[vi, ui] < 0.019


def test_crop_camera_agrees_with_cropping_full_render(hand):
    cams = teachnet_views()
    intr = Intrinsics.of_camera(cams[0])
    spec = CropSpec(cube=(0.25, 0.25, 0.25), size=100)
    for name in ("zero", "fist"):
        q = gesture(name, hand)
        centre = hand_center(hand, q)
        full = hand.render_depth(q, cams)
        direct = hand.render_depth(q, cams, crop=centre)
        assert direct.shape == (9, 100, 100)
        for v, cam in enumerate(cams):
            ref, _ = crop_depth(full[v], cam.project(centre[None])[0], intr, spec)
            both = (ref > 0) & (direct[v] > 0)
            assert both.sum() > 500, (name, v)
            assert np.abs(ref[both] - direct[v][both]).mean() < 0.002, (name, v)
            # The silhouettes agree up to resampling at the edges.
            assert ((ref > 0) != (direct[v] > 0)).mean() < 0.05, (name, v)


def test_nine_views_see_the_hand_at_zero_and_fist(hand):
    cams = teachnet_views()
    assert len(cams) == 9
    palm = hand.link_names.index("palm")
    tips = [f"{f}tip" for f in shadowmap.FINGERS]
    for name in ("zero", "fist"):
        q = gesture(name, hand)
        depth, labels = hand.render_depth(q, cams, return_labels=True)
        assert depth.shape == (9, 480, 640)
        tip_xyz = hand.link_positions(q, tips)
        for v, cam in enumerate(cams):
            assert (depth[v] > 0).sum() > 5000, (name, v)
            assert (labels[v] == palm).sum() > 200, (name, v)
            u, vv, z = cam.project(tip_xyz).T
            assert np.all((z > 0) & (u >= 0) & (u < 640) & (vv >= 0) & (vv < 480)), (name, v)


def test_batch_shapes_and_consistency(hand, rng):
    q = rng.uniform(hand.lower, hand.upper, size=(3, 24))
    cams = teachnet_views()[:2]
    out = hand.render_depth(q, cams)
    assert out.shape == (3, 2, 480, 640)
    np.testing.assert_array_equal(out[2, 1], hand.render_depth(q[2], cams[1]))
    assert hand.render_depth(q, cams[0]).shape == (3, 480, 640)
    centres = hand_center(hand, q)
    crops = hand.render_depth(q, cams, crop=centres, size=64)
    assert crops.shape == (3, 2, 64, 64)
    np.testing.assert_array_equal(
        crops[1, 0], hand.render_depth(q[1], cams[0].crop(centres[1], size=64))
    )
    assert hand.render_depth(q, cams, crop=centres[0]).shape == (3, 2, 100, 100)


def test_camera_sets_round_trip(tmp_path):
    cams = random_views(5, rng=3)
    path = tmp_path / "set.json"
    save_cameras(path, cams)
    back = load_cameras(path)
    for a, b in zip(cams, back, strict=True):
        np.testing.assert_allclose(a.pose, b.pose, atol=1e-12)
        assert (a.fx, a.width, a.near) == (b.fx, b.width, b.near)
    shipped = json.loads(shadowmap._core.TEACHNET_VIEWS_JSON)
    assert len(cameras_from_dict(shipped)) == 9
    with pytest.raises(ValueError, match="format"):
        cameras_from_dict({"views": []})
    with pytest.raises(ValueError, match="view 0"):
        cameras_from_dict({"format": "shadowmap-cameras", "views": [{"pose": np.eye(4).tolist()}]})


def test_random_views_look_at_the_centre(hand):
    centre = np.array([0.0, -0.01, 0.33])
    for cam in random_views(20, center=centre, rng=0):
        u, v, z = cam.project(centre[None])[0]
        assert abs(u - cam.cx) < 1e-6 and abs(v - cam.cy) < 1e-6
        assert 0.4 - 1e-9 <= z <= 0.6 + 1e-9 and cam.pose[1, 3] < centre[1]
        # Root +z projects upwards in the image.
        assert cam.project((centre + [0, 0, 0.01])[None])[0, 1] < v + 1e-9
    assert (hand.render_depth(np.zeros(24), random_views(4, rng=1)) > 0).sum(
        axis=(1, 2)
    ).min() > 1000
    looking_down = look_at([0, 0, 1], [0, 0, 0])
    assert np.isfinite(looking_down.pose).all()


def test_png_preview_and_contact_sheet(tmp_path, hand):
    depth = hand.render_depth(gesture("fist", hand), teachnet_views()[:2])
    save_depth_png(tmp_path / "d.png", depth[0])
    back = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, np.round(depth[0] * 1000).astype(np.uint16))
    prev = depth_preview(depth[0])
    assert prev.shape == (480, 640, 3) and not prev[depth[0] == 0].any()
    sheet = contact_sheet(list(depth), cols=2, titles=["a", "b"])
    assert sheet.shape[1] > 2 * 640
    with pytest.raises(ValueError):
        save_depth_png(tmp_path / "x.png", depth)


def test_cli_render_writes_views_and_sheet(tmp_path):
    from shadowmap.cli import main

    assert main(["render", "--gesture", "fist", "--crop", "--out", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("view*_depth.png"))) == 9
    assert (tmp_path / "contact_sheet.png").exists()
    img = cv2.imread(str(tmp_path / "view0_depth.png"), cv2.IMREAD_UNCHANGED)
    assert img.shape == (100, 100) and img.max() > 0
    assert main(["render", "--q", "FFJ3=1.0", "--out", str(tmp_path / "q")]) == 0
    assert main(["render", "--q", "FFJ3=9", "--out", str(tmp_path / "bad")]) == 2  # a usage error


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fx=0.0), "fx"),
        (dict(fy=-500.0), "fy"),
        (dict(cx=np.nan), "cx"),
        (dict(width=0), "width"),
        (dict(height=100_000), "height"),
        (dict(width=-3), "width"),
        (dict(near=0.0), "near"),
        (dict(near=2.0, far=1.0), "near"),
        (dict(pose=np.full((4, 4), np.nan)), "NaN"),
        (dict(pose=np.diag([1.0, 1.0, -1.0, 1.0])), "rotation"),
        (dict(pose=np.eye(3)), "4x4"),
    ],
)
def test_bad_cameras_are_clear_errors(kwargs, match):
    args = dict(fx=500.0, fy=500.0, cx=50.0, cy=50.0, width=100, height=100)
    args.update(kwargs)
    with pytest.raises((ShadowmapError, TypeError, OverflowError), match=match):
        Camera(**args)


def test_bad_render_input_is_a_clear_error(hand):
    cam = teachnet_views()[0]
    q = np.zeros(24)
    with pytest.raises(ShadowmapError, match="NaN"):
        hand.render_depth(np.full(24, np.nan), cam)
    with pytest.raises(ShadowmapError, match="q"):
        hand.render_depth(np.zeros(23), cam)
    with pytest.raises(ShadowmapError, match="empty"):
        hand.render_depth(q, [])
    with pytest.raises(ShadowmapError, match="Camera"):
        hand.render_depth(q, [cam, "not a camera"])
    with pytest.raises(ShadowmapError, match="one resolution"):
        hand.render_depth(q, [cam, small_cam()])
    with pytest.raises(ShadowmapError, match="crop"):
        hand.render_depth(q, cam, crop=[0.0, -0.9, 0.35])  # behind the camera
    with pytest.raises(ShadowmapError, match="crop"):
        hand.render_depth(np.zeros((2, 24)), cam, crop=np.zeros((3, 3)))
    with pytest.raises(ShadowmapError, match="units"):
        hand.render_depth(q, cam, units="cm")
    with pytest.raises(ShadowmapError, match="crop size"):
        hand.render_depth(q, cam, crop=[0, 0, 0.3], size=0)
    with pytest.raises(ShadowmapError, match="unknown kind"):
        render_shapes([("torus", [1.0], np.eye(4), 0)], cam)
    with pytest.raises(ShadowmapError, match="positive"):
        render_shapes([("sphere", [-1.0], np.eye(4), 0)], cam)
    with pytest.raises(ShadowmapError, match="pose"):
        render_shapes([("sphere", [0.1], np.full((4, 4), np.inf), 0)], cam)


def _write_stl(path, tris):
    """Binary STL of (T, 3, 3) corners."""
    rec = np.zeros(len(tris), [("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tris
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + np.uint32(len(tris)).tobytes() + rec.tobytes())


def _bumpy_sphere(r=0.03, rows=16, cols=24):
    th = np.linspace(0, np.pi, rows + 1)[:, None]
    ph = np.linspace(0, 2 * np.pi, cols, endpoint=False)[None, :]
    rad = r * (1 + 0.25 * np.sin(3 * ph) * np.sin(th))
    p = np.stack(
        [rad * np.sin(th) * np.cos(ph), rad * np.sin(th) * np.sin(ph), rad * np.cos(th) + 0 * ph],
        -1,
    )
    tris = []
    for i in range(rows):
        for j in range(cols):
            a, b = p[i, j], p[i, (j + 1) % cols]
            c, d = p[i + 1, j], p[i + 1, (j + 1) % cols]
            tris += [(a, b, c), (b, d, c)]
    return np.array(tris, np.float32)


def test_mesh_render_matches_a_brute_force_ray_cast(tmp_path):
    """A two-link model of STL meshes, posed: the BVH render against every
    ray tested with every triangle (numpy), same silhouette, same depths."""
    tris = _bumpy_sphere()
    _write_stl(tmp_path / "s.stl", tris)
    stl = tmp_path / "s.stl"
    urdf = f"""<robot name="m">
      <link name="a"><visual><origin xyz="0 0 0.02" rpy="0.3 0 0"/>
        <geometry><mesh filename="{stl}"/></geometry></visual></link>
      <link name="b"><visual><origin xyz="0 0 0.05" rpy="0 0.5 0"/>
        <geometry><mesh filename="{stl}" scale="0.8 1.2 0.6"/></geometry></visual></link>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.03"/>
        <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    </robot>"""
    hand = shadowmap.HandModel(urdf)
    q = np.array([0.6])
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.09, -0.27]
    pose[:3, :3] = [[1, 0, 0], [0, 0.96, -0.28], [0, 0.28, 0.96]]
    cam = small_cam(91, 71, 250.0, pose=pose)
    depth, labels = hand.render_depth(q, cam, return_labels=True)

    # Reference: corners in the camera frame, Moller-Trumbore per pixel.
    poses = hand.link_poses(q, ["a", "b"])
    origins = [((0, 0, 0.02), (0.3, 0, 0), (1, 1, 1)), ((0, 0, 0.05), (0, 0.5, 0), (0.8, 1.2, 0.6))]
    world_to_cam = np.linalg.inv(cam.pose)
    corners, owner = [], []
    for link, (m, (xyz, rpy, s)) in enumerate(zip(poses, origins, strict=True)):
        rot = (
            cv2.Rodrigues(np.array([0.0, rpy[1], 0.0]))[0]
            @ cv2.Rodrigues(np.array([rpy[0], 0.0, 0.0]))[0]
        )
        local = (tris.reshape(-1, 3) * np.float32(s)).astype(float) @ rot.T + xyz
        cam_pts = (world_to_cam @ m @ np.c_[local, np.ones(len(local))].T).T[:, :3]
        corners.append(cam_pts.reshape(-1, 3, 3))
        owner += [link] * len(tris)
    c = np.concatenate(corners)
    owner = np.array(owner)
    v, u = np.mgrid[0:71, 0:91]
    d = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(u.shape)], -1).reshape(
        -1, 3
    )
    e1, e2 = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]
    p = np.cross(d[:, None], e2[None])
    det = (e1[None] * p).sum(-1)
    inv = 1.0 / np.where(det == 0, np.inf, det)
    s_ = -c[None, :, 0]  # ray origin (the camera centre) minus corner a
    bu = (s_ * p).sum(-1) * inv
    qv = np.cross(s_, e1[None])
    bv = (d[:, None] * qv).sum(-1) * inv
    t = (e2[None] * qv).sum(-1) * inv
    ok = (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t >= cam.near) & (det != 0)
    t = np.where(ok, t, np.inf)
    near = t.min(1)
    ref = np.where(np.isfinite(near), near, 0).reshape(71, 91)
    ref_label = np.where(np.isfinite(near), owner[t.argmin(1)], -1).reshape(71, 91)
    # Rays within rounding of a triangle edge may go either way.
    margin = np.minimum(np.minimum(bu, bv), 1 - bu - bv)
    edge = (np.abs(np.where(np.isfinite(t), margin, 1)) < 1e-4).any(1).reshape(71, 91)
    hit = ref > 0
    assert hit.sum() > 1000 and (~hit).sum() > 1000 and edge.sum() < 0.05 * edge.size
    assert np.array_equal((depth > 0)[~edge], hit[~edge])
    both = (depth > 0) & hit
    np.testing.assert_allclose(depth[both], ref[both], atol=2e-6, rtol=0)
    assert np.array_equal(labels[both & ~edge], ref_label[both & ~edge])
