"""`Aligner`: a learned last turn and shift of the upright human crop (optional, `--align`).

The crop centre found from depth alone is off the hand's keypoint centre by
a median 11 mm in the image plane, and `Upright`'s turn by a median 8-19 deg
(worse, flipped, on a few % of frames); test-set error grows with both. A
small CNN on the upright crop regresses where the keypoint centre is and
which way the hand points (DeepPrior++'s centre refinement, plus the roll),
supervised by the dataset's keypoints; the crop is then resampled so both
are where a perfect crop would have them. All in the model, so it exports
with it and a deployed model still takes the plain crop.
"""

from __future__ import annotations

import torch
from torch import nn

from shadowmap.spec import BIGHAND_JOINTS

from .upright import pixel_grid, rotation_to_up, warp

WRIST, MIDDLE_MCP = BIGHAND_JOINTS.index("Wrist"), BIGHAND_JOINTS.index("MMCP")


def _conv(cin: int, cout: int, k: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, stride=2, padding=k // 2, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class Aligner(nn.Module):
    """(N, 1, S, S) upright crop -> (realigned crop, (N, 4) prediction).

    The prediction is the keypoint centre's offset from the crop centre (in
    units of the inscribed radius) and the unit wrist-to-middle-knuckle
    direction, both in the input crop's pixel axes (v down).
    """

    def __init__(self, size: int = 100, width: int = 16) -> None:
        super().__init__()
        convs = nn.Sequential(
            nn.AvgPool2d(2),
            _conv(1, width, 5),
            _conv(width, 2 * width, 3),
            _conv(2 * width, 2 * width, 3),
            nn.Flatten(),
        )
        with torch.no_grad():
            flat = convs(torch.zeros(1, 1, size, size)).shape[1]
        self.net = nn.Sequential(
            convs, nn.Linear(flat, 64), nn.ReLU(inplace=True), nn.Linear(64, 4)
        )
        # it starts as no shift and no turn, so early training sees Upright's crop
        with torch.no_grad():
            self.net[-1].weight.mul_(0.01)
            self.net[-1].bias.copy_(torch.tensor([0.0, 0.0, 0.0, -1.0]))
        self.register_buffer("grid", pixel_grid(size), persistent=False)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        pred = self.net(x).float()
        turn, shift = self.transform(pred)
        return warp(x, self.grid, turn, shift), pred

    @staticmethod
    def transform(pred: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The turn R and shift s (grid units) of `warp` for a prediction (no gradient)."""
        shift = pred[:, :2].detach().clamp(-0.5, 0.5)  # at most a quarter crop
        d = pred[:, 2:].detach()
        d = d / torch.linalg.vector_norm(d, dim=1, keepdim=True).clamp_min(1e-6)
        return rotation_to_up(d), shift


def align_targets(crop_kp: torch.Tensor, turn: torch.Tensor, size: int = 100) -> torch.Tensor:
    """(N, 4) targets from (N, 21, 2) keypoints in crop pixels and the turn R already applied."""
    c = (size - 1) / 2.0
    kp = crop_kp.float() - c
    centre = kp.mean(1) / c  # vision.crop.keypoint_center's definition, in crop pixels
    d = kp[:, MIDDLE_MCP] - kp[:, WRIST]
    d = d / torch.linalg.vector_norm(d, dim=1, keepdim=True).clamp_min(1e-6)
    rot = turn.float()
    return torch.cat([(rot @ centre[:, :, None])[..., 0], (rot @ d[:, :, None])[..., 0]], 1)


def align_loss(pred: torch.Tensor, crop_kp: torch.Tensor, turn: torch.Tensor) -> torch.Tensor:
    """MSE of the predicted centre offset and direction against the keypoints' own."""
    return torch.mean((pred.float() - align_targets(crop_kp, turn)) ** 2)
