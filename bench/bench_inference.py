"""Inference latency of the deployable human branch at batch 1 (CPU; GPU when present).

    PYTHONPATH=python python bench/bench_inference.py [--threads 1 2] [--models keypose light]
        [--head-members 1 4] [--weights float32 int8] [--rolls 3,-3 0,3,-3]

Reports median and 90th-percentile milliseconds per frame for PyTorch eager
(NCHW and channels_last) and ONNX Runtime, on untrained weights (latency does
not depend on them). The paper's network: 105 ms per frame on an i7-4720HQ.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from shadowmap.cli import roll_angles
from shadowmap.learning.choices import ONNX_WEIGHTS
from shadowmap.learning.config import ModelConfig
from shadowmap.learning.export import export_onnx
from shadowmap.learning.fake import shadow_space
from shadowmap.learning.keypose import Keypose
from shadowmap.learning.models import branch_config, count_params
from shadowmap.learning.quantize import quantize_file
from shadowmap.learning.variants import TeachNet, get_variant
from shadowmap.teleop.predictor import OnnxPredictor, RollAveraged


def timeit(fn, warmup: int, reps: int) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    ts.sort()
    return 1e3 * statistics.median(ts), 1e3 * ts[int(0.9 * (len(ts) - 1))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--models", nargs="+", default=["light", "faithful", "keypose"],
        choices=["light", "faithful", "keypose", "keypose-plain"],
        help="TeachNet branch sizes, or keypose (learning/keypose.py; keypose-plain: its "
        "head without the estimator's context, as bundled until 2026-12-18)",
    )  # fmt: skip
    ap.add_argument(
        "--head-members", nargs="+", type=int, default=[1],
        help="keypose: the joint head's ensemble sizes to time (train --head-members)",
    )  # fmt: skip
    ap.add_argument(
        "--head-width", nargs="+", type=int, default=[512],
        help="keypose: the head MLPs' hidden widths to time (train --head-width)",
    )  # fmt: skip
    ap.add_argument(
        "--weights", nargs="+", default=["float32"], choices=ONNX_WEIGHTS,
        help="ONNX weight storage to time (export --weights; int8 dequantizes at load)",
    )  # fmt: skip
    ap.add_argument(
        "--crop-center", action="store_true",
        help="keypose: the model reads the crop's centre too (train --crop-center)",
    )  # fmt: skip
    ap.add_argument(
        "--head-bones", action="store_true",
        help="keypose: the head also reads bone directions (train --head-bones)",
    )  # fmt: skip
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument(
        "--rolls", nargs="+", type=roll_angles, default=[],
        help="also time the ONNX models averaged over these camera rolls (teleop --rolls), "
        "each a comma-separated set, e.g. 3,-3 0,3,-3",
    )  # fmt: skip
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument(
        "--upright", action=argparse.BooleanOptionalAction, default=True,
        help="include the human branch's Upright turn (what a default-trained run deploys)",
    )  # fmt: skip
    args = ap.parse_args()
    x = torch.rand(1, 1, 100, 100) * 2 - 1
    center = torch.tensor([[60.0, -40.0, 550.0]])  # a crop off the optical axis (mm)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} default threads")
    runs = [
        (name, k, w)
        for name in args.models
        for k in (args.head_members if name.startswith("keypose") else [1])
        for w in (args.head_width if name.startswith("keypose") else [512])
    ]
    for name, members, width in runs:
        torch.manual_seed(0)
        if name.startswith("keypose"):
            context = name == "keypose"
            kp = Keypose(
                shadow_space(), upright=args.upright, context=context, members=members,
                head_width=width, center=args.crop_center, bones=args.head_bones,
            )  # fmt: skip
            policy = kp.policy()
        else:
            policy = TeachNet(
                get_variant("single-human"),
                branch_config(name),
                shadow_space(),
                ModelConfig(upright=args.upright),
            ).policy()
        policy.eval()
        turn = "with Upright" if args.upright else "no Upright"
        what = f"{name}, {members} head members" if members > 1 else name
        what += f", heads {width} wide" if width != 512 else ""
        print(f"\n{what} ({turn}): {count_params(policy) / 1e6:.2f} M parameters")
        reps = args.reps if name != "faithful" else max(args.reps // 5, 20)
        onnx_paths = {w: Path(tempfile.mkdtemp()) / f"{w}.onnx" for w in args.weights}
        for w, path in onnx_paths.items():
            export_onnx(policy, path)
            if w == "int8":
                quantize_file(path)
            print(f"  ONNX {w}: {path.stat().st_size / 1e6:.2f} MB")
        for th in args.threads:
            torch.set_num_threads(th)
            for fmt in ("nchw", "channels_last"):
                cl = fmt == "channels_last"
                m = policy.to(memory_format=torch.channels_last if cl else torch.contiguous_format)
                xi = x.contiguous(memory_format=torch.channels_last) if cl else x

                args_in = (xi, center) if m.takes_center else (xi,)

                def run(m=m, args_in=args_in):
                    with torch.inference_mode():
                        m(*args_in)

                med, p90 = timeit(run, 10, reps)
                print(f"  torch {fmt:<13} {th} thread(s): median {med:7.2f} ms  p90 {p90:7.2f} ms")
            import onnxruntime as ort

            for w, path in onnx_paths.items():
                so = ort.SessionOptions()
                so.intra_op_num_threads, so.inter_op_num_threads = th, 1
                sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
                feed = {"crop": x.numpy()}
                if policy.takes_center:
                    feed["center"] = center.numpy()
                med, p90 = timeit(lambda sess=sess, feed=feed: sess.run(None, feed), 10, reps)
                what = f"onnxruntime {w}"
                print(f"  {what:<19} {th} thread(s): median {med:7.2f} ms  p90 {p90:7.2f} ms")
                for rolls in args.rolls if policy.takes_center else []:
                    # the teleop loop's predictor, rolled copies and all
                    pred = RollAveraged(OnnxPredictor(path, threads=th), rolls)
                    args_in = (x.numpy()[0, 0], center.numpy()[0].astype("float64"))
                    med, p90 = timeit(lambda p=pred, a=args_in: p.predict(*a), 10, reps)
                    what = f"  rolls {','.join(f'{a:g}' for a in rolls)}"
                    print(f"  {what:<19} {th} thread(s): median {med:7.2f} ms  p90 {p90:7.2f} ms")
        if torch.cuda.is_available():
            g = policy.cuda()
            xg = (x.cuda(), center.cuda()) if policy.takes_center else (x.cuda(),)

            def run_gpu(g=g, xg=xg):
                with torch.inference_mode():
                    g(*xg)
                torch.cuda.synchronize()

            med, p90 = timeit(run_gpu, 20, reps)
            gpu = torch.cuda.get_device_name()
            print(f"  torch cuda ({gpu}): median {med:.3f} ms  p90 {p90:.3f} ms")


if __name__ == "__main__":
    main()
