"""The paper's variants (Single Human/Robot, Teach Hard/Soft x Early/Late) and HandIK's net.

Teach variants train both branches at once: each regresses the joints, and a
consistency term pulls the student's (human) features at the alignment point
towards the teacher's (robot). With `share_head` (default) the layers after
the alignment point are one module used by both branches, so an aligned
student embedding is read by the teacher's regressor.
"""

from __future__ import annotations

import torch
from torch import nn

from shadowmap.spec import CROP

# the variant table lives in .choices (no torch, for the CLI); its names stay importable here
from .choices import (  # noqa: F401
    ALL_VARIANTS,
    HANDIK,
    KEYPOSE,
    SINGLE_ROBOT,
    VARIANTS,
    Variant,
    get_variant,
)
from .joints import JointSpace
from .losses import Discriminator
from .models import Bounded, Branch, BranchConfig


class TeachNet(nn.Module):
    """Both branches (as the variant needs), bounded outputs over the active joints.

    `upright`: the human branch turns its crop hand-up first (`Upright`); robot
    views are upright already.
    """

    def __init__(
        self,
        variant: Variant,
        cfg: BranchConfig,
        space: JointSpace,
        share_head: bool = True,
        bound: str = "sigmoid",
        upright: bool = False,
        align: bool = False,
        keypoints: int = 0,
    ) -> None:
        super().__init__()
        self.variant, self.space = variant, space
        self.robot_frozen = False
        lo, hi = space.active_limits()
        self.bound = Bounded(lo, hi, bound)
        n = space.n_active
        self.human = (
            Branch(cfg, n, upright=upright, align=align, keypoints=keypoints)
            if variant.human
            else None
        )
        self.robot = Branch(cfg, n) if variant.robot else None
        if self.human is not None and self.robot is not None and share_head:
            for name in variant.shared_layers:
                setattr(self.robot, name, getattr(self.human, name))

    def freeze_robot(self) -> None:
        """A pretrained teacher: no gradients, and BatchNorm on its running statistics."""
        if self.robot is None:
            raise ValueError(f"variant {self.variant.name} has no robot branch")
        for p in self.robot.parameters():
            p.requires_grad_(False)
        self.robot_frozen = True
        self.robot.eval()

    def train(self, mode: bool = True) -> TeachNet:
        super().train(mode)
        if self.robot_frozen:
            self.robot.eval()
        return self

    def _run(self, branch: Branch, x: torch.Tensor) -> dict[str, torch.Tensor]:
        f = branch.features(x)
        out = {"q": self.bound(branch.last(f["late"])), "z": f[self.variant.point or "late"]}
        keep = ("align", "turn", "keypoints", "crop_turn", "crop_shift")
        out.update({k: f[k] for k in keep if k in f})
        return out

    def forward(
        self, human: torch.Tensor | None, robot: torch.Tensor | None
    ) -> dict[str, torch.Tensor]:
        """Active-joint predictions `q_human`/`q_robot`, features `z_human`/`z_robot`, and with
        an aligner its prediction `align_human` and the turn before it `turn_human`."""
        out: dict[str, torch.Tensor] = {}
        for side, branch, x in (("human", self.human, human), ("robot", self.robot, robot)):
            if branch is not None and x is not None:
                out.update({f"{k}_{side}": v for k, v in self._run(branch, x).items()})
        return out

    def policy(self, side: str = "human") -> JointPolicy:
        branch = self.human if side == "human" else self.robot
        if branch is None:
            raise ValueError(f"variant {self.variant.name} has no {side} branch")
        return JointPolicy(branch, self.bound, self.space)


def discriminator_for(variant: Variant, cfg: BranchConfig) -> Discriminator | None:
    """The soft variants' critic over the alignment features (own optimiser, not in TeachNet)."""
    if variant.consistency != "soft":
        return None
    return Discriminator(
        cfg.embedding if variant.point == "early" else (cfg.hidden or (cfg.embedding,))[-1]
    )


class JointPolicy(nn.Module):
    """Deployable branch: (N, 1, 100, 100) crop -> (N, 24) joints, canonical order, in limits."""

    def __init__(self, branch: Branch, bound: Bounded, space: JointSpace) -> None:
        super().__init__()
        self.branch, self.bound = branch, bound
        self.register_buffer("fixed", torch.tensor(space.fixed, dtype=torch.float32))
        self.register_buffer("active", torch.tensor(space.active, dtype=torch.long))
        dst, src, ratio = zip(*space.tied, strict=True) if space.tied else ((), (), ())
        self.register_buffer("tied", torch.tensor(dst, dtype=torch.long))
        self.register_buffer("tied_source", torch.tensor(src, dtype=torch.long))
        self.register_buffer("tied_ratio", torch.tensor(ratio, dtype=torch.float32))
        self.has_tied = bool(space.tied)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q = self.bound(self.branch(x))
        full = self.fixed.unsqueeze(0).repeat(x.shape[0], 1).index_copy(1, self.active, q)
        if self.has_tied:  # coupled J1 = ratio * J2
            full = full.index_copy(
                1, self.tied, full.index_select(1, self.tied_source) * self.tied_ratio
            )
        return full


class KeypointNet(nn.Module):
    """HandIK's first half: 21 human keypoints from the crop, in mm relative to the wrist.

    Targets are scaled by `scale_mm` (half the crop cube) so they are O(1).
    Retargeting only uses relative vectors, so the wrist offset is not needed.
    """

    def __init__(
        self, cfg: BranchConfig, n_keypoints: int = 21, scale_mm: float = CROP.cube_mm / 2
    ) -> None:
        super().__init__()
        self.branch = Branch(cfg, 3 * n_keypoints)
        self.n_keypoints, self.scale_mm = n_keypoints, float(scale_mm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.branch(x).view(-1, self.n_keypoints, 3) * self.scale_mm

    def target(self, keypoints_mm: torch.Tensor) -> torch.Tensor:
        return keypoints_mm - keypoints_mm[:, :1]
