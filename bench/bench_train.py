"""Training throughput (pairs per second) of one optimisation step, per model and variant.

    PYTHONPATH=python python bench/bench_train.py [--models light] [--variants hard-late]

Times `Trainer._step` on a fixed pre-collated batch, so it measures the model,
losses and optimiser, not data loading (the dataset issue measures that).
Uses the CPU unless a GPU is present (then with the run's mixed precision).
Two-branch variants are timed both ways: trained jointly (the paper) and
teacher first (the default: the robot branch frozen, forward only).
"""

from __future__ import annotations

import argparse
import tempfile
import time

import torch
from torch.utils.data import default_collate

from shadowmap.learning.data import batch_to
from shadowmap.learning.fake import FakePairs
from shadowmap.learning.train import TrainConfig, Trainer
from shadowmap.learning.variants import VARIANTS, get_variant


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--models", nargs="+", default=["light"])
    ap.add_argument("--variants", nargs="+", default=["single-human", "hard-late", "soft-late"])
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--no-channels-last", action="store_true")
    ap.add_argument("--amp", default="auto", help="auto, off, bf16 (also on CPU), fp16")
    args = ap.parse_args()
    ds = FakePairs(args.batch_size)
    raw = default_collate([ds[i] for i in range(args.batch_size)])
    for model in args.models:
        for variant in args.variants:
            for th in args.threads:
                taught = variant in VARIANTS and get_variant(variant).two_branch
                modes = ["joint", "teacher first"] if taught else [""]
                for mode in modes:
                    cfg = TrainConfig.of(
                        data="fake:1",
                        out=tempfile.mkdtemp(),
                        variant=variant,
                        model=model,
                        batch_size=args.batch_size,
                        threads=th,
                        channels_last=not args.no_channels_last,
                        amp=args.amp,
                        teacher="",  # no teacher run here: frozen by hand below
                        share_head=mode != "teacher first",  # a frozen teacher's head is its own
                    )
                    tr = Trainer(cfg, ds, ds, ds.joint_space)
                    if mode == "teacher first":  # the robot branch runs forward only
                        tr.model.freeze_robot()
                    b = batch_to(raw, tr.device, tr.keys, cfg.channels_last)
                    for _ in range(3):
                        tr._step(b)
                    if tr.device.type == "cuda":
                        torch.cuda.synchronize()
                    t = time.perf_counter()
                    for _ in range(args.steps):
                        tr._step(b)
                    if tr.device.type == "cuda":
                        torch.cuda.synchronize()
                    rate = args.steps * args.batch_size / (time.perf_counter() - t)
                    amp = str(tr.amp).replace("torch.", "") if tr.amp else "fp32"
                    where = f"{tr.device.type} {amp} {th} thread(s)"
                    print(f"{model:<9} {variant:<13} {mode:<13} {where}: {rate:7.0f} pairs/s")


if __name__ == "__main__":
    main()
