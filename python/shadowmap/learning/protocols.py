"""Scores per evaluation protocol (docs/protocols.md).

``sequence`` (a frame split of 30 Hz sequences) and ``frame`` (a frame
split of i.i.d. frames): one table over the split's frames. ``subject``: the same table
over all held-out frames, then each held-out subject alone and the mean,
sample standard deviation and range across subjects (each subject weighs
the same, whatever its frame count), since one subject's figure says little
about the next person's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .metrics import HIGH_PRECISION, below_key, joint_errors, summary

PROTOCOL_NOTES = {
    "subject": "whole subjects held out",
    "sequence": "random frames of 30 Hz sequences: their neighbours are in training, so easier",
    "frame": "random i.i.d. frames: the same subjects are in training",
}


def protocol_label(split: str | None, motion: str | None) -> str | None:
    """The evaluation protocol of a dataset: its split, and for a frame split
    of sequences the issue's name for it, ``sequence``."""
    if split == "frame" and motion == "sequences":
        return "sequence"
    return split


SPREAD_KEYS = (*(below_key(t) for t in HIGH_PRECISION), "mean_abs_err")


def per_subject(
    q_pred: np.ndarray, q_true: np.ndarray, active: list[int], subject: np.ndarray
) -> dict[str, Any]:
    """``per_subject`` (id -> frames and summary) and ``across_subjects``
    (key -> mean, std, min, max over subjects)."""
    err = joint_errors(q_pred, q_true, active)
    subject = np.asarray(subject)
    if subject.shape != (len(err),):
        raise ValueError(f"per_subject: {subject.shape} subject ids for {len(err)} frames")
    subjects = {}
    for s in np.unique(subject):
        m = subject == s
        subjects[str(int(s))] = {"frames": int(m.sum()), **summary(err[m])}
    spread = {}
    for key in SPREAD_KEYS:
        v = np.array([r[key] for r in subjects.values()])
        std = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        spread[key] = {
            "mean": float(v.mean()),
            "std": std,
            "min": float(v.min()),
            "max": float(v.max()),
        }
    return {"per_subject": subjects, "across_subjects": spread}


def _pct(x: float) -> str:
    return f"{100 * x:.2f}"


def spread_table(results: Sequence[dict[str, Any]]) -> str:
    head = [f"max err < {t:g} rad (%)" for t in HIGH_PRECISION] + ["mean abs err (rad)"]
    lines = ["| run | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for r in results:
        cells = []
        for key in SPREAD_KEYS:
            s = r["across_subjects"][key]
            f = (lambda x: f"{x:.4f}") if key == "mean_abs_err" else _pct
            cells.append(f"{f(s['mean'])} ± {f(s['std'])} ({f(s['min'])}-{f(s['max'])})")
        lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def subject_table(results: Sequence[dict[str, Any]]) -> str:
    head = ["subject", "frames"] + [f"< {t:g} rad" for t in HIGH_PRECISION] + ["mean abs err"]
    lines = ["| run | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for r in results:
        for sid, s in r["per_subject"].items():
            cells = [sid, str(s["frames"])] + [f"{_pct(s[below_key(t)])} %" for t in HIGH_PRECISION]
            cells.append(f"{s['mean_abs_err']:.4f}")
            lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def heading(title: str, protocol: str | None, split: str, frames: int, subjects: list[int]) -> str:
    if protocol is None:
        return f"## {title}: {split} split, {frames} frames (not a built dataset: no protocol)"
    line = f"## {title}: `{protocol}` protocol ({PROTOCOL_NOTES[protocol]}), {split} split"
    line += f", {frames} frames"
    if protocol == "subject":
        line += f", {len(subjects)} held-out subjects {subjects}"
    return line
