"""``shadowmap build-dataset``: paired human/robot depth data into a zarr store."""

from __future__ import annotations

import argparse
import json
import sys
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
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--retarget expects KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def run(args: argparse.Namespace) -> int:
    from shadowmap.dataset import StoreError, build
    from shadowmap.dataset.pipeline import PipelineConfig, TeachNetPairs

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
            from distributed import Client, LocalCluster

            from shadowmap.dataset.distributed import build_distributed

            if args.dask:
                client = Client(args.dask)
            else:
                client = Client(LocalCluster(n_workers=args.dask_local, threads_per_worker=1))
            with client:
                summary = build_distributed(args.out, producer, client, **kwargs)
        else:
            summary = build(args.out, producer, workers=args.workers, **kwargs)
    except (StoreError, ValueError, RuntimeError) as e:
        print(f"build-dataset: {e}", file=sys.stderr)
        return 2
    print(format_summary(summary, args.out))
    return 0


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
            lines.append(
                f"  {name}: mean {st['mean']:.4g}, p95 {st['p95']:.4g}, max {st['max']:.4g}"
            )
    if "splits" in s:
        note = f" ({s['protocol_note']})" if "protocol_note" in s else ""
        lines.append(f"  split protocol: {s.get('protocol', 'subject')}{note}")
    for name, sp in s.get("splits", {}).items():
        lines.append(f"  {name}: {sp['pairs']} pairs, subjects {sp['subjects']}")
    if not s["complete"]:
        lines.append("  incomplete: run the same command again to continue")
    return "\n".join(lines)
