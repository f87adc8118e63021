"""Where commands go, behind one small interface: ``Sink.send(cmd)``.

The loop runs each sink in its own thread (see ``loop.SinkWorker``), so a sink
may block or raise without stalling the loop or the other sinks.
"""

from __future__ import annotations

import abc
import json
import socket
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from .specs import SpecError


@dataclass(frozen=True)
class Command:
    """One safe command. ``q`` is in ``names`` order (the canonical joint order).

    The loop gives every sink its own copy (:meth:`isolated`) with read-only
    arrays: what one sink does to its command reaches nobody else.
    """

    seq: int
    t: float  # the loop's clock, s (time.perf_counter's scale); the speed limit holds on it
    stamp: float  # t on the wall clock (s since the epoch): differences equal t's exactly
    q: NDArray[np.float64]
    names: tuple[str, ...]
    status: str  # ok | clamped | projected | backed-off | hold
    reason: str = ""
    frame: int = -1  # source frame index, -1 when none (a stall)
    t_capture: float = float("nan")  # when its frame was captured (perf_counter)
    crop: NDArray[np.float32] | None = None  # the network input, for the preview

    def isolated(self) -> Command:
        """A copy with its own read-only ``q`` and ``crop``."""
        crop = None if self.crop is None else _read_only(self.crop)
        return replace(self, q=_read_only(self.q), crop=crop)

    def to_dict(self) -> dict:
        return {
            "seq": self.seq,
            "stamp": self.stamp,
            "frame": self.frame,
            "status": self.status,
            "reason": self.reason,
            "name": list(self.names),
            "position": [float(x) for x in self.q],
        }


def _read_only(a: NDArray) -> NDArray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


class Sink(abc.ABC):
    name = "sink"
    queue = (
        1  # commands kept while the sink is busy; 1 = only the newest (a robot wants no backlog)
    )

    @abc.abstractmethod
    def send(self, cmd: Command) -> None: ...

    def close(self) -> None:  # noqa: B027 (optional hook: most need no clean-up)
        pass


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


def joint_state(cmd: Command) -> dict:
    """A sensor_msgs/JointState-like dict (header stamp, name, position)."""
    sec = int(cmd.stamp)
    return {
        "header": {
            "seq": cmd.seq,
            "stamp": {"sec": sec, "nanosec": int((cmd.stamp - sec) * 1e9)},
            "frame_id": "",
        },
        "name": list(cmd.names),
        "position": [float(x) for x in cmd.q],
        "velocity": [],
        "effort": [],
        "status": cmd.status,
    }


class UdpSink(Sink):
    """JointState-like JSON datagrams for a robot-side bridge (one per command)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 9870) -> None:
        if not 0 < int(port) < 65536:
            raise ValueError(f"UDP port must be in 1..65535, got {port}")
        self.addr = (host, int(port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.name = f"udp:{host}:{port}"

    def send(self, cmd: Command) -> None:
        try:
            self.sock.sendto(json.dumps(joint_state(cmd)).encode(), self.addr)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # no bridge listening yet, or a full buffer: UDP drops, the next command follows

    def close(self) -> None:
        self.sock.close()


#: ROS topics of the real hand (REFERENCE section 1).
HAND_TOPIC = "/rh_trajectory_controller/command"
WRIST_TOPIC = "/rh_wr_trajectory_controller/command"


def trajectory_goals(cmd: Command, prefix: str = "rh_", horizon: float = 0.05) -> dict[str, dict]:
    """Topic -> JointTrajectory fields (names, one point reached ``horizon`` s ahead)."""
    out: dict[str, dict] = {}
    for topic, pick in (
        (HAND_TOPIC, lambda n: not n.startswith("WR")),
        (WRIST_TOPIC, lambda n: n.startswith("WR")),
    ):
        idx = [i for i, n in enumerate(cmd.names) if pick(n)]
        if idx:
            out[topic] = {
                "joint_names": [prefix + cmd.names[i] for i in idx],
                "positions": [float(cmd.q[i]) for i in idx],
                "time_from_start": (int(horizon), int((horizon - int(horizon)) * 1e9)),
            }
    return out


class Ros2Sink(Sink):
    """trajectory_msgs/JointTrajectory on the Shadow controllers' topics via rclpy."""

    def __init__(
        self,
        prefix: str = "rh_",
        horizon: float = 0.05,
        wrist: bool = True,
        node_name: str = "shadowmap_teleop",
    ) -> None:
        try:
            import rclpy
            from builtin_interfaces.msg import Duration
            from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        except ImportError as e:
            raise RuntimeError(
                "the ros2 sink needs a sourced ROS 2 environment (rclpy, trajectory_msgs)"
            ) from e
        self._types = (JointTrajectory, JointTrajectoryPoint, Duration)
        self._rclpy = rclpy
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(node_name)
        topics = [HAND_TOPIC] + ([WRIST_TOPIC] if wrist else [])
        self.pubs = {t: self.node.create_publisher(JointTrajectory, t, 10) for t in topics}
        self.prefix, self.horizon, self.name = prefix, horizon, "ros2"

    def send(self, cmd: Command) -> None:
        JointTrajectory, JointTrajectoryPoint, Duration = self._types
        for topic, g in trajectory_goals(cmd, self.prefix, self.horizon).items():
            if topic not in self.pubs:
                continue
            msg = JointTrajectory()
            msg.joint_names = g["joint_names"]
            pt = JointTrajectoryPoint()
            pt.positions = g["positions"]
            pt.time_from_start = Duration(
                sec=g["time_from_start"][0], nanosec=g["time_from_start"][1]
            )
            msg.points = [pt]
            self.pubs[topic].publish(msg)

    def close(self) -> None:
        self.node.destroy_node()


def open_sink(spec: str, hand=None) -> Sink:
    """``jsonl[:PATH|-]``, ``udp[:HOST:PORT]``, ``ros2``, ``preview:DIR`` or ``video:DIR``."""
    kind, _, arg = spec.partition(":")
    if kind == "jsonl":
        return JsonLinesSink(arg or "-")
    if kind == "udp":
        host, _, port = arg.rpartition(":") if arg else ("", "", "")
        try:
            return UdpSink(host or "127.0.0.1", int(port or 9870))
        except ValueError as e:
            raise SpecError(f"sink {spec!r}: expected udp:HOST:PORT ({e})") from None
    if kind == "ros2":
        return Ros2Sink()
    if kind in ("preview", "video"):
        from .preview import PreviewSink

        return PreviewSink(
            arg or "preview", hand=hand, mode="png" if kind == "preview" else "video"
        )
    raise SpecError(
        f"unknown sink {spec!r}; "
        "choose jsonl[:PATH], udp[:HOST:PORT], ros2, preview:DIR or video:DIR"
    )
