"""Auxiliary keypoint supervision of the human branch (`--keypoint-weight`).

Joint angles are 17 numbers a frame; the 21 keypoints where the network's
crop shows them are 63 more, and they say where each finger is in the image,
which the angles only imply. A linear head on the embedding regresses them
while training (it is not part of a deployed model). Targets are in the
crop the CNN actually sees: pixel offsets from the centre in units of the
inscribed radius, turned and shifted as `Upright` and `Aligner` turned and
shifted the crop, and depth in the crop's own encoding (`normalize_depth`).
"""

from __future__ import annotations

import torch

from .models import CROP


def crop_keypoint_targets(
    crop_kp: torch.Tensor,
    crop_depth: torch.Tensor,
    turn: torch.Tensor,
    shift: torch.Tensor,
    size: int = CROP,
) -> torch.Tensor:
    """(N, 21, 3) targets from (N, 21, 2) crop pixels, (N, 21) encoded depths and the crop map.

    The map is the one `Branch` applied: a crop point p (grid units) ends at
    ``turn @ p - shift``.
    """
    c = (size - 1) / 2.0
    p = (crop_kp.float() - c) / c
    uv = p @ turn.float().transpose(1, 2) - shift.float()[:, None, :]
    return torch.cat([uv, crop_depth.float()[..., None]], -1)


def crop_keypoint_loss(
    pred: torch.Tensor,
    crop_kp: torch.Tensor,
    crop_depth: torch.Tensor,
    turn: torch.Tensor,
    shift: torch.Tensor,
) -> torch.Tensor:
    """MSE of the (N, 63) head output against `crop_keypoint_targets`."""
    target = crop_keypoint_targets(crop_kp, crop_depth, turn, shift)
    return torch.mean((pred.float().reshape(target.shape) - target) ** 2)
