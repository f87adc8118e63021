"""The paper's metrics (docs/reference.md section 7) over predicted and true joints, in numpy."""

from __future__ import annotations

import numpy as np

HIGH_PRECISION = (0.1, 0.15, 0.2)  # rad, the paper's table


def below_key(threshold: float) -> str:
    """The summary key of the fraction of frames with max error under `threshold` (rad)."""
    return f"max_err_below_{threshold:g}"


def fraction_below(per_frame: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Fraction of frames whose error is below each threshold (strictly)."""
    per_frame = np.asarray(per_frame, float).reshape(-1)
    if per_frame.size == 0:
        raise ValueError("fraction_below: no frames")
    s = np.sort(per_frame)
    return np.searchsorted(s, np.asarray(thresholds, float), side="left") / s.size


def joint_errors(pred: np.ndarray, true: np.ndarray, active: list[int] | np.ndarray) -> np.ndarray:
    """(N, A) absolute joint-angle errors over the active joints."""
    pred, true = np.asarray(pred, float), np.asarray(true, float)
    if pred.shape != true.shape or pred.ndim != 2:
        raise ValueError(
            f"joint_errors: prediction {pred.shape} vs truth {true.shape}, expected equal (N, J)"
        )
    return np.abs(pred - true)[:, np.asarray(active)]


def keypoint_errors(kp_pred: np.ndarray, kp_true: np.ndarray) -> np.ndarray:
    """(N, K) Euclidean keypoint distances."""
    if kp_pred.shape != kp_true.shape or kp_pred.ndim != 3:
        raise ValueError(
            f"keypoint_errors: {kp_pred.shape} vs {kp_true.shape}, expected equal (N, K, 3)"
        )
    return np.linalg.norm(np.asarray(kp_pred, float) - np.asarray(kp_true, float), axis=-1)


def summary(err: np.ndarray) -> dict[str, float]:
    """Scalar metrics of (N, A) joint errors: means and the high-precision fractions."""
    worst = err.max(1)
    out = {"mean_abs_err": float(err.mean()), "mean_max_err": float(worst.mean())}
    for t, f in zip(HIGH_PRECISION, fraction_below(worst, np.array(HIGH_PRECISION)), strict=True):
        out[below_key(t)] = float(f)
    return out
