"""Does averaging an exported model over camera rolls of the same crop help?

A roll of the camera about its optical axis turns the crop and its centre
(vision/augment.py) and leaves every joint angle as it was, so a model's
joints for K rolled copies of one crop may be averaged. This scores that
average on a split, beside the plain model:

    PYTHONPATH=python python studies/roll_tta.py export/k38/policy.onnx \
        --data data/s32 --split val --rolls 0 0,180 0,90,180,270

Tune on val only. onnxruntime runs on ``--threads`` threads (default 1).
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", help="an exported policy.onnx that reads the crop's centre")
    ap.add_argument("--data", action="append", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument(
        "--rolls",
        nargs="+",
        default=["0", "0,180", "0,90,180,270"],
        help="comma-separated roll sets in degrees, one score per set",
    )
    ap.add_argument("--limit", type=int, default=0, help="score the first N frames only")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--batch-size", type=int, default=128)
    args = ap.parse_args()

    import onnxruntime as ort

    from shadowmap.learning.data import open_split
    from shadowmap.learning.exported import load_model
    from shadowmap.learning.metrics import joint_errors
    from shadowmap.vision import rolled

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = args.threads
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(args.model, opts, providers=["CPUExecutionProvider"])
    active = load_model(args.model).space.active
    sets = [[float(a) for a in s.split(",")] for s in args.rolls]
    angles = sorted({a for s in sets for a in s})
    for data in args.data:
        ds = open_split(data, args.split, train=False)
        n = len(ds) if args.limit <= 0 else min(args.limit, len(ds))
        per_angle = {a: [] for a in angles}
        truth = []
        for lo in range(0, n, args.batch_size):
            b = ds[list(range(lo, min(n, lo + args.batch_size)))]
            truth.append(b["joints"].numpy())
            crops = b["human"].numpy()[:, 0]
            centers = b["human_center"].numpy()
            for a in angles:
                img, c = rolled(crops, centers, np.full(len(crops), a))
                feed = {"crop": img[:, None].astype(np.float32), "center": c.astype(np.float32)}
                per_angle[a].append(sess.run(None, feed)[0])
        q_true = np.concatenate(truth).astype(np.float64)
        q = {a: np.concatenate(v).astype(np.float64) for a, v in per_angle.items()}
        for s in sets:
            pred = np.mean([q[a] for a in s], axis=0)
            err = joint_errors(pred, q_true, active)
            worst = err.max(1)
            print(
                f"{data} {args.split} rolls {','.join(f'{a:g}' for a in s)} ({n} frames): "
                + " / ".join(f"{(worst < t).mean() * 100:.2f}" for t in (0.1, 0.15, 0.2))
                + f" %, mean {err.mean():.4f} rad"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
