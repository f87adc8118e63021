"""``shadowmap build-dataset``: paired human/robot depth data into a zarr store."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "build-dataset",
        help="build (or resume) a paired human/robot dataset",
        description="Builds, or resumes with the same command, a dataset store at --out.",
    )
    p.add_argument("--source", choices=("synthetic", "bighand"), required=True)
    p.add_argument("--n", type=int, help="pairs (synthetic) or first frames (bighand)")
    p.add_argument("--root", type=Path, help="BigHand2.2M folder (any subset)")
    p.add_argument("--out", type=Path, required=True, help="dataset directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--subjects", type=int, default=8, help="synthetic hand shapes")
    p.add_argument(
        "--noise", choices=("structured_light", "active_stereo", "none"), default="structured_light"
    )
    p.add_argument(
        "--motion",
        choices=("frames", "sequences"),
        default="frames",
        help="synthetic: i.i.d. frames, or continuous 30 Hz clips of 256 frames",
    )
    p.add_argument(
        "--split",
        choices=("subject", "frame"),
        help="split protocol: held-out subjects, or random frames 80/10/10 (default: frame "
        "for --motion sequences, else subject; BigHand without subject ids: frame)",
    )
    p.add_argument("--chunk", type=int, default=512, help="pairs per build chunk")
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler address (distributed build)")
    p.add_argument(
        "--dask-local", type=int, metavar="N", help="a local Dask cluster of N processes"
    )
    p.add_argument(
        "--retarget",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="retargeting option (VALUE as JSON), repeatable",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def _options(items: list[str]) -> dict:
    from shadowmap.cli import UsageError

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--retarget expects KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def check_args(args: argparse.Namespace) -> None:
    """Option errors named by their option, before any work."""
    from shadowmap.cli import UsageError, need_dir, need_writable
    from shadowmap.dataset.store import MANIFEST
    from shadowmap.retarget import RetargetOptions

    if args.source == "bighand" and args.root is None:
        raise UsageError("--source bighand needs --root (the BigHand2.2M folder)")
    if args.source == "synthetic" and args.n is None:
        raise UsageError("--source synthetic needs --n (how many pairs)")
    for name in ("n", "chunk"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise UsageError(f"--{name} must be >= 1, got {getattr(args, name)}")
    known = [f.name for f in dataclasses.fields(RetargetOptions)]
    for key in _options(args.retarget):
        if key not in known:
            raise UsageError(f"--retarget {key}: unknown key; known: {', '.join(known)}")
    if args.root is not None and not args.root.is_file():  # an annotation file is fine too
        need_dir(args.root, "--root")
    # creating through a symlink fails half-way; resuming through one works
    if args.out.is_symlink() and not (args.out / MANIFEST).is_file():
        raise UsageError(f"--out {args.out} is a symlink; give its target: {args.out.resolve()}")
    need_writable(args.out, "--out")


def run(args: argparse.Namespace) -> int:
    from shadowmap.dataset import build
    from shadowmap.dataset.pipeline import PipelineConfig, TeachNetPairs

    check_args(args)
    try:
        config = PipelineConfig(
            source=args.source,
            n=args.n,
            root=None if args.root is None else str(args.root.resolve()),
            seed=args.seed,
            subjects=args.subjects,
            noise=args.noise,
            retarget=_options(args.retarget),
            motion=args.motion,
            split=args.split,
        )
        producer = TeachNetPairs(config)
        kwargs = dict(chunk=args.chunk, progress=not args.no_progress)
        if args.dask or args.dask_local:
            from shadowmap.cli import need_extra

            need_extra("distributed", "dask", "distributed")
            from distributed import Client, LocalCluster

            from shadowmap.dataset.distributed import build_distributed

            if args.dask:
                client = Client(args.dask)
            else:
                client = Client(local_cluster(LocalCluster, args.dask_local))
            with client:
                summary = build_distributed(args.out, producer, client, **kwargs)
        else:
            summary = build(args.out, producer, workers=args.workers, **kwargs)
    except ModuleNotFoundError as e:  # the rest reaches shadowmap.cli.main's error path
        if e.name != "distributed":
            raise
        raise RuntimeError(f"--dask and --dask-local need dask's distributed ({e})") from e
    print(format_summary(summary, args.out))
    return 0


def local_cluster(cls, n: int):
    """``--dask-local``: scheduler and dashboard on loopback only (the dashboard
    has no authentication; distributed's default binds it on every interface)."""
    return cls(
        n_workers=n, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:8787"
    )


# What the summary's statistics measure (shadowmap.RetargetDiagnostics).
STAT_UNITS = {
    "residual": "largest goal error per pair, m (rad for direction goals)",
    "min_distance": "smallest signed link distance, m; < 0: penetration",
    "iterations": "retargeting solver iterations",
}


def format_summary(s: dict, out: Path) -> str:
    rate = s["pairs"] / s["seconds"] if s["seconds"] > 0 else float("nan")
    lines = [
        f"{out}: {s['pairs']} pairs in {s['chunks_done']}/{s['chunks']} chunks "
        f"({s['chunks_resumed']} from an earlier run), {s['seconds']:.1f} s this run",
        f"  candidates {s['attempts']}, rejects: "
        + (", ".join(f"{k} {v}" for k, v in s["rejects"].items() if v) or "none"),
        f"  {s['bytes'] / 1e6:.1f} MB, {s['bytes_per_pair'] / 1e3:.1f} kB per pair; "
        f"{rate:.1f} pairs/s over this run",
    ]
    for name, st in s.get("stats", {}).items():
        if "mean" in st:
            unit = f" ({STAT_UNITS[name]})" if name in STAT_UNITS else ""
            lines.append(
                f"  {name}: mean {st['mean']:.4g}, p95 {st['p95']:.4g}, max {st['max']:.4g}{unit}"
            )
    if "splits" in s:
        note = f" ({s['protocol_note']})" if "protocol_note" in s else ""
        lines.append(f"  split protocol: {s.get('protocol', 'subject')}{note}")
    for name, sp in s.get("splits", {}).items():
        lines.append(f"  {name}: {sp['pairs']} pairs, subjects {sp['subjects']}")
    if not s["complete"]:
        lines.append("  incomplete: run the same command again to continue")
    return "\n".join(lines)
