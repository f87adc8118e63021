"""``shadowmap synth``: writes synthetic human hands as a BigHand2.2M folder."""

from __future__ import annotations

import argparse
import re
import shutil
import time
from pathlib import Path

# What synth writes (both layouts); --overwrite deletes nothing else.
_TOP = re.compile(r"Subject_\d+|images|Training_Annotation\.txt")
_INSIDE = re.compile(r"annotation\.txt|image_D\d+\.png")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="write synthetic human hand frames in BigHand layout")
    p.add_argument("--out", type=Path, required=True, help="output folder (absent or empty)")
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--subjects", type=int, default=8)
    p.add_argument("--layout", choices=("subjects", "single"), default="subjects")
    p.add_argument(
        "--noise", choices=("structured_light", "active_stereo", "none"), default="structured_light"
    )
    p.add_argument("--clutter", type=float, default=0.0, help="probability of body/table planes")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the BigHand data in a non-empty --out (only files synth writes)",
    )
    p.set_defaults(func=run)


def _foreign(out: Path) -> list[str]:
    """Entries of ``out`` that synth would not have written."""
    bad = []
    for entry in out.iterdir():
        if not _TOP.fullmatch(entry.name) or entry.is_symlink():
            bad.append(entry.name)
        elif entry.is_dir():
            bad += [
                f"{entry.name}/{e.name}"
                for e in entry.iterdir()
                if not (_INSIDE.fullmatch(e.name) and e.is_file() and not e.is_symlink())
            ]
        elif entry.name != "Training_Annotation.txt":
            bad.append(entry.name)
    return bad


def _clear(out: Path, overwrite: bool) -> str | None:
    """Makes ``out`` ready (absent or emptied); a reason to refuse otherwise."""
    if not out.exists():
        return None
    if not out.is_dir():
        return f"{out} exists and is not a folder"
    if not any(out.iterdir()):
        return None
    if not overwrite:
        return f"{out} is not empty; refusing to write into it (--overwrite replaces its frames)"
    foreign = _foreign(out)
    if foreign:
        return f"{out} holds {', '.join(foreign[:3])}, which synth did not write; not deleting it"
    for entry in out.iterdir():
        if entry.is_dir():
            shutil.rmtree(entry)
        else:
            entry.unlink()
    return None


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import UsageError
    from shadowmap.data.noise import DepthNoise
    from shadowmap.data.synthetic import SyntheticHands

    if args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    refusal = _clear(args.out, args.overwrite)
    if refusal:
        raise UsageError(refusal)
    noise = None if args.noise == "none" else getattr(DepthNoise, args.noise)()
    gen = SyntheticHands(args.seed, args.subjects, noise=noise, clutter=args.clutter)
    t = time.perf_counter()
    gen.write(args.out, args.frames, layout=args.layout)
    dt = time.perf_counter() - t
    print(f"wrote {args.frames} frames to {args.out} in {dt:.1f} s ({args.layout} layout)")
    return 0
