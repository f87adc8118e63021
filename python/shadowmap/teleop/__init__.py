"""Teleoperation: depth frames in, safe Shadow hand commands out.

``TeleopLoop(source, predictor, guard, sinks).run()`` is the whole loop; see
``shadowmap teleop --help`` for the command line.
"""

from .command import Command, Sink
from .filters import JointLimits, OneEuroFilter, VelocityLimiter, coupled_pairs
from .loop import LoopOptions, TeleopLoop
from .predictor import (
    ConstantPredictor,
    FunctionPredictor,
    OnnxPredictor,
    Predictor,
    RollAveraged,
    SequencePredictor,
    TorchPredictor,
    load_predictor,
)
from .record import Recorder, Session, load_session
from .safety import (
    CollisionChecker,
    CoreCollision,
    SafetyGuard,
    Verdict,
    command_violations,
    make_guard,
)
from .sinks import (
    JsonLinesSink,
    Ros2Sink,
    RosOptions,
    UdpSink,
    joint_state,
    joint_trajectories,
    open_sink,
    udp_datagram,
)
from .sources import (
    ArraySource,
    Frame,
    PngFolderSource,
    RealSenseSource,
    Source,
    SyntheticSource,
    file_source,
    open_source,
    save_frames,
)
from .stats import JointErrors, Summary

__all__ = [
    "ArraySource",
    "CollisionChecker",
    "Command",
    "ConstantPredictor",
    "CoreCollision",
    "Frame",
    "FunctionPredictor",
    "JointErrors",
    "JointLimits",
    "JsonLinesSink",
    "LoopOptions",
    "OneEuroFilter",
    "OnnxPredictor",
    "PngFolderSource",
    "Predictor",
    "RealSenseSource",
    "Recorder",
    "RollAveraged",
    "Ros2Sink",
    "RosOptions",
    "SafetyGuard",
    "SequencePredictor",
    "Session",
    "Sink",
    "Source",
    "Summary",
    "SyntheticSource",
    "TeleopLoop",
    "TorchPredictor",
    "UdpSink",
    "Verdict",
    "VelocityLimiter",
    "command_violations",
    "coupled_pairs",
    "file_source",
    "joint_state",
    "joint_trajectories",
    "load_predictor",
    "load_session",
    "make_guard",
    "open_sink",
    "open_source",
    "save_frames",
    "udp_datagram",
]
