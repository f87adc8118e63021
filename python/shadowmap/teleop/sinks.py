"""Where commands go, behind one small interface: ``Sink.send(cmd)``.

The loop runs each sink in its own thread (see ``loop.SinkWorker``), so a sink
may block or raise without stalling the loop or the other sinks.
"""

from __future__ import annotations

import json
import math
import re
import socket
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO

from ..spec import JOINT_NAMES, WRIST_JOINTS
from .command import Command, Sink
from .specs import SpecError


class JsonLinesSink(Sink):
    """One JSON object per command per line, to stdout (``-``) or a file."""

    queue = 4096  # a log: keep every command unless the writer falls far behind

    def __init__(self, target: str | Path | IO[str] = "-") -> None:
        self._own = False
        if isinstance(target, (str, Path)):
            if str(target) == "-":
                self.stream, self.name = sys.stdout, "jsonl:stdout"
            else:
                Path(target).parent.mkdir(parents=True, exist_ok=True)
                self.stream, self._own, self.name = open(target, "w"), True, f"jsonl:{target}"
        else:
            self.stream, self.name = target, "jsonl"

    def send(self, cmd: Command) -> None:
        self.stream.write(json.dumps(cmd.to_dict()) + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._own:
            self.stream.close()


def ros_time(t: float) -> dict[str, int]:
    """builtin_interfaces/msg/Time (or Duration) fields of ``t`` seconds: ``{sec, nanosec}``."""
    if not (math.isfinite(t) and t >= 0):
        raise ValueError(f"a ROS time must be finite and >= 0, got {t}")
    sec = math.floor(t)
    ns = round((t - sec) * 1e9)  # of the fraction: an epoch time's ns would round in t * 1e9
    if ns >= 1_000_000_000:
        sec, ns = sec + 1, ns - 1_000_000_000
    return {"sec": sec, "nanosec": ns}


_PREFIX = re.compile(r"^([A-Za-z][A-Za-z0-9]*_)?$")
_ROS_NAME = re.compile(r"^/?[A-Za-z_~][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


@dataclass(frozen=True)
class RosOptions:
    """How commands are named and addressed for ROS 2 (the ``ros2`` and ``udp`` sinks).

    ``prefix`` goes before each joint name (``rh_`` / ``lh_``, as Shadow's
    ``/joint_states``; ``""`` for none). ``controller`` is the
    ``joint_trajectory_controller`` the hand's joints go to, ``None`` for
    ``<prefix>trajectory_controller``; with ``split`` the wrist goes to its own
    controller, ``wrist_controller`` (``None``: ``<prefix>wr_trajectory_controller``),
    and the fingers to ``controller``. ``horizon`` is each point's
    ``time_from_start``, s. ``stamp`` sets ``header.stamp`` to the command's
    wall-clock time (needs clocks in sync with the robot); off, the stamp is
    zero, which a ROS 2 controller reads as "start on receipt".
    """

    prefix: str = "rh_"
    controller: str | None = None
    split: bool = False
    wrist_controller: str | None = None
    horizon: float = 0.05
    stamp: bool = False

    def __post_init__(self) -> None:
        if not _PREFIX.match(self.prefix):
            raise ValueError(f"joint prefix must be like rh_ or lh_ (or ''), got {self.prefix!r}")
        if not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"trajectory horizon must be positive and finite, got {self.horizon}")
        if self.wrist_controller is not None and not self.split:
            raise ValueError("a wrist controller needs the split (--ros-split)")
        for c in (self.controller, self.wrist_controller):
            if c is not None and not _ROS_NAME.match(c):
                raise ValueError(f"not a ROS 2 controller name or topic: {c!r}")

    def topic(self, controller: str) -> str:
        """A ROS 2 joint_trajectory_controller's command topic: ``/<controller>/joint_trajectory``.

        A name that starts with ``/`` is taken as the topic itself.
        """
        return controller if controller.startswith("/") else f"/{controller}/joint_trajectory"

    def targets(self, names: tuple[str, ...]) -> dict[str, list[int]]:
        """Topic -> the indices (into ``names``) of the joints published on it."""
        hand = self.controller or f"{self.prefix}trajectory_controller"
        if not self.split:
            return {self.topic(hand): list(range(len(names)))}
        wrist = self.wrist_controller or f"{self.prefix}wr_trajectory_controller"
        out = {
            self.topic(hand): [i for i, n in enumerate(names) if n not in WRIST_JOINTS],
            self.topic(wrist): [i for i, n in enumerate(names) if n in WRIST_JOINTS],
        }
        return {t: idx for t, idx in out.items() if idx}


#: The UDP datagram's schema, documented in docs/teleop.md; the version changes
#: whenever a field's meaning does.
UDP_SCHEMA, UDP_SCHEMA_VERSION = "shadowmap.teleop.joint_command", 1


def joint_state(cmd: Command, prefix: str = "rh_") -> dict:
    """A ROS 2 sensor_msgs/msg/JointState's fields, the names prefixed as Shadow's."""
    return {
        "header": {"stamp": ros_time(cmd.stamp), "frame_id": ""},
        "name": [prefix + n for n in cmd.names],
        "position": [float(x) for x in cmd.q],
        "velocity": [],
        "effort": [],
    }


def udp_datagram(cmd: Command, prefix: str = "rh_") -> dict:
    """The UDP sink's datagram (schema ``shadowmap.teleop.joint_command``, version 1).

    The ROS 2 ``sensor_msgs/msg/JointState`` fields under ``joint_state``, and
    beside them what a JointState cannot carry: the command's sequence number,
    safety status and reason, and its source frame.
    """
    return {
        "schema": UDP_SCHEMA,
        "version": UDP_SCHEMA_VERSION,
        "seq": cmd.seq,
        "status": cmd.status,
        "reason": cmd.reason,
        "frame": cmd.frame,
        "joint_state": joint_state(cmd, prefix),
    }


class UdpSink(Sink):
    """One JSON datagram per command (:func:`udp_datagram`) for a robot-side bridge."""

    def __init__(self, host: str = "127.0.0.1", port: int = 9870, prefix: str = "rh_") -> None:
        if not 0 < int(port) < 65536:
            raise ValueError(f"UDP port must be in 1..65535, got {port}")
        self.addr, self.prefix = (host, int(port)), prefix
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.name = f"udp:{host}:{port}"

    def send(self, cmd: Command) -> None:
        try:
            self.sock.sendto(json.dumps(udp_datagram(cmd, self.prefix)).encode(), self.addr)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # no bridge listening yet, or a full buffer: UDP drops, the next command follows

    def close(self) -> None:
        self.sock.close()


def joint_trajectories(cmd: Command, opts: RosOptions | None = None) -> dict[str, dict]:
    """Topic -> a ROS 2 trajectory_msgs/msg/JointTrajectory's fields: one point, ``horizon`` ahead.

    The fields and nesting are the message definition's (``header.stamp``
    ``{sec, nanosec}``, ``joint_names``, ``points[]`` with ``positions``,
    ``velocities``, ``accelerations``, ``effort``, ``time_from_start``), so
    the dict maps one to one onto the message.
    """
    opts = opts or RosOptions()
    stamp = ros_time(cmd.stamp) if opts.stamp else {"sec": 0, "nanosec": 0}
    return {
        topic: {
            "header": {"stamp": dict(stamp), "frame_id": ""},
            "joint_names": [opts.prefix + cmd.names[i] for i in idx],
            "points": [
                {
                    "positions": [float(cmd.q[i]) for i in idx],
                    "velocities": [],
                    "accelerations": [],
                    "effort": [],
                    "time_from_start": ros_time(opts.horizon),
                }
            ],
        }
        for topic, idx in opts.targets(cmd.names).items()
    }


class Ros2Sink(Sink):
    """trajectory_msgs/msg/JointTrajectory to ROS 2 joint_trajectory_controllers via rclpy."""

    def __init__(
        self,
        opts: RosOptions | None = None,
        node_name: str = "shadowmap_teleop",
        names: tuple[str, ...] | None = None,
    ) -> None:
        try:
            import rclpy
            from builtin_interfaces.msg import Duration, Time
            from std_msgs.msg import Header
            from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        except ImportError as e:
            raise RuntimeError(
                "the ros2 sink needs a sourced ROS 2 environment "
                "(rclpy, trajectory_msgs, builtin_interfaces, std_msgs)"
            ) from e
        self.opts = opts or RosOptions()
        self._types = (JointTrajectory, JointTrajectoryPoint, Header, Time, Duration)
        self._rclpy = rclpy
        self._own_context = not rclpy.ok()
        if self._own_context:
            rclpy.init()
        self.node = rclpy.create_node(node_name)
        if names is None:
            names = JOINT_NAMES
        self.pubs = {
            t: self.node.create_publisher(JointTrajectory, t, 10) for t in self.opts.targets(names)
        }
        self.name = "ros2:" + ",".join(self.pubs)

    def message(self, fields: dict):
        """The rclpy JointTrajectory of :func:`joint_trajectories`' fields."""
        JointTrajectory, JointTrajectoryPoint, Header, Time, Duration = self._types
        h = fields["header"]
        return JointTrajectory(
            header=Header(stamp=Time(**h["stamp"]), frame_id=h["frame_id"]),
            joint_names=list(fields["joint_names"]),
            points=[
                JointTrajectoryPoint(
                    positions=p["positions"],
                    velocities=p["velocities"],
                    accelerations=p["accelerations"],
                    effort=p["effort"],
                    time_from_start=Duration(**p["time_from_start"]),
                )
                for p in fields["points"]
            ],
        )

    def send(self, cmd: Command) -> None:
        for topic, fields in joint_trajectories(cmd, self.opts).items():
            pub = self.pubs.get(topic)
            if pub is not None:
                pub.publish(self.message(fields))

    def close(self) -> None:
        self.node.destroy_node()
        if self._own_context and self._rclpy.ok():
            self._rclpy.shutdown()


SINK_SPECS = "jsonl[:PATH|-], udp[:HOST:PORT], ros2[:CONTROLLER|:/TOPIC], preview:DIR, video:DIR"


def open_sink(spec: str, hand=None, ros: RosOptions | None = None) -> Sink:
    """One sink of its spec (:data:`SINK_SPECS`); ``ros`` names joints for ``ros2`` and ``udp``.

    ``ros2:CONTROLLER`` publishes to ``/CONTROLLER/joint_trajectory`` (the
    fingers' controller with ``ros.split``), ``ros2:/TOPIC`` to that topic.
    """
    ros = ros or RosOptions()
    kind, _, arg = spec.partition(":")
    if kind == "jsonl":
        return JsonLinesSink(arg or "-")
    if kind == "udp":
        host, _, port = arg.rpartition(":") if arg else ("", "", "")
        try:
            return UdpSink(host or "127.0.0.1", int(port or 9870), ros.prefix)
        except ValueError as e:
            raise SpecError(f"sink {spec!r}: expected udp:HOST:PORT ({e})") from None
    if kind == "ros2":
        if arg:
            try:
                ros = replace(ros, controller=arg)
            except ValueError as e:
                raise SpecError(f"sink {spec!r}: {e}") from None
        return Ros2Sink(ros)
    if kind in ("preview", "video"):
        from .preview import PreviewSink

        return PreviewSink(
            arg or "preview", hand=hand, mode="png" if kind == "preview" else "video"
        )
    raise SpecError(f"unknown sink {spec!r}; choose {SINK_SPECS}")
