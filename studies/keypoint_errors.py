"""Where Keypose's 3-D keypoint error comes from: the part the crop cannot show.

A crop is cut around a centre ``c`` (mm, camera frame) and shows each point by
its view ratio offset ``r = (x/z - xc/zc, y/z - yc/zc)`` and its depth. The
estimator's target is metric and relative to the centre::

    x - xc = r * z + (xc / zc) * (z - zc)      (and y)

The second term, the centre's direction times the point's depth offset, is
the same for every crop that looks alike wherever it sits in the image, so a
network that sees only the crop cannot know it. This script runs the
estimator over a split, splits its error into that term and the rest, and
says what the error would be with the term supplied from the known centre
(``kp_xy + (xc/zc, yc/zc) * kp_z``; no retraining).

    PYTHONPATH=python python studies/keypoint_errors.py --data data/s32 [--model bundled]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from shadowmap.dataset.torch_dataset import PairDataset
from shadowmap.learning.data import joint_space_of, make_loader
from shadowmap.learning.keypose import HALF_CUBE_MM, Keypose, add_center_term
from shadowmap.learning.runs import init_weights, stored_model
from shadowmap.spec import BIGHAND_JOINTS


def with_term(kp_rel: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Keypoints relative to the centre (mm) with the centre term added (the model's own
    :func:`add_center_term`, which works in any unit shared by the three axes)."""
    return add_center_term(torch.from_numpy(kp_rel), torch.from_numpy(centers)).numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--model", default="bundled", help="a keypose run, export, or 'bundled'")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ds = PairDataset(args.data, split=args.split)
    stored = stored_model(args.model)
    model = Keypose(
        joint_space_of(ds),
        context=stored.get("head_context", True),
        members=stored.get("head_members", 1),
        head_width=stored.get("head_width", 512),
        center=stored.get("crop_center", False),
    )
    init_weights(model, args.model, "keypose", model.space)
    model.eval()
    pred, true, cen = [], [], []
    with torch.no_grad():
        for b in make_loader(ds, 256):
            pred.append(model.keypoints(b["human"]).numpy() * HALF_CUBE_MM)
            true.append((b["human_keypoints"] - b["human_center"][:, None]).numpy())
            cen.append(b["human_center"].numpy())
    p, t, c = (np.concatenate(v).astype(np.float64) for v in (pred, true, cen))
    err = p - t
    term = (with_term(t, c) - t)[..., :2]
    fixed = with_term(p, c)  # the term from the predicted depth and the known centre
    off = np.linalg.norm(c[:, :2] / c[:, 2:3], axis=1)
    a = float((err[..., :2] * term).sum() / (term * term).sum())
    print(f"{len(p)} crops of {args.data} ({args.split}), model {args.model}")
    print(f"crop centre off the optical axis, |(xc/zc, yc/zc)|: median {np.median(off):.2f}")
    print("| | mean 3-D error | x / y / depth |")
    print("|---|---|---|")
    for name, e in (
        ("the estimator", err),
        ("the same, the centre term added from the known centre", fixed - t),
    ):
        axes = " / ".join(f"{v:.2f}" for v in np.abs(e).mean((0, 1)))
        print(f"| {name} | {np.linalg.norm(e, axis=-1).mean():.2f} mm | {axes} mm |")
    print(f"| the centre term itself | {np.linalg.norm(term, axis=-1).mean():.2f} mm | |")
    print(f"least-squares share of the term in the lateral error: {a:.3f} (-1: wholly missing)")
    per = np.linalg.norm(fixed - t, axis=-1).mean(0)
    before = np.linalg.norm(err, axis=-1).mean(0)
    print("per keypoint, mm (before -> with the term):")
    rows = zip(BIGHAND_JOINTS, before, per, strict=True)
    print(", ".join(f"{n} {b:.1f}->{f:.1f}" for n, b, f in rows))


if __name__ == "__main__":
    main()
