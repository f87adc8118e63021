"""Dataset benchmarks: build pairs/s end to end, store write rate, Dataset samples/s.

    python bench/bench_dataset.py --pairs 10000 --out /tmp/bench_ds   # real pipeline
    python bench/bench_dataset.py --store-only --pairs 4000            # store + loader alone

``--store-only`` builds with the tests' stand-in producer (100x100 images,
nine views, no retargeting or rendering) to measure what the store itself
costs (encoding, compression, writing) and the loader's rate; its bytes per
pair are not those of real renders.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch

from shadowmap.dataset import build
from shadowmap.dataset.torch_dataset import PairDataset, loader


def _cpu() -> float:
    own, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def loader_rate(root: Path, workers: int, epochs: int = 3, batch: int = 256) -> tuple[float, float]:
    """Samples/s (wall) and CPU seconds per sample (all processes), workers
    started and reaped inside the measurement so their CPU time is counted."""
    ds = PairDataset(root, "train")
    dl = loader(ds, batch, num_workers=workers, drop_last=True, persistent_workers=False)
    n, t, c = 0, time.perf_counter(), _cpu()
    for _ in range(epochs):
        for b in dl:
            n += len(b["human"])
    return n / (time.perf_counter() - t), (_cpu() - c) / n


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--pairs", type=int, default=10_000)
    p.add_argument("--chunk", type=int, default=512)
    p.add_argument("--out", type=Path, help="store directory (default: a temporary one)")
    p.add_argument("--store-only", action="store_true", help="stand-in producer, no Rust work")
    p.add_argument("--loader-workers", type=int, nargs="*", default=[2, 3])
    args = p.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_ds_")) / "d"
    if out.exists():
        shutil.rmtree(out)
    if args.store_only:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.support
        from tests.support.standin import StandIn

        producer = StandIn(args.pairs, size=100)
    else:
        from shadowmap.dataset.pipeline import PipelineConfig, TeachNetPairs

        producer = TeachNetPairs(PipelineConfig("synthetic", n=args.pairs))
    t = time.perf_counter()
    s = build(out, producer, chunk=args.chunk, progress=False)
    dt = time.perf_counter() - t
    kind = "store only (stand-in producer)" if args.store_only else "end to end (synthetic)"
    print(
        f"cores: {os.cpu_count()}, torch threads {torch.get_num_threads()}, load {os.getloadavg()}"
    )
    print(f"build {kind}: {s['pairs']} pairs in {dt:.1f} s = {s['pairs'] / dt:.1f} pairs/s")
    print(f"  {s['bytes'] / 1e6:.1f} MB on disk, {s['bytes_per_pair']:.0f} bytes per pair")
    print(f"  rejects {s['rejects']}")
    for w in args.loader_workers:
        rate, cpu = loader_rate(out, w)
        print(
            f"Dataset via loader(), {w} workers, batch 256: {rate:.0f} samples/s wall, "
            f"{cpu * 1e6:.0f} us CPU per sample (= {2 / cpu:.0f} samples/s on 2 idle cores)"
        )
    if args.out is None:
        shutil.rmtree(out.parent)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
