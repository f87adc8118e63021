"""Does a loss on each frame's worst joint lift the paper's metric? Heads on one frozen estimator.

    PYTHONPATH=python python studies/worst_joint.py --init runs/keypose21 --data data/s256 \
        --weights 0 0.25 0.5 1 2 --passes 2 --epochs 6 --lr 3e-4 --seed 23 --out runs/worst

The paper's table counts a frame only when every joint is within the threshold,
while an l1 loss weighs every joint error alike. ``worst_joint_l1`` adds each
frame's largest joint error (learning/keypose.py). Here the estimator of
``--init`` is frozen and run once over ``--passes`` augmented passes of the
training split and once over validation (``Keypose.cache``, what ``train
--freeze keypoints --cache-passes`` does), then one head per weight (0: plain
l1, the control) trains from ``--init``'s head with the same seed and
schedule. Each is a run folder (``OUT/w<weight>``) that ``shadowmap export``
and ``evaluate`` read; its ``study.json`` records the weight (its config
says ``l1-worst``, which rebuilds with the library's ``choices.WORST_WEIGHT``).
Results: docs/teachnet.md, "The worst joint".
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from functools import partial
from pathlib import Path

import torch
import torch.nn.functional as F

from shadowmap.learning.config import TrainConfig
from shadowmap.learning.data import joint_space_of, open_split
from shadowmap.learning.keypose import worst_joint_l1
from shadowmap.learning.runs import DONE_FILE, load_run, write_config
from shadowmap.learning.train import Trainer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--init", required=True, help="a keypose run: its estimator and head")
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.25, 0.5, 1.0])
    ap.add_argument("--passes", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--seed", type=int, default=23)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    run = load_run(args.init)
    base = TrainConfig.from_dict(run.config, legacy=True)
    model = run.model
    model.freeze("keypoints")
    train_set = open_split(args.data, "train", train=True)
    val_set = open_split(args.data, "val", train=False)
    space = joint_space_of(train_set)
    t = time.perf_counter()
    train_cache = model.cache(train_set, args.passes, args.seed)
    val_cache = model.cache(val_set, 1)
    print(f"cached {len(train_cache)} + {len(val_cache)} items in {time.perf_counter() - t:.0f} s")
    rows = []
    for w in args.weights:
        out = args.out / f"w{w:g}"
        cfg = dataclasses.replace(
            base,
            data=args.data,
            out=str(out),
            init=args.init,
            freeze="keypoints",
            cache_passes=0,  # the cache above, built once for every weight
            epochs=args.epochs,
            lr=args.lr,
            batch_size=256,
            workers=0,
            seed=args.seed,
            threads=args.threads,
            patience=0,
            model=dataclasses.replace(base.model, joint_loss="l1-worst" if w else "l1"),
        )
        trainer = Trainer(cfg, train_cache, val_cache, space)
        trainer.model.joint_loss = partial(worst_joint_l1, weight=w) if w else F.l1_loss
        out.mkdir(parents=True, exist_ok=True)
        write_config(out, cfg.to_dict())
        (out / "study.json").write_text(json.dumps({"worst_weight": w, "passes": args.passes}))
        t = time.perf_counter()
        last = trainer.fit()
        (out / DONE_FILE).write_text(json.dumps({"reason": trainer.stop_reason, "last": last}))
        rows.append((w, last, time.perf_counter() - t))
    print("\n| worst-joint weight | val < 0.1 / 0.15 / 0.2 rad | mean error | minutes |")
    print("|---|---|---|---|")
    for w, r, s in rows:
        cells = " / ".join(f"{100 * r[f'val_max_err_below_{x:g}']:.2f}" for x in (0.1, 0.15, 0.2))
        print(f"| {w:g} | {cells} % | {r['val_mean_abs_err']:.4f} rad | {s / 60:.1f} |")


if __name__ == "__main__":
    main()
