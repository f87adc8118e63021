"""``shadowmap teleop``: depth camera to safe Shadow hand commands in real time."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from shadowmap.cli import ROLLS_HELP, roll_angles


def _positive(kind):
    """An argparse type: a finite number > 0 (a bad value is a usage error, exit 2)."""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be positive and finite, got {text}")
        return v

    return parse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "teleop", help="run the teleoperation loop (source -> network -> safety -> sinks)"
    )
    p.add_argument(
        "--source",
        default="synthetic",
        help="synthetic[:SEED], file:PATH (PNG folder, .npy, .npz) or realsense",
    )
    p.add_argument(
        "--model",
        default=None,
        help="exported model (.onnx, policy.pt, export folder) or training run; "
        "'home' holds the home pose (a dry run); default: the bundled model "
        "(shadowmap/models/keypose.onnx)",
    )
    p.add_argument(
        "--backend", choices=("auto", "torch", "onnx"), default="auto", help="auto picks the faster"
    )
    p.add_argument("--rolls", type=roll_angles, help=ROLLS_HELP)
    p.add_argument(
        "--sink",
        action="append",
        default=[],
        help="jsonl[:PATH|-], udp[:HOST:PORT], ros2[:CONTROLLER|:/TOPIC], preview:DIR, "
        "video:DIR (repeatable; default jsonl:-); schemas in docs/teleop.md",
    )
    ros = p.add_argument_group("ROS 2 and UDP sinks")
    ros.add_argument(
        "--ros-prefix",
        default="rh_",
        help="joint name prefix, as the robot's /joint_states: rh_ (default), lh_ or ''",
    )
    ros.add_argument(
        "--ros-horizon",
        type=_positive(float),
        default=0.05,
        help="time_from_start of each trajectory point, s (default 0.05)",
    )
    ros.add_argument(
        "--ros-split",
        action="store_true",
        help="the wrist to its own controller (PREFIXwr_trajectory_controller), "
        "the fingers to the ros2 sink's",
    )
    ros.add_argument(
        "--ros-wrist-controller",
        help="with --ros-split: the wrist's controller name (or /TOPIC)",
    )
    ros.add_argument(
        "--ros-stamp",
        action="store_true",
        help="stamp trajectories with the command's wall-clock time "
        "(clocks in sync with the robot); default zero, 'start on receipt'",
    )
    p.add_argument(
        "--record", type=Path, help="record the session (inputs and commands) into this folder"
    )
    p.add_argument("--record-frames", action="store_true", help="also record the raw depth frames")
    p.add_argument("--frames", type=_positive(int), help="stop after this many frames")
    p.add_argument("--duration", type=_positive(float), help="stop after this many seconds")
    p.add_argument(
        "--fps",
        type=float,
        help="pace file and synthetic sources at this rate, frames/s (default: file sources "
        "as fast as possible, the synthetic source at 30; realsense ignores it: 60)",
    )
    p.add_argument(
        "--vmax",
        type=_positive(float),
        help="velocity limit per joint, rad/s (default and maximum: the URDF's, 2.0)",
    )
    p.add_argument(
        "--min-cutoff",
        type=float,
        default=1.5,
        help="One Euro filter minimum cutoff, Hz (less jitter)",
    )
    p.add_argument(
        "--beta", type=float, default=0.5, help="One Euro filter speed coefficient (less lag)"
    )
    p.add_argument("--no-smoothing", action="store_true", help="turn the One Euro filter off")
    p.add_argument(
        "--margin",
        type=float,
        help="minimum link distance of a command, m (default: teleop.safety.MARGIN_M, 0.1 mm)",
    )
    p.add_argument("--no-display", action="store_true", help="no live rate line on stderr")
    p.add_argument("--summary", type=Path, help="write the summary as JSON here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shadowmap import ShadowHand
    from shadowmap.cli import CommandError, UsageError, message
    from shadowmap.teleop import (
        ConstantPredictor,
        JointErrors,
        LoopOptions,
        Recorder,
        RosOptions,
        TeleopLoop,
        load_predictor,
        make_guard,
        open_sink,
        open_source,
    )
    from shadowmap.teleop.predictor import bundled_model
    from shadowmap.teleop.safety import MARGIN_M
    from shadowmap.teleop.specs import SpecError

    if args.margin is None:
        args.margin = MARGIN_M
    try:
        hand = ShadowHand()
        try:  # --vmax above the hand's limits, bad filter settings: usage
            guard = make_guard(
                hand, args.vmax, args.min_cutoff, args.beta, args.margin, not args.no_smoothing
            )
        except ValueError as e:
            raise UsageError(str(e)) from e
        if args.model is None:
            args.model = str(bundled_model())
        if args.model == "home":
            predictor = ConstantPredictor(guard.home, name="home")
        else:
            predictor, times = load_predictor(args.model, args.backend, args.rolls)
            chosen = ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in times.items())
            print(f"[teleop] model {args.model}: {chosen}; using {predictor.name}", file=sys.stderr)
        try:
            ros = RosOptions(
                prefix=args.ros_prefix,
                horizon=args.ros_horizon,
                split=args.ros_split,
                wrist_controller=args.ros_wrist_controller,
                stamp=args.ros_stamp,
            )
        except ValueError as e:
            raise UsageError(str(e)) from e
        source = open_source(args.source, args.fps)
        sinks = [open_sink(s, hand, ros) for s in (args.sink or ["jsonl:-"])]
    except SpecError as e:  # a malformed --source / --sink: usage
        raise UsageError(str(e)) from e
    except (OSError, ValueError, RuntimeError) as e:  # loading the user's model, camera, sinks
        raise CommandError(message(e)) from e
    recorder = None
    if args.record:
        intr = source.intrinsics
        meta = {
            "source": getattr(source, "name", args.source),
            "model": args.model,
            "rolls": args.rolls,
            "intrinsics": {
                k: getattr(intr, k) for k in ("fx", "fy", "cx", "cy", "width", "height")
            },
            "joint_names": list(guard.limits.names),
            "vmax": guard.velocity.vmax.tolist(),
            "min_cutoff": args.min_cutoff,
            "beta": args.beta,
            "smoothing": not args.no_smoothing,
            "margin": args.margin,
        }
        shape = (intr.height, intr.width) if args.record_frames else None
        recorder = Recorder(args.record, meta, LoopOptions().crop.size, shape)
    errors = JointErrors(guard.limits.names)
    loop = TeleopLoop(
        source,
        predictor,
        guard,
        sinks,
        LoopOptions(display=not args.no_display),
        recorder,
        truth=lambda f: f.joints,
        errors=errors,
    )
    summary = loop.run(max_frames=args.frames, duration=args.duration)
    print(summary.format(), file=sys.stderr)
    if args.summary:
        args.summary.parent.mkdir(parents=True, exist_ok=True)
        args.summary.write_text(json.dumps(summary.to_dict(), indent=2, default=float) + "\n")
    return 0 if summary.ok else 1
