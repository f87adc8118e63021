"""Figures that let a person see the data is right (OpenCV, no plotting stack)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .reader import ImageReader
from .store import PairStore

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _gray(img: np.ndarray) -> np.ndarray:
    """Normalised depth [-1, 1] to 8-bit: near is bright, background black."""
    v = np.nan_to_num(np.asarray(img, np.float32), nan=1.0)
    return np.clip((1.0 - v) * 127.5, 0, 255).astype(np.uint8)


def contact_sheet(store: PairStore, path: Path, rows: int = 8, seed: int = 0) -> None:
    """Random pairs, one per row: the human crop, then its robot views."""
    valid = store.valid_slots()
    if len(valid) == 0:
        return
    pick = np.sort(np.random.default_rng(seed).choice(valid, min(rows, len(valid)), replace=False))
    human, robot = ImageReader(store, "human"), ImageReader(store, "robot")
    h, w = human.image_shape
    gap = 4
    header = 18
    cols = 1 + robot.per_pair
    sheet = np.full((header + len(pick) * (h + gap), cols * (w + gap) + gap), 64, np.uint8)
    labels = ["human"] + [f"view {v}" for v in range(robot.per_pair)]
    for c, label in enumerate(labels):
        cv2.putText(sheet, label, (gap + c * (w + gap), 13), _FONT, 0.4, 255, 1, cv2.LINE_AA)
    for r, i in enumerate(pick):
        y = header + r * (h + gap)
        imgs = [human.read(i)] + [robot.read(i, v) for v in range(robot.per_pair)]
        for c, img in enumerate(imgs):
            x = gap + c * (w + gap)
            sheet[y : y + h, x : x + w] = _gray(img)
        cv2.putText(sheet, f"#{i}", (gap + 2, y + 12), _FONT, 0.35, 200, 1, cv2.LINE_AA)
    human.close()
    robot.close()
    cv2.imwrite(str(path), sheet)


def joint_histograms(store: PairStore, path: Path, bins: int = 30) -> None:
    """One histogram per joint over the valid pairs, on the model's limits."""
    group = store.group()
    attrs = group.attrs.asdict().get("shadowmap", {})
    valid = store.valid_slots()
    q = group["joints"][:][valid]
    n = q.shape[1]
    names = attrs.get("joint_names") or [f"q{j}" for j in range(n)]
    lower = np.asarray(attrs.get("lower") or np.nanmin(q, 0, initial=0.0), np.float64)
    upper = np.asarray(attrs.get("upper") or np.nanmax(q, 0, initial=1.0), np.float64)
    pw, ph, per_row = 220, 130, 6
    n_rows = -(-n // per_row)
    img = np.full((n_rows * ph, per_row * pw, 3), 255, np.uint8)
    for j in range(n):
        x0, y0 = (j % per_row) * pw, (j // per_row) * ph
        lo, hi = float(lower[j]), float(upper[j])
        if not hi > lo:
            lo, hi = lo - 0.5, lo + 0.5
        counts, _ = np.histogram(q[:, j], bins=bins, range=(lo, hi))
        top = max(int(counts.max()), 1)
        bw = (pw - 20) / bins
        for b, c in enumerate(counts):
            bh = int(round(c / top * (ph - 45)))
            bx = int(x0 + 10 + b * bw)
            cv2.rectangle(
                img, (bx, y0 + ph - 20 - bh), (int(bx + bw) - 1, y0 + ph - 20), (180, 110, 40), -1
            )
        cv2.line(img, (x0 + 10, y0 + ph - 20), (x0 + pw - 10, y0 + ph - 20), (0, 0, 0), 1)
        cv2.putText(img, names[j], (x0 + 10, y0 + 16), _FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        limits = f"[{lo:.2f}, {hi:.2f}] rad"
        cv2.putText(img, limits, (x0 + 10, y0 + ph - 6), _FONT, 0.35, (80, 80, 80), 1, cv2.LINE_AA)
        outside = int(((q[:, j] < lo - 1e-6) | (q[:, j] > hi + 1e-6)).sum())
        if outside:
            cv2.putText(img, f"{outside} outside!", (x0 + 110, y0 + 16), _FONT, 0.4, (0, 0, 255), 1)
    cv2.imwrite(str(path), img)
