"""Does the joint head generalise to unseen hands better when it reads bone directions?

    PYTHONPATH=python python studies/head_inputs.py --data data/s32,data/s128,data/s128b \
        --val data/s32 data/s16b data/seq16 data/s128 data/s128b \
        --passes 2 --epochs 12 --lr 1e-3 --seeds 5 6 --out runs/heads --cache runs/heads.pt

The labels keep the human's segment directions at the robot's lengths
(docs/mapping.md), so they depend on where each bone points, not on how long
it is; the head reads palm-frame positions, which also carry the hand's size
and proportions, and must learn to ignore them from the training shapes.
``--head-bones`` (learning/joint_head.py) adds each bone's unit direction.
Here the bundled model's estimator is frozen and run once over ``--passes``
augmented passes of the training split and once over each ``--val`` set's
validation split (``Keypose.cache``); then, per seed, two new heads with the
bundled model's other settings train on that cache with the same seed and
schedule, one without bones (the control) and one with. Two more arms
fine-tune the bundled head itself on the same cache (the usual head stage):
as it is, and widened to read bones (``JointHead.load_without_bones``: the
bone inputs start at weight 0, so it starts as the bundled head). A last arm
fine-tunes the bundled head with the worst-joint term on the members' mean,
the output the metric scores, instead of on each member's own output.
Each is a run folder (``OUT/<arm>-s<seed>``) that ``shadowmap export`` and
``evaluate`` read. Results: docs/teachnet.md, "Bone directions".
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch

from shadowmap.learning.config import TrainConfig
from shadowmap.learning.data import joint_space_of, open_split
from shadowmap.learning.keypose import FeatureCache
from shadowmap.learning.runs import DONE_FILE, build_model, init_weights, stored_model, write_config
from shadowmap.learning.train import Trainer

THRESHOLDS = (0.1, 0.15, 0.2)
ARMS = ("bundled-tuned", "bones-tuned", "mean-worst-tuned", "positions", "bones")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="training sets, joined by commas")
    ap.add_argument("--val", nargs="+", required=True, help="sets whose val splits score")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--passes", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--tune-epochs", type=int, default=6, help="the reference fine-tune")
    ap.add_argument("--tune-lr", type=float, default=3e-4)
    ap.add_argument("--seeds", type=int, nargs="+", default=[5])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    ap.add_argument("--cache", type=Path, help="a .pt file: the estimator outputs, kept")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    # the bundled model's settings as a run records them (missing keys: their defaults then)
    base = TrainConfig.from_dict(
        {
            "data": args.data, "out": "", "variant": "keypose", "freeze": "keypoints",
            "batch_size": 256, "workers": 0, "threads": args.threads, "patience": 0,
            "model": stored_model("bundled"),
        },
        legacy=True,
    )  # fmt: skip
    bundled = base.model
    train_set = open_split(args.data, "train", train=True)
    space = joint_space_of(train_set)
    model = build_model("keypose", bundled, space)
    init_weights(model, "bundled", "keypose", space)
    model.freeze("keypoints")
    t = time.perf_counter()
    key = {"data": args.data, "passes": args.passes, "seed": args.seeds[0], "val": args.val}
    if args.cache and args.cache.is_file() and (kept := torch.load(args.cache))["key"] == key:
        train_cache = FeatureCache(kept["train"])
        vals = {v: FeatureCache(c) for v, c in kept["val"].items()}
    else:
        train_cache = model.cache(train_set, args.passes, seed=args.seeds[0])
        vals = {v: model.cache(open_split(v, "val", train=False), 1) for v in args.val}
        if args.cache:
            val = {v: c.tensors for v, c in vals.items()}
            torch.save({"key": key, "train": train_cache.tensors, "val": val}, args.cache)
    print(f"cached {len(train_cache)} items + {sum(map(len, vals.values()))} in "
          f"{time.perf_counter() - t:.0f} s", flush=True)  # fmt: skip
    first_val = vals[args.val[0]]
    arms = [
        (a, seed, a.startswith("bones"), a.endswith("tuned"))
        for seed in args.seeds
        for a in ARMS
        if a in args.arms
    ]
    rows = []
    for name, seed, bones, tune in arms:
        out = args.out / f"{name}-s{seed}"
        cfg = dataclasses.replace(
            base,
            out=str(out),
            init="bundled" if tune else "",
            epochs=args.tune_epochs if tune else args.epochs,
            lr=args.tune_lr if tune else args.lr,
            seed=seed,
            model=dataclasses.replace(
                bundled,
                head_bones=bones,
                joint_loss="l1-worst-mean" if name.startswith("mean-worst") else bundled.joint_loss,
            ),
        )
        trainer = Trainer(cfg, train_cache, first_val, space)
        # a new head on the bundled estimator (kept in the run, so export reads it)
        trainer.model.keypoints.load_state_dict(model.keypoints.state_dict())
        out.mkdir(parents=True, exist_ok=True)
        write_config(out, cfg.to_dict())
        t = time.perf_counter()
        last = trainer.fit()
        (out / DONE_FILE).write_text(json.dumps({"reason": trainer.stop_reason, "last": last}))
        scores = {}
        for v, cache in vals.items():
            trainer.val_set = cache
            scores[v] = trainer.validate()
        (out / "study.json").write_text(json.dumps({"bones": bones, "val": scores}, indent=1))
        rows.append((name, seed, scores, time.perf_counter() - t))
        print(f"{name} seed {seed}: {time.perf_counter() - t:.0f} s", flush=True)
    print("\n| head | seed | " + " | ".join(f"`{Path(v).name}`" for v in args.val) + " | minutes |")
    print("|---|---|" + "---|" * len(args.val) + "---|")
    for name, seed, scores, s in rows:
        cells = []
        for v in args.val:
            r = scores[v]
            below = " / ".join(f"{100 * r[f'val_max_err_below_{x:g}']:.2f}" for x in THRESHOLDS)
            cells.append(f"{below} %, {r['val_mean_abs_err']:.4f}")
        print(f"| {name} | {seed} | " + " | ".join(cells) + f" | {s / 60:.1f} |")


if __name__ == "__main__":
    main()
