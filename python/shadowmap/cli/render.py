"""``shadowmap render``: depth images of one hand pose from a camera set."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from shadowmap.cli import UsageError, need_dir, need_file, need_writable
from shadowmap.spec import CROP


def add_parser(sub: argparse._SubParsersAction) -> None:
    from shadowmap.render import GESTURES

    p = sub.add_parser(
        "render", help="write the depth views of a pose as 16-bit PNGs and a contact sheet"
    )
    pose = p.add_mutually_exclusive_group()
    pose.add_argument("--gesture", default="zero", choices=sorted(GESTURES), help="named pose")
    pose.add_argument(
        "--q",
        help="joint values in rad, 24 comma-separated (canonical order) or "
        "NAME=VALUE pairs (others 0), e.g. FFJ3=1.2,THJ4=0.8",
    )
    p.add_argument("--views", type=Path, help="camera-set JSON file (default: TeachNet's nine)")
    crop = f"cube {CROP.cube_mm:g} mm, {CROP.size}x{CROP.size}"
    p.add_argument("--crop", action="store_true", help=f"render hand-centred crops ({crop})")
    p.add_argument("--cube", type=float, default=CROP.cube_mm / 1000, help="crop cube side, m")
    p.add_argument("--size", type=int, default=CROP.size, help="crop side, pixels")
    p.add_argument("--urdf", help="URDF file (default: the bundled Shadow hand)")
    p.add_argument("--package-path", action="append", default=[], help="package:// search dir")
    p.add_argument("--out", type=Path, default=Path("out/render"), help="output folder")
    p.set_defaults(func=run)


def parse_q(text: str, hand) -> np.ndarray:
    """Joint vector from ``--q``: 24 numbers or NAME=VALUE pairs; clamped nowhere."""
    parts = [t.strip() for t in text.split(",") if t.strip()]
    if parts and all("=" in t for t in parts):
        q = np.zeros(hand.dof)
        for t in parts:
            name, value = t.split("=", 1)
            if name.strip() not in hand.joint_names:
                raise UsageError(f"--q: unknown joint {name.strip()!r}")
            q[hand.joint_names.index(name.strip())] = _number(value)
        return q
    q = np.array([_number(t) for t in parts])
    if q.shape != (hand.dof,):
        raise UsageError(f"--q: expected {hand.dof} values or NAME=VALUE pairs, got {len(q)}")
    return q


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"--q: {text.strip()!r} is not a number") from None


def run(args: argparse.Namespace) -> int:
    import cv2

    from shadowmap import ShadowHand
    from shadowmap.render import (
        contact_sheet,
        gesture,
        hand_center,
        load_cameras,
        save_depth_png,
        teachnet_views,
    )

    need_file(args.urdf, "--urdf")
    for d in args.package_path:
        need_dir(d, "--package-path")
    need_file(args.views, "--views")
    need_writable(args.out, "--out")
    hand = ShadowHand(args.urdf, package_paths=args.package_path)
    for w in hand.geometry_warnings:
        print(f"warning: {w}")
    q = parse_q(args.q, hand) if args.q else gesture(args.gesture, hand)
    outside = (q < hand.lower) | (q > hand.upper)
    if outside.any():
        names = [n for n, o in zip(hand.joint_names, outside, strict=True) if o]
        pose = "--q" if args.q else f"--gesture {args.gesture}"
        raise UsageError(f"{pose}: joint values outside the model's limits: {names}")
    cams = load_cameras(args.views) if args.views else teachnet_views()
    crop = hand_center(hand, q) if args.crop else None
    depth, labels = hand.render_depth(
        q, cams, crop=crop, cube=args.cube, size=args.size, return_labels=True
    )
    args.out.mkdir(parents=True, exist_ok=True)
    for i, d in enumerate(depth):
        save_depth_png(args.out / f"view{i}_depth.png", d)
    titles = [f"view {i}: {int((lab >= 0).sum())} px" for i, lab in enumerate(labels)]
    sheet = contact_sheet(list(depth), cols=3, titles=titles)
    cv2.imwrite(str(args.out / "contact_sheet.png"), sheet)
    print(f"wrote {len(depth)} depth PNGs (uint16 mm) and contact_sheet.png to {args.out}")
    return 0
