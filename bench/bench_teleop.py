"""Teleop loop benchmark: sustained frames/s, camera-to-command latency, optional soak.

    PYTHONPATH=python python bench/bench_teleop.py --model light
    PYTHONPATH=python python bench/bench_teleop.py --model path/to/policy.onnx --seconds 30
    PYTHONPATH=python python bench/bench_teleop.py --model light --soak 600   # 10-minute soak

``--model light|faithful`` builds the architecture from shadowmap.learning with
untrained weights (the cost is the same as trained ones); a path loads an
exported model or a training run. Frames are the synthetic generator's when
this build has it, else hand-sized discs (same crop cost, no hand shape).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import threading
import time

import numpy as np

import shadowmap
from shadowmap.data.synthetic import SyntheticHands
from shadowmap.spec import active_joints
from shadowmap.teleop import (
    ArraySource,
    ConstantPredictor,
    JointErrors,
    LoopOptions,
    Sink,
    TeleopLoop,
    TorchPredictor,
    load_predictor,
    make_guard,
)
from shadowmap.teleop.predictor import fastest


class NullSink(Sink):
    """A robot that takes every command instantly: the latency is all the loop's."""

    name = "null"

    def send(self, cmd) -> None:
        pass


def architecture(name: str):
    """An untrained ``JointPolicy`` of the named branch config, with ONNX beside torch."""
    from shadowmap.learning.config import ModelConfig
    from shadowmap.learning.fake import shadow_space
    from shadowmap.learning.runs import build_model
    from shadowmap.teleop.predictor import _onnx_of, _onnx_variants

    # upright: the human branch a default-trained run deploys
    model = build_model("hard-late", ModelConfig(size=name), shadow_space()).eval()
    policy = model.policy("human").eval()
    return fastest([TorchPredictor(policy), *_onnx_variants(_onnx_of(policy))])


def frames(n: int) -> tuple[np.ndarray, np.ndarray, str]:
    """(N, 480, 640) depth, the retargeted truth (N, 24), and what they are."""
    fr = SyntheticHands(seed=0).sequence(n / 30.0, 30.0)
    truth = np.asarray(shadowmap.retarget(fr.keypoints), np.float64)
    return fr.depth, truth, "synthetic hand clip (30 Hz gestures)"


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def run(predictor, guard, depth, seconds, fps=None, sampler=None, truth=None):
    src = ArraySource(depth, fps=fps, loop=truth is None, joints=truth)
    src.live = fps is not None
    errors = None
    if truth is not None:  # the paper's 17 active joints: no wrist, no J1
        names = guard.limits.names
        active = [i for i, n in enumerate(names) if n in active_joints("fixed")]
        errors = JointErrors(names, 0.2, active)
    loop = TeleopLoop(
        src,
        predictor,
        guard,
        [NullSink()],
        LoopOptions(display=False),
        log=io.StringIO(),
        truth=lambda f: f.joints,
        errors=errors,
    )
    if sampler:
        threading.Thread(target=sampler, args=(loop,), daemon=True).start()
    return loop.run(duration=seconds), loop


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--model", default="light", help="light | faithful | none | a model path")
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each timed run")
    ap.add_argument("--fps", type=float, default=60.0, help="camera rate of the latency run")
    ap.add_argument("--frames", type=int, default=300, help="distinct frames (looped)")
    ap.add_argument("--soak", type=float, default=0.0, help="also run a soak of this many seconds")
    ap.add_argument("--threads", type=int, help="torch intra-op threads")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    hand = shadowmap.ShadowHand()
    try:
        guard = make_guard(hand)
        collision = "core self-collision"
    except RuntimeError:
        from shadowmap.teleop import JointLimits, OneEuroFilter, SafetyGuard

        class Free:
            def min_distance(self, q):
                return float("inf")

        guard = SafetyGuard(JointLimits.from_hand(hand), Free(), smoothing=OneEuroFilter())
        collision = "NO self-collision checker in this build: guard times exclude it"
    if a.model == "none":
        pred, times = ConstantPredictor(guard.home), {}
    elif a.model in ("light", "faithful"):
        pred, times = architecture(a.model)
    else:
        pred, times = load_predictor(a.model)
    depth, truth, kind = frames(a.frames)
    print(f"model {a.model}: " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in times.items()))
    print(f"using {pred.name}; frames: {kind}; guard: {collision}; cpus {os.cpu_count()}")
    out = {"model": a.model, "predictor": pred.name, "predictor_s": times, "frames": kind}
    s, _ = run(pred, guard, depth, a.seconds)
    print(f"\nsustained (every frame, back-pressure): {s.fps:.1f} frames/s")
    print(s.format())
    out["sustained"] = s.to_dict()
    s, loop = run(pred, guard, depth, a.seconds, fps=a.fps)
    lat = s.latency
    print(
        f"\nlive camera at {a.fps:g} fps: processed {s.fps:.1f} frames/s, "
        f"dropped {loop.capture.dropped}; "
        f"camera->command p50 {lat['p50'] * 1e3:.2f} ms, p99 {lat['p99'] * 1e3:.2f} ms"
    )
    print(s.format())
    out["live"] = s.to_dict()
    if truth is not None and a.model not in ("light", "faithful", "none"):
        guard.reset()
        s, _ = run(pred, guard, depth, None, truth=truth)
        e = s.errors
        print(f"\naccuracy on {e['frames']} tracked frames against the retargeted truth:")
        print(", ".join(f"{k} {v:.3f}" for k, v in e["per_joint_rad"].items()))
        print(
            f"mean {e['mean_abs_rad']:.3f} rad; max error < 0.2 rad on "
            f"{e['fraction_max_under_threshold']:.1%} of frames"
        )
        out["accuracy"] = e
    if a.soak:
        samples = []

        def sample(loop):
            last, t0 = 0, time.perf_counter()
            while True:
                time.sleep(10.0)
                n = loop.summary.frames
                samples.append((time.perf_counter() - t0, rss_mb(), (n - last) / 10.0))
                last = n

        s, loop = run(pred, guard, depth, a.soak, fps=a.fps, sampler=sample)
        rss, rate = np.array([x[1] for x in samples]), np.array([x[2] for x in samples])
        print(
            f"\nsoak {a.soak:g} s at {a.fps:g} fps: {s.frames} frames, rate per 10 s window "
            f"min {rate.min():.1f} / mean {rate.mean():.1f} / max {rate.max():.1f}; "
            f"RSS first {rss[0]:.1f} MB, last {rss[-1]:.1f} MB, max {rss.max():.1f} MB; "
            f"latency p99 {s.latency['p99'] * 1e3:.2f} ms"
        )
        out["soak"] = {"summary": s.to_dict(), "samples": samples}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
