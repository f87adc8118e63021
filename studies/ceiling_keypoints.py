"""Ceiling of the mapping: how well the TRUE human keypoints predict the robot joint targets.

    PYTHONPATH=python python studies/ceiling_keypoints.py DATASET [--epochs 60]

An MLP (63 -> 512 -> 512 -> 512 -> active joints) from the 21 ground-truth
keypoints, wrist-relative in the camera frame and in a palm frame, trained on
the dataset's training subjects and scored on its test subject with the
paper's high-precision table. Not a benchmark of speed: it bounds what any
image network can reach on these labels (docs/study.md, third pass).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from shadowmap.dataset.torch_dataset import PairDataset
from shadowmap.learning.data import joint_space_of


def palm_frame(kp: np.ndarray) -> np.ndarray:
    """(n, 21, 3) keypoints in a palm frame: y wrist -> middle knuckle, z the palm normal."""
    w, index, middle, little = kp[:, 0], kp[:, 2], kp[:, 3], kp[:, 5]
    y = middle - w
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.cross(index - little, y)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    r = np.stack([np.cross(y, z), y, z], 1)
    return np.einsum("nij,nkj->nki", r, kp - w[:, None])


def fit(x: np.ndarray, y: np.ndarray, epochs: int) -> torch.nn.Module:
    torch.manual_seed(0)
    xt, yt = torch.tensor(x), torch.tensor(y)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 512), torch.nn.ReLU(),
        torch.nn.Linear(512, 512), torch.nn.ReLU(),
        torch.nn.Linear(512, 512), torch.nn.ReLU(),
        torch.nn.Linear(512, y.shape[1]),
    )  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    per = len(xt) // 256
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, 2e-3, total_steps=epochs * per)
    for _ in range(epochs):
        p = torch.randperm(len(xt))
        for b in range(per):
            i = p[b * 256 : (b + 1) * 256]
            loss = ((net(xt[i]) - yt[i]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
    return net


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data")
    ap.add_argument("--epochs", type=int, default=60)
    args = ap.parse_args()
    train, test = PairDataset(args.data, "train"), PairDataset(args.data, "test")
    space = joint_space_of(train)
    act = list(space.active)
    for frame, f in (("camera", lambda k: k - k[:, :1]), ("palm", palm_frame)):
        xs = [f(d.human_kp.astype(np.float64)).reshape(len(d), -1) / 100.0 for d in (train, test)]
        t = time.perf_counter()
        net = fit(xs[0].astype(np.float32), train.joints[:, act], args.epochs)
        with torch.no_grad():
            err = net(torch.tensor(xs[1].astype(np.float32))) - torch.tensor(test.joints[:, act])
        mx = err.abs().max(1).values
        table = " / ".join(f"{(mx < th).float().mean() * 100:.2f}" for th in (0.1, 0.15, 0.2))
        print(
            f"{frame:<6} frame: max err < 0.1 / 0.15 / 0.2 rad: {table} %, "
            f"mean {err.abs().mean():.4f} rad ({len(xs[0])} train, {len(xs[1])} test pairs, "
            f"{time.perf_counter() - t:.0f} s)"
        )


if __name__ == "__main__":
    main()
