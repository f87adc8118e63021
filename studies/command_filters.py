"""Which smoothing filter makes the best commands from a network's recorded outputs.

    PYTHONPATH=python python bench/teleop_accuracy.py --seed 902 --out runs/ta902
    PYTHONPATH=python python studies/command_filters.py runs/ta902 [--quick]

Replays the network outputs that ``bench/teleop_accuracy.py`` recorded (the
``raw`` field of ``session/commands.jsonl``, at their stamps) through the
safety guard with each smoothing filter of a grid (the same predictions for
every setting, no real-time loop), and scores the guard's commands against
the clips' truth: the paper's table over the independent joints, the share
of steps at the speed limit and the mean step. Tune on the validation clips
(seed 902); the test clips (seed 901) are scored once, in the real loop.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

import shadowmap
from shadowmap.teleop.filters import JointLimits, OneEuroFilter, VelocityLimiter
from shadowmap.teleop.safety import CoreCollision, SafetyGuard


def load(run: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """(raw outputs, their stamps, the truth at their frames, independent joint columns)."""
    truth = np.load(run / "clips.npz")["joints"]
    rows = [
        r
        for r in map(json.loads, (run / "session" / "commands.jsonl").read_text().splitlines())
        if r["frame"] >= 0 and r.get("raw") is not None
    ]
    raw = np.array([[float(x) for x in r["raw"]] for r in rows])
    stamps = np.array([r["stamp"] for r in rows])
    active, _ = shadowmap.Retargeter().options.joint_roles()
    names = list(shadowmap.JOINT_NAMES)
    return raw, stamps, truth[[r["frame"] for r in rows]], [names.index(n) for n in active]


def score(q: np.ndarray, truth: np.ndarray, stamps: np.ndarray, cols: list[int], vmax) -> str:
    err = np.abs(q[:, cols] - truth[:, cols]).max(axis=1)
    under = " / ".join(f"{(err < t).mean() * 100:.2f}" for t in (0.1, 0.15, 0.2))
    dq = np.abs(np.diff(q, axis=0))
    limited = ((dq >= 0.999 * vmax * np.diff(stamps)[:, None]) & (dq > 1e-9)).any(axis=1)
    step = np.abs(np.diff(q[:, cols], axis=0)).mean()
    mean = np.abs(q[:, cols] - truth[:, cols]).mean()
    return f"{under} % | {mean:.3f} rad | {limited.mean() * 100:.1f} % | {step:.4f} rad"


def replay(raw: np.ndarray, stamps: np.ndarray, smoothing, hand) -> np.ndarray:
    guard = SafetyGuard(
        JointLimits.from_hand(hand), CoreCollision(hand), smoothing=smoothing, margin=1e-4
    )
    guard.hold(stamps[0] - 1 / 30, "start at home pose")
    return np.array([guard.step(x, t).q for x, t in zip(raw, stamps, strict=True)])


class Median:
    """The per-joint median of the last ``n`` outputs (drops one-frame glitches)."""

    def __init__(self, n: int) -> None:
        self.n, self.buf = n, []

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray:
        self.buf = [*self.buf[1 - self.n :], x.copy()]
        return np.median(np.array(self.buf), axis=0)


class Kalman:
    """Per joint, a constant-velocity Kalman filter: white acceleration of density ``q``
    (rad^2/s^3), measurement variance ``r`` (rad^2)."""

    def __init__(self, q: float, r: float) -> None:
        self.q, self.r, self.x = q, r, None

    def __call__(self, z: np.ndarray, t: float) -> np.ndarray:
        if self.x is None:
            self.x, self.v, self.t = z.copy(), np.zeros_like(z), t
            self.p = np.array([[self.r, 0.0], [0.0, 1.0]])[None].repeat(len(z), 0)
            return self.x.copy()
        dt, self.t = t - self.t, t
        f = np.array([[1.0, dt], [0.0, 1.0]])
        qm = self.q * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        p = f @ self.p @ f.T + qm
        k = p[:, :, 0] / (p[:, 0, 0] + self.r)[:, None]  # (n, 2) gains
        y = z - (self.x + dt * self.v)
        self.x, self.v = self.x + dt * self.v + k[:, 0] * y, self.v + k[:, 1] * y
        self.p = p - k[:, :, None] * p[:, None, 0, :]
        return self.x.copy()


def filters(quick: bool):
    yield "none", lambda: None
    for n in (3, 5):
        yield f"median of {n}", lambda n=n: Median(n)
    for q, r in itertools.product((10, 100, 1000), (0.0005, 0.002)):
        yield f"Kalman, q {q:g}, r {r:g}", lambda q=q, r=r: Kalman(q, r)
    cutoffs = (1.0, 1.5, 2.5) if quick else (0.5, 1.0, 1.5, 2.0, 2.5, 3.5)
    betas = (0.5,) if quick else (0.0, 0.5, 1.0, 2.0)
    for mc, b in itertools.product(cutoffs, betas):
        yield f"one-euro {mc:g} Hz, beta {b:g}", lambda mc=mc, b=b: OneEuroFilter(mc, b)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path, help="a bench/teleop_accuracy.py --out folder")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    raw, stamps, truth, cols = load(args.run)
    hand = shadowmap.ShadowHand()
    vmax = np.asarray(VelocityLimiter(JointLimits.from_hand(hand)).vmax)
    print(f"{len(raw)} outputs of {args.run}")
    print("| filter | < 0.1 / 0.15 / 0.2 rad | mean error | at the speed limit | mean step |")
    print("|---|---|---|---|---|")
    print(f"| (the outputs themselves) | {score(raw, truth, stamps, cols, vmax)} |")
    for name, make in filters(args.quick):
        q = replay(raw, stamps, make(), hand)
        print(f"| {name} | {score(q, truth, stamps, cols, vmax)} |", flush=True)


if __name__ == "__main__":
    main()
