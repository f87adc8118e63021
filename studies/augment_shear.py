"""How far turning a crop about a fixed centre moves a hand's keypoints from a rigid turn.

The rotation augmentation (``shadowmap.vision.augment_batch``) turns each
keypoint's view ratios ``r = x/z - xc/zc`` (and y). Turning only those, about
a fixed crop centre (shadowmap's augmentation until 2026-12-23), leaves the
centre term of ``x - xc = r z + (xc/zc) (z - zc)`` unturned and so shears an
off-axis hand; a camera roll, which turns the centre's direction as well, is
a rigid turn. This script takes training pairs of a dataset, turns them both
ways and prints how far each point of the hand, relative to its crop centre,
lands from the rigid turn (docs/teachnet.md, "Rigid augmentation").

    PYTHONPATH=python python studies/augment_shear.py --data data/s32 [--n 4000]
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from shadowmap.dataset.torch_dataset import PairDataset
from shadowmap.vision import augment_batch
from shadowmap.vision.crop import view_ratios


def fixed_centre_turn(kp: np.ndarray, c: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """The keypoints turned about a fixed centre: the view ratios alone turn."""
    cd = c[:, :2] / c[:, 2:3]
    xy = (np.einsum("ij,nkj->nki", rot, view_ratios(kp, c)) + cd[:, None]) * kp[..., 2:3]
    return np.concatenate([xy, kp[..., 2:3]], axis=-1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="dataset folder (shadowmap build-dataset)")
    p.add_argument("--n", type=int, default=4000, help="training pairs sampled")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    data = PairDataset(args.data, "train", augment=False)
    rng = np.random.default_rng(args.seed)
    idx = np.sort(rng.choice(len(data), min(args.n, len(data)), replace=False))
    kp = data.human_kp[idx].astype(np.float64)
    c = data.center[idx].astype(np.float64)
    off = np.linalg.norm(c[:, :2] / c[:, 2:3], axis=1)
    print(f"{len(idx)} training pairs of {args.data}; crop centre off the optical axis")
    print(f"(|xc/zc|): median {np.median(off):.3f}, 90th percentile {np.percentile(off, 90):.3f}")
    print("| turn | per point: median / 99th percentile | the hand's farthest point: median |")
    print("|---|---|---|")
    blank = np.ones((len(idx), 8, 8), np.float32)
    for deg in (45.0, 90.0, 180.0):
        angles = np.full(len(idx), deg)
        rigid, rigid_c = augment_batch(blank.copy(), kp, c, angles, np.zeros(len(idx)), 250.0)
        # the same turn matrix as augment_batch (OpenCV's), so both turns go the same way
        rot = cv2.getRotationMatrix2D((0.0, 0.0), deg, 1.0)[:, :2]
        if not np.allclose(rigid_c[:, :2], c[:, :2] @ rot.T, atol=1e-2):
            raise RuntimeError("the turn's direction differs from augment_batch's")
        sheared = fixed_centre_turn(kp, c, rot)
        rel_rigid = rigid.astype(np.float64) - rigid_c.astype(np.float64)[:, None]
        dev = np.linalg.norm((sheared - c[:, None]) - rel_rigid, axis=-1)
        print(
            f"| {deg:.0f} deg | {np.median(dev):.1f} / {np.percentile(dev, 99):.1f} mm "
            f"| {np.median(dev.max(axis=1)):.1f} mm |"
        )


if __name__ == "__main__":
    main()
