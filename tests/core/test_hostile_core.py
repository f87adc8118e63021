"""Hostile input to the core: a Python exception naming the cause, never a
crash, a silent truncation or NaN output. Calls that used to kill the
process run in a subprocess with a 4 GiB address-space limit, so that an
allocation the checks miss fails fast instead of swapping."""

import re
import resource
import subprocess
import sys
import threading

import numpy as np
import pytest

import shadowmap
from shadowmap import Camera, HandModel, Retargeter, ShadowmapError
from shadowmap.vision import Intrinsics

URDF = shadowmap._core.SHADOW_HAND_URDF


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


def raises_in_subprocess(code: str, cause: str) -> None:
    """Runs ``code`` after ``import shadowmap, numpy as np``; it must end in
    a ShadowmapError whose message matches ``cause``, not a signal."""
    r = subprocess.run(
        [sys.executable, "-c", "import numpy as np, shadowmap\n" + code],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limit_memory,
    )
    assert r.returncode == 1, f"exit {r.returncode} (a signal if < 0):\n{r.stderr[-2000:]}"
    last = r.stderr.strip().splitlines()[-1]
    assert "ShadowmapError" in last and re.search(cause, last), last


def test_deeply_nested_urdf_is_an_error_not_a_stack_overflow():
    raises_in_subprocess(
        "x = '<robot name=\"r\"><link name=\"a\"/>' + '<x>' * 16000 + '</x>' * 16000 + '</robot>'\n"
        "shadowmap.HandModel(x)",
        "nest deeper than 64",
    )


def test_huge_crop_size_is_refused_before_allocating():
    raises_in_subprocess(
        "h = shadowmap.ShadowHand(); cam = shadowmap.teachnet_views()[0]\n"
        "h.render_depth(np.zeros(24), cam, crop=[0, -0.01, 0.33], size=100000)",
        "crop size must be between 1 and 8192",
    )


def test_render_batch_over_the_output_cap_says_how_to_split():
    raises_in_subprocess(
        "h = shadowmap.ShadowHand()\n"
        "c = shadowmap.Camera(500, 500, 4096, 4096, 8192, 8192)\n"
        "h.render_depth(np.zeros((2, 24)), [c] * 9)",
        "over the limit .* at most 7 views",
    )
    raises_in_subprocess(
        "c = shadowmap.Camera(500, 500, 4096, 4096, 8192, 8192)\n"
        "shadowmap.render_shapes([], [c] * 9, return_labels=True)",
        "at most 3 views",
    )


def test_camera_lists_are_bounded_like_outputs():
    raises_in_subprocess(
        "c = shadowmap.Camera(500, 500, 0.5, 0.5, 1, 1)\n"
        "shadowmap.render_shapes([], [c] * 20_000_000)",
        "cameras: .* at most \\d+ cameras",
    )


def test_fk_batch_over_the_output_cap_says_how_to_split():
    raises_in_subprocess(
        "h = shadowmap.ShadowHand()\nh.link_poses(np.zeros((100000, 24)), ['palm'] * 10000)",
        "link_positions/link_poses: .* at most 1677 configurations",
    )


def test_small_batches_still_render(hand):
    cams = shadowmap.teachnet_views()[:2]
    d = hand.render_depth(np.zeros((2, 24)), cams, crop=[0, -0.01, 0.33], size=8)
    assert d.shape == (2, 2, 8, 8) and np.isfinite(d).all()


def _big_link(geometry: str) -> str:
    """The bundled hand with an extra fixed link carrying ``geometry``."""
    extra = (
        f'<link name="big"><collision>{geometry}</collision></link>'
        '<joint name="big_joint" type="fixed"><parent link="palm"/><child link="big"/></joint>'
    )
    return URDF.replace("</robot>", extra + "</robot>")


@pytest.mark.parametrize(
    "geometry, what",
    [
        ('<geometry><box size="1e39 0.01 0.01"/></geometry>', "box size"),
        ('<geometry><sphere radius="1e300"/></geometry>', "sphere radius"),
        ('<origin xyz="0 0 1e39"/><geometry><sphere radius="0.01"/></geometry>', "origin xyz"),
        ('<geometry><mesh filename="m.stl" scale="1e39 1 1"/></geometry>', "mesh scale"),
    ],
)
def test_geometry_outside_f32_range_is_refused_at_load(geometry, what):
    with pytest.raises(ShadowmapError, match=f"link 'big' collision {what}.*1e6"):
        HandModel(_big_link(geometry))


def _stl(claimed: int, x: float = 1.0) -> bytes:
    tri = np.array([0, 0, 0, x, 0, 0, 0, 1, 0, 0, 0, 1], "<f4").tobytes() + b"\0\0"
    return b"\0" * 80 + np.uint32(claimed).tobytes() + tri


def test_truncated_binary_stl_and_huge_vertices_are_errors(tmp_path):
    (tmp_path / "ok.stl").write_bytes(_stl(1))
    (tmp_path / "cut.stl").write_bytes(_stl(500))
    (tmp_path / "far.stl").write_bytes(_stl(1, 1e30))
    mesh = '<geometry><mesh filename="{}"/></geometry>'
    path = tmp_path / "h.urdf"
    path.write_text(_big_link(mesh.format("ok.stl")))
    assert HandModel(path).geometry_warnings == []
    path.write_text(_big_link(mesh.format("cut.stl")))
    with pytest.raises(ShadowmapError, match="link 'big'.*cut.stl.*claims 500 triangles.*holds 1"):
        HandModel(path)
    path.write_text(_big_link(mesh.format("far.stl")))
    with pytest.raises(ShadowmapError, match="far.stl.*out of range"):
        HandModel(path)


def test_package_paths_may_not_leave_the_package(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "ok.stl").write_bytes(_stl(1))
    (tmp_path / "outside.stl").write_bytes(_stl(1))
    mesh = '<geometry><mesh filename="package://pkg/{}"/></geometry>'
    ok = HandModel(_big_link(mesh.format("ok.stl")), package_paths=[tmp_path])
    assert ok.geometry_warnings == []
    with pytest.raises(ShadowmapError, match="leaves its package"):
        HandModel(_big_link(mesh.format("../outside.stl")), package_paths=[tmp_path])


TWO = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
  <joint name="{k}" type="revolute"><parent link="b"/><child link="c"/>
    <axis xyz="1 0 0"/><limit {limits} effort="1" velocity="1"/>{mimic}</joint>
</robot>"""


@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(k="j"), "duplicate joint 'j'"),
        (dict(mimic='<mimic joint="j" multiplier="nan"/>'), "joint 'k' mimic multiplier"),
        (dict(mimic='<mimic joint="j" offset="inf"/>'), "joint 'k' mimic offset"),
        (dict(limits='lower="-inf" upper="inf"'), "joint 'k' .*non-finite limits.*continuous"),
    ],
)
def test_urdf_checks_name_the_joint(fields, message):
    f = dict(k="k", limits='lower="0" upper="1"', mimic="") | fields
    with pytest.raises(ShadowmapError, match=message):
        HandModel(TWO.format(**f))
    assert HandModel(TWO.format(k="k", limits='lower="0" upper="1"', mimic="")).dof == 2


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fx=1e-300), "fx must be between"),
        (dict(fy=1e300), "fy must be between"),
        (dict(cx=1e300), "cx must be finite"),
    ],
)
def test_camera_intrinsics_are_bounded(kwargs, match):
    args = dict(fx=500.0, fy=500.0, cx=32.0, cy=24.0, width=64, height=48) | kwargs
    with pytest.raises(ShadowmapError, match=match):
        Camera(**args)
    with pytest.raises(ValueError, match=match):
        Intrinsics(**args)


def test_camera_pose_and_clip_planes_are_bounded():
    pose = np.eye(4)
    pose[0, 3] = 1e39
    with pytest.raises(ShadowmapError, match="camera position"):
        Camera(500.0, 500.0, 32.0, 24.0, 64, 48, pose=pose)
    with pytest.raises(ShadowmapError, match="far"):
        Camera(500.0, 500.0, 32.0, 24.0, 64, 48, far=1e300)


def test_project_at_or_behind_the_camera_plane_raises():
    cam = Camera(500.0, 500.0, 32.0, 24.0, 64, 48)
    np.testing.assert_allclose(cam.project([[0.0, 0.0, 1.0]]), [[32.0, 24.0, 1.0]])
    for p in ([0.1, 0.0, 0.0], [0.1, 0.0, -1.0], [1.0, 0.0, 1e-320]):
        with pytest.raises(ShadowmapError, match=r"points\[1\] is at or behind the camera plane"):
            cam.project([[0.0, 0.0, 1.0], p])
    k = Intrinsics(500.0, 500.0, 32.0, 24.0, 64, 48)
    with pytest.raises(ValueError, match="at or behind the camera plane"):
        k.project([[0.0, 0.0, 1.0], [0.1, 0.0, 0.0]])
    assert np.isnan(k.project([np.nan] * 3)).all()  # no hand upstream stays NaN


def test_complex_input_is_rejected_not_truncated(hand):
    c = np.complex128(500 + 3j)
    with pytest.raises(TypeError, match="complex"):
        Camera(c, 500.0, 32.0, 24.0, 64, 48)
    cam = Camera(500.0, 500.0, 32.0, 24.0, 64, 48)
    with pytest.raises(TypeError, match="complex"):
        cam.crop([0.0, 0.0, 0.5], cube=np.complex64(0.25))
    with pytest.raises(TypeError, match="complex"):
        hand.self_collision(np.zeros(24), margin=np.complex128(0.01))
    with pytest.raises(TypeError, match="complex"):
        hand.direction_jacobian(np.zeros(24), "fftip", axis=(0.0, 0.0, np.complex128(1j)))
    with pytest.raises(TypeError, match="complex"):
        shadowmap.to_teachnet(np.zeros(24, complex))
    with pytest.raises(TypeError, match="complex"):
        shadowmap.render.look_at([0, -0.5, 0.3j], [0, 0, 0.3])
    with pytest.raises(TypeError, match="complex"):
        Intrinsics(500.0, 500.0, 32.0, 24.0, 64, 48).project(np.ones((2, 3), complex))
    with pytest.raises(ShadowmapError, match="option smoothness: expected a real number"):
        Retargeter(hand, smoothness=np.complex128(1e-5))


def test_complex_solve_targets_are_rejected(hand):
    r = Retargeter(hand)
    with pytest.raises(TypeError, match=r"targets\['fftip'\] position.*complex"):
        r.solve({"fftip": np.array([0.03, 0, 0.19j])})
    with pytest.raises(TypeError, match=r"targets\['fftip'\] weight.*complex"):
        r.solve({"fftip": {"position": [0.03, 0, 0.19], "weight": np.complex128(1 + 1j)}})


@pytest.mark.parametrize("name", ["collision_margin", "penetration_tolerance", "collision_weight"])
def test_negative_solver_options_are_refused_by_name(hand, name):
    with pytest.raises(ShadowmapError, match=f"option {name} must be >= 0"):
        Retargeter(hand, **{name: -1e-3})


def test_one_retargeter_from_two_threads_names_it(hand):
    r = Retargeter(hand)
    frames = np.repeat(_frame(r)[None], 1000, axis=0)
    errors: list[Exception] = []
    done = threading.Event()

    def stream() -> None:
        try:
            r.retarget(frames)
        finally:
            done.set()

    t = threading.Thread(target=stream)
    t.start()
    while not done.is_set():
        try:
            r.previous  # noqa: B018 - takes the stream
        except RuntimeError as e:
            errors.append(e)
            break
    t.join()
    assert errors, "the two calls never overlapped"
    assert re.search("Retargeter is in use by another thread.*not shareable", str(errors[0]))
    assert r.previous is not None  # the other thread's call finished normally


def _frame(r: Retargeter) -> np.ndarray:
    """One plausible BigHand frame (mm, camera frame): the robot's own keypoints
    half a metre in front of the camera."""
    kp = r.robot_keypoints(np.zeros(24))
    return kp + [0.0, 0.0, 500.0]
