"""`shadowmap evaluate`: the paper's comparison of trained runs on one test split.

Deterministic: eval-mode models, the dataset's fixed evaluation view, no
augmentation. Writes PNG curves (fraction of frames under a max / mean
joint-angle error and keypoint distance threshold), per-joint error bars, the
high-precision table as Markdown, and every number as JSON.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from shadowmap._core import ShadowmapError
from shadowmap.hand import JOINT_NAMES, KEYPOINT_LINKS, KEYPOINT_NAMES, ShadowHand
from shadowmap.progress import progress_bar
from shadowmap.retarget import retarget as retarget_keypoints

from .data import make_loader
from .metrics import (
    HIGH_PRECISION,
    below_key,
    fraction_below,
    joint_errors,
    keypoint_errors,
    summary,
)
from .protocols import heading, per_subject, spread_table, subject_table
from .runs import Run

# threshold sweeps of the paper's curves: rad for joints, m for keypoints
SWEEPS = {
    "joint_max": np.linspace(0.0, 2.0, 201),
    "joint_mean": np.linspace(0.0, 0.5, 201),
    "keypoint_max": np.linspace(0.0, 0.10, 201),
    "keypoint_mean": np.linspace(0.0, 0.05, 201),
}
KeypointFn = Callable[[np.ndarray], np.ndarray]  # (N, 24) rad -> (N, K, 3) m
RetargetFn = Callable[[np.ndarray], np.ndarray]  # (N, 21, 3) mm -> (N, 24) rad


@dataclass
class Predictions:
    name: str
    variant: str
    q_pred: np.ndarray  # (N, 24) canonical order
    q_true: np.ndarray
    active: list[int]
    joint_names: list[str]
    subject: np.ndarray | None = None  # (N,) subject ids, where the dataset tells them


def shadow_keypoints(hand: Any = None) -> KeypointFn:
    """FK to the paper's 15 keypoints (TIP, PIP, MCP per finger) in the palm frame."""
    hand = ShadowHand() if hand is None else hand
    links = [
        link
        for name, link in zip(KEYPOINT_NAMES, KEYPOINT_LINKS, strict=True)
        if not name.endswith("_dip")
    ]
    return lambda q: np.asarray(hand.link_positions(np.asarray(q, np.float64), links, frame="palm"))


def shadow_retarget(keypoints_mm: np.ndarray) -> np.ndarray:
    """HandIK's second half: shadowmap's own retargeting of human keypoints."""
    kp = np.asarray(keypoints_mm, np.float64)
    try:
        return np.asarray(retarget_keypoints(kp), np.float64)
    except ShadowmapError:
        pass
    # A predicted hand can be degenerate (a zero-length bone, say): the robot
    # then holds its home pose for that frame, which the metrics count as wrong.
    out = np.zeros((len(kp), len(JOINT_NAMES)))
    for j, frame in enumerate(kp):
        try:
            out[j] = retarget_keypoints(frame)
        except ShadowmapError:
            pass
    return out


@torch.no_grad()
def predict(
    run: Run,
    data: Dataset,
    batch_size: int = 256,
    retarget: RetargetFn | None = None,
    rolls: Sequence[float] = (),
) -> Predictions:
    """A run's joint predictions over a dataset (human branch; robot for Single Robot).

    ``rolls`` (degrees): each crop's joints averaged over those camera rolls
    of it (``shadowmap.vision.rolled``), named so in the tables.
    """
    model = run.model.eval()
    preds, trues = [], []
    name = run.name + (f" rolls {','.join(f'{a:g}' for a in rolls)}" if rolls else "")
    with progress_bar(total=len(data), desc=f"{name}: frames predicted") as bar:
        for b in make_loader(data, batch_size):
            trues.append(b["joints"].numpy())
            if rolls:
                preds.append(_rolled_joints(model, b, retarget or shadow_retarget, rolls))
            else:
                preds.append(model.joints(b, retarget or shadow_retarget))
            bar.update(len(trues[-1]))
    q_pred, q_true = (
        np.concatenate(preds).astype(np.float64),
        np.concatenate(trues).astype(np.float64),
    )
    if q_pred.shape != q_true.shape:
        raise ValueError(f"run {run.name}: predictions {q_pred.shape} vs truth {q_true.shape}")
    if not np.all(np.isfinite(q_pred)):
        raise ValueError(f"run {run.name}: non-finite predictions")
    sp = run.space
    subject = getattr(data, "subjects", None)  # items in order: the loader does not shuffle
    if subject is not None and len(subject) != len(q_true):
        subject = None
    return Predictions(name, run.variant, q_pred, q_true, list(sp.active), list(sp.names), subject)


def _rolled_joints(model: Any, b: dict, retarget: RetargetFn, rolls: Sequence[float]) -> np.ndarray:
    from shadowmap.vision.augment import rolled

    if "human_center" not in b:
        raise ValueError("rolls need each crop's centre (a dataset with human_center)")
    crops, centers = b["human"].numpy()[:, 0], b["human_center"].numpy()
    out = []
    for a in rolls:
        img, c = rolled(crops, centers, np.full(len(crops), float(a)))
        moved = {**b, "human": torch.from_numpy(img[:, None]), "human_center": torch.from_numpy(c)}
        out.append(np.asarray(model.joints(moved, retarget), np.float64))
    return np.mean(out, axis=0)


def score(p: Predictions, keypoint_fn: KeypointFn | None) -> dict[str, Any]:
    err = joint_errors(p.q_pred, p.q_true, p.active)
    res: dict[str, Any] = {"name": p.name, "variant": p.variant, "frames": len(err), **summary(err)}
    res["per_joint_mae"] = dict(
        zip([p.joint_names[i] for i in p.active], err.mean(0).tolist(), strict=True)
    )
    res["curves"] = {
        "joint_max": fraction_below(err.max(1), SWEEPS["joint_max"]).tolist(),
        "joint_mean": fraction_below(err.mean(1), SWEEPS["joint_mean"]).tolist(),
    }
    if keypoint_fn is not None:
        kerr = keypoint_errors(keypoint_fn(p.q_pred), keypoint_fn(p.q_true))
        res["mean_keypoint_err_mm"] = float(kerr.mean() * 1e3)
        res["curves"]["keypoint_max"] = fraction_below(kerr.max(1), SWEEPS["keypoint_max"]).tolist()
        res["curves"]["keypoint_mean"] = fraction_below(
            kerr.mean(1), SWEEPS["keypoint_mean"]
        ).tolist()
    return res


def markdown_table(results: Sequence[dict[str, Any]]) -> str:
    head = [f"max err < {t:g} rad" for t in HIGH_PRECISION] + [
        "mean abs err (rad)",
        "mean keypoint err (mm)",
    ]
    lines = ["| run | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for r in results:
        cells = [f"{100 * r[below_key(t)]:.2f} %" for t in HIGH_PRECISION]
        cells.append(f"{r['mean_abs_err']:.4f}")
        kp = r.get("mean_keypoint_err_mm")
        cells.append("-" if kp is None else f"{kp:.2f}")
        lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def protocol_section(
    results: Sequence[dict[str, Any]],
    protocol: str | None,
    title: str,
    split: str,
    subjects: list[int],
) -> str:
    """The Markdown of one dataset: heading, the table, and for held-out subjects the spread."""
    if protocol is None and not title:
        return markdown_table(results)
    head = heading(title, protocol, split, results[0]["frames"], subjects)
    parts = [head + "\n", markdown_table(results)]
    if all("across_subjects" in r for r in results):
        n = len(results[0]["per_subject"])
        parts += [
            f"Across the {n} {split} subjects (each weighs the same): mean ± std (min-max)\n",
            spread_table(results),
            "Per subject:\n",
            subject_table(results),
        ]
    return "\n".join(parts)


def plot(results: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {
        "joint_max": ("maximum joint angle error (rad)", 1.0),
        "joint_mean": ("mean joint angle error (rad)", 1.0),
        "keypoint_max": ("maximum keypoint distance error (mm)", 1e3),
        "keypoint_mean": ("mean keypoint distance error (mm)", 1e3),
    }
    written = []
    for key, (xlabel, scale) in labels.items():
        if not all(key in r["curves"] for r in results):
            continue
        fig, ax = plt.subplots(figsize=(5, 4), dpi=120)
        for r in results:
            ax.plot(SWEEPS[key] * scale, 100 * np.asarray(r["curves"][key]), label=r["name"])
        ax.set(xlabel=xlabel, ylabel="fraction of frames within threshold (%)", ylim=(0, 100))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        written.append(out / f"{key}.png")
        fig.savefig(written[-1])
        plt.close(fig)
    joints = list(results[0]["per_joint_mae"])
    fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(joints)), 4), dpi=120)
    w = 0.8 / len(results)
    for k, r in enumerate(results):
        ax.bar(
            np.arange(len(joints)) + (k - (len(results) - 1) / 2) * w,
            list(r["per_joint_mae"].values()),
            w,
            label=r["name"],
        )
    ax.set_xticks(np.arange(len(joints)), joints, rotation=60, fontsize=7)
    ax.set(ylabel="mean absolute error (rad)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(out / "per_joint.png")
    fig.savefig(written[-1])
    plt.close(fig)
    return written


def compare(
    preds: Sequence[Predictions],
    out: str | Path,
    keypoint_fn: KeypointFn | None,
    protocol: str | None = None,
    title: str = "",
    split: str = "test",
) -> list[dict[str, Any]]:
    """Score several runs on the same frames and write figures, table and JSON into `out`.

    With the ``subject`` protocol and subject ids, every run also gets its
    scores per subject and their spread (``protocols.per_subject``); with a
    protocol, ``table.md`` starts with a heading naming it.
    """
    if not preds:
        raise ValueError("compare: no runs given")
    first = preds[0]
    for p in preds[1:]:
        if p.active != first.active or not np.array_equal(p.q_true, first.q_true):
            raise ValueError(
                f"runs {first.name} and {p.name} were not evaluated on the same frames and joints"
            )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = [score(p, keypoint_fn) for p in preds]
    subjects = [] if first.subject is None else sorted(int(s) for s in np.unique(first.subject))
    if protocol == "subject" and first.subject is not None:
        for p, r in zip(preds, results, strict=True):
            r.update(per_subject(p.q_pred, p.q_true, p.active, first.subject))
    (out / "table.md").write_text(protocol_section(results, protocol, title, split, subjects))
    info = {"protocol": protocol, "split": split, "title": title, "subjects": subjects}
    (out / "metrics.json").write_text(
        json.dumps(
            {**info, "sweeps": {k: v.tolist() for k, v in SWEEPS.items()}, "runs": results},
            indent=1,
        )
    )
    plot(results, out)
    return results
