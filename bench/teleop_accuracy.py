"""End-to-end accuracy of a model through the real teleop loop, on smooth clips of unseen hands.

    PYTHONPATH=python python bench/teleop_accuracy.py [--model MODEL] [--clips 3] [--seconds 10]
        [--seed 901] [-- TELEOP_OPTION ...]

Renders 30 Hz clips of synthetic hands that no dataset build uses (seed 901,
the test clips; tune on another seed, e.g. 902, the validation clips;
subjects 1..N: random adults; subject 0, the average hand, is left out since
every build contains it), labels every frame with the retargeted truth
(each frame solved alone), writes them as one ``.npz`` and runs ``shadowmap
teleop --source file:CLIPS.npz --fps 30`` on it with a JSON-lines sink.
Scores the commands the loop sent (after the safety guard and smoothing)
against the truth: the paper's table over the independent joints, and the
jitter (share of commands on which the velocity limit clamped a joint).
Beside them, the network's own outputs in the same run (recorded with
``--record``: the paper's kind of figure) and the ceiling: the truth itself
through the default guard, what a perfect network would score through the
loop (the hand's 2 rad/s velocity limit cannot follow a fast human hand).
Default model: the bundled one.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import shadowmap
from shadowmap.data.synthetic import SyntheticHands
from shadowmap.teleop.safety import make_guard
from shadowmap.teleop.sources import save_frames

SEED = 901  # the test clips; other seeds for tuning


def make_clips(
    path: Path, clips: int, seconds: float, seed: int = SEED
) -> tuple[np.ndarray, list[str]]:
    gen = SyntheticHands(seed=seed, subjects=clips + 1)
    depth, joints = [], []
    r = shadowmap.Retargeter()
    for k in range(clips):
        fr = gen.sequence(seconds, 30.0, subject=k + 1, seed=k)
        depth.append(fr.depth)
        joints.append(r.retarget(fr.keypoints, independent=True))
    q = np.concatenate(joints)
    save_frames(path, np.concatenate(depth), joints=q)
    active, _ = r.options.joint_roles()
    return q, active


def table(q: np.ndarray, truth: np.ndarray, cols: list[int]) -> dict[str, float]:
    err = np.abs(q[:, cols] - truth[:, cols]).max(axis=1)
    out = {f"under_{t}": float((err < t).mean() * 100) for t in (0.1, 0.15, 0.2)}
    out["mean_abs_rad"] = float(np.abs(q[:, cols] - truth[:, cols]).mean())
    return out


def speed_limited(q: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Per step of the sequence q, whether some joint moved at (or past) the velocity limit."""
    vmax = np.asarray(shadowmap.ShadowHand().velocity)
    dq = np.abs(np.diff(q, axis=0))
    return ((dq >= 0.999 * vmax * dt[:, None]) & (dq > 1e-9)).any(axis=1)


def jitter(cmds: list[dict], truth: np.ndarray, cols: list[int]) -> dict[str, float]:
    """How much the commands move: the share of command-to-command steps on which some
    joint moved at the velocity limit (it clamped), and the mean step of the independent
    joints per frame against the truth's."""
    q = np.array([c["position"] for c in cmds])
    dt = np.diff(np.array([c["stamp"] for c in cmds]))
    return {
        "speed_limited_percent": float(speed_limited(q, dt).mean() * 100),
        "step_rad": float(np.abs(np.diff(q[:, cols], axis=0)).mean()),
        "truth_step_rad": float(np.abs(np.diff(truth[:, cols], axis=0)).mean()),
    }


def ceiling(truth: np.ndarray, cols: list[int]) -> dict[str, float]:
    """The truth itself as predictions through the default guard (from the home pose,
    at 30 Hz, as the loop starts): the best any network can score through the loop, and
    how often even it runs at the speed limit (the motion's share of the clamping)."""
    guard = make_guard(shadowmap.ShadowHand())
    guard.hold(0.0, "start at home pose")
    q = np.array([guard.step(t, (i + 1) / 30.0).q for i, t in enumerate(truth)])
    out = table(q, truth, cols)
    out["speed_limited_percent"] = float(speed_limited(q, np.full(len(q) - 1, 1 / 30)).mean() * 100)
    out["step_rad"] = float(np.abs(np.diff(q[:, cols], axis=0)).mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", help="default: the bundled model")
    ap.add_argument("--clips", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--out", type=Path, help="keep the clips, commands and summary here")
    ap.add_argument("--seed", type=int, default=SEED, help="901: the test clips")
    ap.add_argument("teleop", nargs="*", help="after --: options for shadowmap teleop")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="teleop-accuracy-"))
    out.mkdir(parents=True, exist_ok=True)
    clips = out / "clips.npz"
    t = time.perf_counter()
    truth, active = make_clips(clips, args.clips, args.seconds, args.seed)
    print(f"{len(truth)} frames of {args.clips} unseen hands in {time.perf_counter() - t:.0f} s")
    session = out / "session"
    if session.exists():
        shutil.rmtree(session)
    cmd = [sys.executable, "-m", "shadowmap", "teleop", "--source", f"file:{clips}",
           "--fps", "30", "--no-display", "--sink", f"jsonl:{out / 'commands.jsonl'}",
           "--summary", str(out / "summary.json"), "--record", str(session)]  # fmt: skip
    if args.model:
        cmd += ["--model", args.model]
    subprocess.run(cmd + args.teleop, check=True)
    every = [json.loads(line) for line in (out / "commands.jsonl").read_text().splitlines()]
    rows = [r for r in every if r["frame"] >= 0]
    names = list(shadowmap.JOINT_NAMES)
    cols = [names.index(n) for n in active]
    q = np.array([r["position"] for r in rows])
    frames = np.array([r["frame"] for r in rows])
    res = table(q, truth[frames], cols)
    res["commands"] = len(rows)
    res["clamped_percent"] = float(np.mean([r["status"] != "ok" for r in rows]) * 100)
    res.update(jitter(every, truth, cols))
    raw_rows = [
        r
        for r in map(json.loads, (session / "commands.jsonl").read_text().splitlines())
        if r["frame"] >= 0 and r.get("raw") is not None
    ]
    raw = np.array([[float(x) for x in r["raw"]] for r in raw_rows])
    res["network"] = table(raw, truth[[r["frame"] for r in raw_rows]], cols)
    res["network"]["frames"] = len(raw_rows)
    # Steps between consecutive frames the network saw that the limit would clamp.
    stamps = np.array([r["stamp"] for r in raw_rows])
    limited = speed_limited(raw, np.diff(stamps))
    res["network"]["speed_limited_percent"] = float(limited.mean() * 100)
    res["network"]["step_rad"] = float(np.abs(np.diff(raw[:, cols], axis=0)).mean())
    res["ceiling"] = ceiling(truth, cols)
    what = " ".join(args.teleop)
    print(f"\nmodel {args.model or 'bundled'} {what}; {len(rows)} commands for {len(truth)} frames")
    print(
        "| what | max joint error < 0.1 / 0.15 / 0.2 rad | mean error | commands not 'ok' "
        "| at the speed limit | step per frame (truth) |"
    )
    print("|---|---|---|---|---|---|")
    print(
        f"| commands | {res['under_0.1']:.2f} / {res['under_0.15']:.2f} / {res['under_0.2']:.2f} % "
        f"| {res['mean_abs_rad']:.3f} rad | {res['clamped_percent']:.1f} % "
        f"| {res['speed_limited_percent']:.1f} % "
        f"| {res['step_rad']:.4f} ({res['truth_step_rad']:.4f}) rad |"
    )
    for label, key in [
        (f"network output ({len(raw_rows)} frames)", "network"),
        ("ceiling: the truth through the default guard", "ceiling"),
    ]:
        r = res[key]
        print(
            f"| {label} | {r['under_0.1']:.2f} / {r['under_0.15']:.2f} / {r['under_0.2']:.2f} % "
            f"| {r['mean_abs_rad']:.3f} rad | | {r['speed_limited_percent']:.1f} % "
            f"| {r['step_rad']:.4f} rad |"
        )
    (out / "accuracy.json").write_text(json.dumps(res, indent=1))
    print(f"files in {out}")


if __name__ == "__main__":
    main()
