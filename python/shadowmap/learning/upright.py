"""`Upright`: turns a human hand crop in its own plane so the hand points up.

Human crops show the hand at any roll about the camera axis, robot views all
show it upright; a small CNN spends most of its capacity on that roll. The
cue is the arm: where the crop's foreground crosses the inscribed circle's
rim, it is almost always the forearm leaving the crop, so the hand points
the other way. Without a clear crossing, the main axis of the foreground
gives the direction and its depth slope the sign (the arm end is the deeper
one). No cue, no turn.

Everything is computed inside the inscribed circle, so the estimate turns
with the crop (the training rotation augmentation stays valid), and from
plain tensor ops, so it exports to ONNX with the network. Measured on the
study set's validation and test subjects: the arm crosses the rim in 65-67 %
of frames, and there the direction is a median 7-8 deg from the
wrist-to-middle-knuckle one; otherwise 18-19 deg.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

RIM_PX = 4.0  # width of the rim band inside the inscribed circle
MIN_RIM_PIXELS = 10.0  # fewer foreground pixels on the rim: no crossing
MIN_PULL = 0.35  # the crossing's mean must lie this far out (x radius): one side, not all round
MIN_AXIS = 0.15  # (l1 - l2) / (l1 + l2) of the foreground's spread below this: no main axis
MIN_PIXELS = 30.0  # fewer foreground pixels: nothing to turn


class Upright(nn.Module):
    """(N, 1, S, S) normalised crops (background +1) -> the same, turned hand-up."""

    def __init__(self, size: int = 100) -> None:
        super().__init__()
        c = (size - 1) / 2.0
        v, u = torch.meshgrid(
            torch.arange(size, dtype=torch.float32) - c,
            torch.arange(size, dtype=torch.float32) - c,
            indexing="ij",
        )
        u, v = u.reshape(-1), v.reshape(-1)
        r = torch.sqrt(u * u + v * v)
        rim = (r > c - RIM_PX).float()
        self.radius = c
        # every moment is one matrix product: columns 1, u, v, uu, uv, vv, rim, rim u, rim v
        moments = torch.stack(
            [torch.ones_like(u), u, v, u * u, u * v, v * v, rim, rim * u, rim * v]
        )
        self.register_buffer("moments", moments.T.contiguous(), persistent=False)
        self.register_buffer("disc", (r <= c + 0.5).float(), persistent=False)
        self.register_buffer("grid", pixel_grid(size), persistent=False)
        self.register_buffer("up", torch.tensor([[0.0, -1.0]]), persistent=False)

    def direction(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 2) unit hand direction (du, dv) in pixels, v down; (0, -1) where there is no cue."""
        z = x.float().reshape(x.shape[0], -1)
        fg = (z < 0.999).float() * self.disc
        m = fg @ self.moments
        mz = (fg * z) @ self.moments[:, :3]
        n, nn_ = m[:, 0], m[:, 0].clamp_min(1.0)
        nr = m[:, 6]
        arm = m[:, 7:9] / nr.clamp_min(1.0)[:, None]
        arm_len = torch.linalg.vector_norm(arm, dim=1)
        by_rim = (nr >= MIN_RIM_PIXELS) & (arm_len >= MIN_PULL * self.radius)
        hand_rim = -arm / arm_len.clamp_min(1e-6)[:, None]

        mu, mv = m[:, 1] / nn_, m[:, 2] / nn_
        a = m[:, 3] / nn_ - mu * mu
        b = m[:, 4] / nn_ - mu * mv
        c = m[:, 5] / nn_ - mv * mv
        half = torch.sqrt(((a - c) / 2) ** 2 + b * b)
        lam = (a + c) / 2 + half
        # eigenvector of [[a, b], [b, c]] for lam, from whichever row is better conditioned
        e = torch.where(
            (a >= c)[:, None], torch.stack([lam - c, b], 1), torch.stack([b, lam - a], 1)
        )
        e = e / torch.linalg.vector_norm(e, dim=1).clamp_min(1e-6)[:, None]
        by_axis = 2 * half / (a + c).clamp_min(1e-6) >= MIN_AXIS
        # depth slope along e: sum fg z (p - mu) . e (the sum of fg (p - mu) is zero)
        su = mz[:, 1] - mu * mz[:, 0]
        sv = mz[:, 2] - mv * mz[:, 0]
        slope = su * e[:, 0] + sv * e[:, 1]
        hand_axis = torch.where((slope > 0)[:, None], -e, e)  # the deeper end is the arm

        up = self.up.expand_as(hand_rim)
        has = n >= MIN_PIXELS
        out = torch.where((has & by_axis)[:, None], hand_axis, up)
        return torch.where((has & by_rim)[:, None], hand_rim, out)

    def rotation(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 2, 2) rotation R that takes the hand direction to up: R h = (0, -1)."""
        return rotation_to_up(self.direction(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return warp(x, self.grid, self.rotation(x))


def pixel_grid(size: int) -> torch.Tensor:
    """(S*S, 2) pixel centres (x, y), row-major, in grid_sample's units (align_corners=True)."""
    c = (size - 1) / 2.0
    ax = (torch.arange(size, dtype=torch.float32) - c) / c
    v, u = torch.meshgrid(ax, ax, indexing="ij")
    return torch.stack([u.reshape(-1), v.reshape(-1)], 1)


def rotation_to_up(h: torch.Tensor) -> torch.Tensor:
    """(N, 2, 2) rotations R with R h = (0, -1) for unit (N, 2) directions h (v down)."""
    hx, hy = h[:, 0], h[:, 1]
    return torch.stack([torch.stack([-hy, hx], 1), torch.stack([-hx, -hy], 1)], 1)


def warp(
    x: torch.Tensor, grid: torch.Tensor, r: torch.Tensor, shift: torch.Tensor | None = None
) -> torch.Tensor:
    """Crops x (background +1) resampled so output pixel p' shows input pixel shift + R^T p'.

    ``grid``: (S*S, 2) pixel centres in grid_sample's normalised units; ``shift``
    (N, 2) in the same units. Nearest: no depth is blended across the silhouette.
    """
    n, _, hh, ww = x.shape
    g = grid @ r  # rows p'^T R = (R^T p')^T
    if shift is not None:
        g = g + shift[:, None, :]
    out = F.grid_sample(
        x.float() - 1.0, g.reshape(n, hh, ww, 2), mode="nearest", padding_mode="zeros",
        align_corners=True,
    )  # fmt: skip
    return (out + 1.0).to(x.dtype)
