"""What a frame split gives away: test frames scored by copying a training label.

For each test pair of a built store (under its own split protocol), two
predictors that never see an image: the label of the training pair nearest
in source frame index within the same 256-frame clip (``--motion
sequences`` sets; none if the clip has no training pair), and the mean
training label. On a frame split of sequences the first is a temporal
neighbour a few frames away; the table shows how much of the high-precision
score that alone earns.

    PYTHONPATH=python python studies/protocol_leak.py --data DIR [--split test]
"""

from __future__ import annotations

import argparse

import numpy as np

from shadowmap.data.synthetic import CLIP_FRAMES
from shadowmap.dataset.torch_dataset import PairDataset
from shadowmap.learning.metrics import HIGH_PRECISION, below_key, summary


def neighbour_labels(train_idx, train_q, test_idx):
    """Per test frame: the nearest training frame of its clip (label, distance in frames)."""
    q = np.full((len(test_idx), train_q.shape[1]), np.nan)
    gap = np.full(len(test_idx), np.inf)
    clip = train_idx // CLIP_FRAMES
    for j, i in enumerate(test_idx):
        same = np.flatnonzero(clip == i // CLIP_FRAMES)
        if len(same):
            k = same[np.argmin(np.abs(train_idx[same] - i))]
            q[j], gap[j] = train_q[k], abs(train_idx[k] - i)
    return q, gap


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="a build-dataset folder")
    ap.add_argument("--split", default="test")
    args = ap.parse_args()
    train, test = PairDataset(args.data, "train"), PairDataset(args.data, args.split)
    attrs = train.store.group().attrs.asdict()["shadowmap"]
    names = attrs["joint_names"]
    active = [names.index(n) for n in attrs["retarget_options"]["active_joints"]]
    idx = train.store.group()["source_index"][:]
    q, gap = neighbour_labels(idx[train.slots], train.joints, idx[test.slots])
    has = np.isfinite(gap)
    mean = np.broadcast_to(train.joints.mean(0), test.joints.shape)
    away = np.median(gap[has]) if has.any() else float("nan")
    print(f"{args.data}: {test.protocol} split of {test.motion}, {len(test)} {args.split} pairs, "
          f"{len(train)} train; {has.mean():.0%} have a training frame in their clip, "
          f"median {away:.0f} frames away")  # fmt: skip
    head = " | ".join(f"< {t:g} rad" for t in HIGH_PRECISION)
    print(f"| predictor | {head} | mean abs err (rad) |\n|---|---|---|---|---|")
    rows = {"nearest training frame of the clip": (q[has], test.joints[has]),
            "mean training label": (mean, test.joints)}  # fmt: skip
    for name, (pred, true) in rows.items():
        if not len(pred):
            print(f"| {name} | - | - | - | - |")
            continue
        s = summary(np.abs(pred - true)[:, active])
        cells = " | ".join(f"{100 * s[below_key(t)]:.2f} %" for t in HIGH_PRECISION)
        print(f"| {name} | {cells} | {s['mean_abs_err']:.4f} |")


if __name__ == "__main__":
    main()
