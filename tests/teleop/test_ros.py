"""The ros2 and udp sinks against the ROS 2 message definitions, without a ROS install.

The definitions below are the ROS 2 interface files (``.msg``) of
builtin_interfaces, std_msgs, sensor_msgs and trajectory_msgs, comments
dropped. A ROS 2 installation, when present, also gets a round trip through
rclpy (``test_ros2_round_trip_with_rclpy``).
"""

import json
import socket
import sys
import time
import types

import numpy as np
import pytest

import shadowmap
from shadowmap.teleop import (
    Command,
    Ros2Sink,
    RosOptions,
    joint_state,
    joint_trajectories,
    open_sink,
    udp_datagram,
)
from shadowmap.teleop.specs import SpecError

MSGS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort"
    ),
    "trajectory_msgs/JointTrajectory": (
        "std_msgs/Header header\nstring[] joint_names\nJointTrajectoryPoint[] points"
    ),
    "trajectory_msgs/JointTrajectoryPoint": (
        "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\nfloat64[] effort\n"
        "builtin_interfaces/Duration time_from_start"
    ),
}
INTS = {"int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1)}


def fields(msg: str) -> dict[str, str]:
    return dict(reversed(line.split()) for line in MSGS[msg].splitlines())


def check(value, typ: str, package: str, where: str = "msg") -> None:
    """``value`` (plain dicts and lists) is a valid ROS 2 ``typ``; raises AssertionError."""
    if typ.endswith("[]"):
        assert isinstance(value, list), f"{where}: {typ} must be a list"
        for i, v in enumerate(value):
            check(v, typ[:-2], package, f"{where}[{i}]")
        return
    if typ in INTS:
        lo, hi = INTS[typ]
        assert type(value) is int and lo <= value <= hi, f"{where}: {value!r} is no {typ}"
    elif typ == "float64":
        assert type(value) is float and np.isfinite(value), f"{where}: {value!r} is no float64"
    elif typ == "string":
        assert isinstance(value, str), f"{where}: {value!r} is no string"
    else:
        msg = typ if "/" in typ else f"{package}/{typ}"
        assert isinstance(value, dict), f"{where}: {msg} must be a dict"
        spec = fields(msg)
        assert set(value) == set(spec), f"{where}: fields {sorted(value)} != {sorted(spec)}"
        for k, t in spec.items():
            check(value[k], t, msg.split("/")[0], f"{where}.{k}")
        if msg.startswith("builtin_interfaces/"):
            assert value["nanosec"] < 10**9, f"{where}: nanosec out of range"


def check_trajectory(m: dict) -> None:
    """The message, and what a joint_trajectory_controller requires of its content."""
    check(m, "trajectory_msgs/JointTrajectory", "trajectory_msgs")
    n = len(m["joint_names"])
    assert n and len(set(m["joint_names"])) == n
    assert m["points"], "a trajectory with no points"
    for p in m["points"]:
        assert len(p["positions"]) == n
        for k in ("velocities", "accelerations", "effort"):
            assert len(p[k]) in (0, n)
        d = p["time_from_start"]
        assert d["sec"] * 10**9 + d["nanosec"] > 0


def cmd(seq=3, stamp=1700000000.25):
    return Command(seq, 1.0, stamp, np.linspace(0, 0.3, 24), shadowmap.JOINT_NAMES, "ok")


def test_the_checker_catches_ros1_fields():
    bad = joint_trajectories(cmd())["/rh_trajectory_controller/joint_trajectory"]
    bad["header"]["seq"] = 3  # ROS 1's header
    with pytest.raises(AssertionError, match="fields"):
        check_trajectory(bad)
    with pytest.raises(AssertionError, match="uint32"):
        check({"sec": 0, "nanosec": -1}, "builtin_interfaces/Duration", "")


def test_one_controller_for_the_whole_hand_by_default():
    g = joint_trajectories(cmd())
    assert list(g) == ["/rh_trajectory_controller/joint_trajectory"]
    m = g["/rh_trajectory_controller/joint_trajectory"]
    check_trajectory(m)
    assert m["joint_names"] == ["rh_" + n for n in shadowmap.JOINT_NAMES]
    assert m["joint_names"][:2] == ["rh_WRJ2", "rh_WRJ1"]
    assert m["points"][0]["positions"] == pytest.approx(list(np.linspace(0, 0.3, 24)))
    assert m["points"][0]["time_from_start"] == {"sec": 0, "nanosec": 50_000_000}
    assert m["header"]["stamp"] == {"sec": 0, "nanosec": 0}  # "start on receipt"


def test_split_prefix_horizon_stamp_and_controller_names():
    o = RosOptions(prefix="lh_", split=True, horizon=1.25, stamp=True)
    g = joint_trajectories(cmd(), o)
    assert set(g) == {
        "/lh_trajectory_controller/joint_trajectory",
        "/lh_wr_trajectory_controller/joint_trajectory",
    }
    for m in g.values():
        check_trajectory(m)
        assert m["header"]["stamp"] == {"sec": 1700000000, "nanosec": 250_000_000}
        assert m["points"][0]["time_from_start"] == {"sec": 1, "nanosec": 250_000_000}
    wrist = g["/lh_wr_trajectory_controller/joint_trajectory"]
    fingers = g["/lh_trajectory_controller/joint_trajectory"]
    assert wrist["joint_names"] == ["lh_WRJ2", "lh_WRJ1"]
    assert len(fingers["joint_names"]) == 22 and fingers["joint_names"][0] == "lh_FFJ4"
    o = RosOptions(prefix="", controller="hand_ctrl", split=True, wrist_controller="/wr/cmd")
    assert set(joint_trajectories(cmd(), o)) == {"/hand_ctrl/joint_trajectory", "/wr/cmd"}
    assert joint_trajectories(cmd(), o)["/wr/cmd"]["joint_names"] == ["WRJ2", "WRJ1"]
    for bad in (
        {"prefix": "rh"},
        {"prefix": "r h_"},
        {"horizon": 0.0},
        {"horizon": float("nan")},
        {"controller": "a b"},
        {"wrist_controller": "wr"},  # without split
    ):
        with pytest.raises(ValueError):
            RosOptions(**bad)


def test_udp_datagram_schema():
    d = udp_datagram(cmd())
    assert d["schema"] == "shadowmap.teleop.joint_command" and d["version"] == 1
    assert set(d) == {"schema", "version", "seq", "status", "reason", "frame", "joint_state"}
    check(d["joint_state"], "sensor_msgs/JointState", "sensor_msgs")
    js = d["joint_state"]
    assert js["name"][2] == "rh_FFJ4" and js["header"]["stamp"] == {
        "sec": 1700000000,
        "nanosec": 250_000_000,
    }
    assert "seq" not in js["header"]
    assert joint_state(cmd(), "")["name"][0] == "WRJ2"
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    sink = open_sink(f"udp:127.0.0.1:{rx.getsockname()[1]}", ros=RosOptions(prefix="lh_"))
    sink.send(cmd())
    got = json.loads(rx.recv(65536))
    assert got["seq"] == 3 and got["joint_state"]["name"][0] == "lh_WRJ2"
    check(got["joint_state"], "sensor_msgs/JointState", "sensor_msgs")
    sink.close()
    rx.close()


def fake_ros(monkeypatch):
    """A stand-in rclpy and message packages that record what is published."""
    published = []

    class Msg:
        def __init__(self, **kw):
            self.__dict__.update(kw)

    node = types.SimpleNamespace(
        create_publisher=lambda typ, topic, depth: types.SimpleNamespace(
            publish=lambda m, t=topic: published.append((t, m))
        ),
        destroy_node=lambda: None,
    )
    mods = {
        "rclpy": types.SimpleNamespace(
            ok=lambda: True, init=lambda: None, create_node=lambda name: node
        ),
        "builtin_interfaces": types.ModuleType("builtin_interfaces"),
        "builtin_interfaces.msg": types.SimpleNamespace(Duration=Msg, Time=Msg),
        "std_msgs": types.ModuleType("std_msgs"),
        "std_msgs.msg": types.SimpleNamespace(Header=Msg),
        "trajectory_msgs": types.ModuleType("trajectory_msgs"),
        "trajectory_msgs.msg": types.SimpleNamespace(JointTrajectory=Msg, JointTrajectoryPoint=Msg),
    }
    for k, v in mods.items():
        monkeypatch.setitem(sys.modules, k, v)
    return published


def test_ros2_sink_with_a_stand_in_rclpy(monkeypatch):
    monkeypatch.setitem(sys.modules, "rclpy", None)
    with pytest.raises(RuntimeError, match="ROS 2"):
        Ros2Sink()
    published = fake_ros(monkeypatch)
    s = open_sink("ros2:my_hand", ros=RosOptions(split=True, horizon=0.1))
    assert s.name == "ros2:/my_hand/joint_trajectory,/rh_wr_trajectory_controller/joint_trajectory"
    s.send(cmd())
    s.close()
    topics = dict(published)
    m = topics["/my_hand/joint_trajectory"]
    assert m.joint_names[4] == "rh_MFJ4" and m.points[0].positions[0] == pytest.approx(cmd().q[2])
    assert m.points[0].time_from_start.nanosec == 100_000_000 and m.header.stamp.sec == 0
    assert topics["/rh_wr_trajectory_controller/joint_trajectory"].joint_names == [
        "rh_WRJ2",
        "rh_WRJ1",
    ]
    with pytest.raises(SpecError):
        open_sink("ros2:not a name")


def test_cli_ros_options_are_usage_errors_when_bad(monkeypatch, tmp_path, capsys):
    from shadowmap.cli import main
    from shadowmap.teleop import save_frames
    from tests.support.teleop import blob_sequence

    def rc(argv):
        try:
            return main(argv)
        except SystemExit as e:
            return e.code

    save_frames(tmp_path / "f.npz", blob_sequence(2))
    base = ["teleop", "--source", f"file:{tmp_path / 'f.npz'}", "--model", "home"]
    base += ["--no-display", "--sink", "ros2"]
    for bad in (["--ros-prefix", "rh"], ["--ros-horizon", "-1"], ["--ros-wrist-controller", "w"]):
        assert rc([*base, *bad]) == 2
    published = fake_ros(monkeypatch)
    args = [*base, "--ros-prefix", "lh_", "--ros-split", "--ros-horizon", "0.2"]
    assert main(args) == 0
    topics = {t for t, _ in published}
    assert topics == {
        "/lh_trajectory_controller/joint_trajectory",
        "/lh_wr_trajectory_controller/joint_trajectory",
    }


def test_ros2_round_trip_with_rclpy():
    rclpy = pytest.importorskip("rclpy", reason="no ROS 2 installation")
    from trajectory_msgs.msg import JointTrajectory

    got = []
    sink = Ros2Sink(RosOptions(controller="shadowmap_test_controller"))
    node = rclpy.create_node("shadowmap_test_listener")
    node.create_subscription(
        JointTrajectory, "/shadowmap_test_controller/joint_trajectory", got.append, 10
    )
    try:
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            sink.send(cmd())
            rclpy.spin_once(node, timeout_sec=0.1)
            rclpy.spin_once(sink.node, timeout_sec=0.0)
        assert got, "nothing received"
        m = got[0]
        assert list(m.joint_names) == ["rh_" + n for n in shadowmap.JOINT_NAMES]
        assert list(m.points[0].positions) == pytest.approx(list(np.linspace(0, 0.3, 24)))
        assert m.points[0].time_from_start.nanosec == 50_000_000
    finally:
        node.destroy_node()
        sink.close()
