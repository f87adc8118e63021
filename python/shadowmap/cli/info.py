"""``shadowmap info``: a hand model's joints, their limits, and its link count."""

from __future__ import annotations

import argparse

import numpy as np


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print a hand model's joints and limits, and its link count")
    p.add_argument("--urdf", help="URDF file (default: the bundled Shadow hand)")
    p.add_argument("--package-path", action="append", default=[], help="package:// search dir")
    p.set_defaults(func=run)


def describe(hand) -> str:
    lines = [f"{hand.name}: {hand.dof} joints, {len(hand.link_names)} links"]
    lines.append(f"{'joint':<10} {'lower':>9} {'upper':>9}  (rad)")
    for name, lo, hi in zip(hand.joint_names, hand.lower, hand.upper, strict=True):
        lines.append(f"{name:<10} {lo:>9.4f} {hi:>9.4f}")
    lines += [f"warning: {w}" for w in hand.geometry_warnings]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from shadowmap import ShadowHand
    from shadowmap.cli import need_dir, need_file

    need_file(args.urdf, "--urdf")
    for d in args.package_path:
        need_dir(d, "--package-path")
    hand = ShadowHand(args.urdf, package_paths=args.package_path)
    print(describe(hand))
    np.set_printoptions(precision=4, suppress=True)
    return 0
