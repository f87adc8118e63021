"""The paper's variants (Single Human/Robot, Teach Hard/Soft x Early/Late) and HandIK's net.

Teach variants train both branches at once: each regresses the joints, and a
consistency term pulls the student's (human) features at the alignment point
towards the teacher's (robot). With `share_head` (default) the layers after
the alignment point are one module used by both branches, so an aligned
student embedding is read by the teacher's regressor.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from shadowmap.spec import BIGHAND_JOINTS, CROP

from . import losses
from .align import align_loss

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
from .config import ModelConfig
from .crop_keypoints import crop_keypoint_loss
from .family import Batch, Family, RetargetFn
from .joints import JointSpace
from .losses import Discriminator
from .models import Bounded, Branch, BranchConfig


class TeachNet(Family):
    """Both branches (as the variant needs), bounded outputs over the active joints.

    `mc.upright`: the human branch turns its crop hand-up first (`Upright`);
    robot views are upright already. `frozen_teacher`: the robot branch will be
    a pretrained teacher, so the student trains its own copy of the head.
    """

    def __init__(
        self,
        variant: Variant,
        cfg: BranchConfig,
        space: JointSpace,
        mc: ModelConfig | None = None,
        frozen_teacher: bool = False,
    ) -> None:
        super().__init__()
        mc = mc if mc is not None else ModelConfig()
        self.variant, self.space, self.mc, self.branch_cfg = variant, space, mc, cfg
        self.robot_frozen = False
        lo, hi = space.active_limits()
        self.bound = Bounded(lo, hi, mc.bound)
        n = space.n_active
        keypoints = len(BIGHAND_JOINTS) if mc.keypoint_weight > 0 else 0
        self.human = (
            Branch(cfg, n, upright=mc.upright, align=mc.align, keypoints=keypoints)
            if variant.human
            else None
        )
        self.robot = Branch(cfg, n) if variant.robot else None
        share = mc.share_head and not frozen_teacher
        if self.human is not None and self.robot is not None and share:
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

    # -- the Family interface ---------------------------------------------------------
    @property
    def input_keys(self) -> tuple[str, ...]:  # type: ignore[override]
        v, human = self.variant, self.human
        keys = [k for k, on in (("human", v.human), ("robot", v.robot)) if on] + ["joints"]
        if human is not None and (human.aligner is not None or human.keypoint_head is not None):
            keys.append("human_crop_keypoints")
        if human is not None and human.keypoint_head is not None:
            keys.append("human_crop_depth")
        return tuple(keys)

    @property
    def side(self) -> str:
        """The branch that is scored: human, or robot for Single Robot."""
        return "robot" if self.human is None else "human"

    def run(self, net: nn.Module, b: Batch) -> dict[str, torch.Tensor]:
        return net(b.get("human"), b.get("robot"))

    def loss(
        self, out: dict[str, torch.Tensor], b: Batch, critic: nn.Module | None = None
    ) -> dict[str, torch.Tensor]:
        mc, target = self.mc, self.space.select(b["joints"])
        terms: dict[str, torch.Tensor] = {}
        for side in ("human", "robot"):
            if f"q_{side}" in out and not (side == "robot" and self.robot_frozen):
                terms[side] = losses.joint_mse(out[f"q_{side}"], target)
        if "align_human" in out and "human_crop_keypoints" in b:
            terms["align"] = mc.align_weight * align_loss(
                out["align_human"], b["human_crop_keypoints"], out["turn_human"]
            )
        if "keypoints_human" in out and "human_crop_depth" in b:
            terms["keypoints"] = mc.keypoint_weight * crop_keypoint_loss(
                out["keypoints_human"],
                b["human_crop_keypoints"],
                b["human_crop_depth"],
                out["crop_turn_human"],
                out["crop_shift_human"],
            )
        if self.variant.consistency == "hard":
            terms["consistency"] = mc.consistency_weight * losses.hard_consistency(
                out["z_human"], out["z_robot"]
            )
        elif self.variant.consistency == "soft":
            if critic is None:
                raise ValueError(f"variant {self.variant.name} trains with a critic; none given")
            # the critic's own module (not its DDP wrapper): these critic grads are discarded
            terms["adversarial"] = mc.soft_alpha * losses.soft_generator_loss(
                critic, out["z_human"]
            )
            self._z = (out["z_human"].detach(), out["z_robot"].detach())
        if mc.bound == "clamp":
            lo, hi = self.bound.lower, self.bound.upper
            terms["limits"] = mc.limit_weight * sum(
                losses.limit_loss(out[k], lo, hi) for k in ("q_human", "q_robot") if k in out
            )
        return terms

    def predict(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        out = self(b.get("human"), b.get("robot"))
        return out[f"q_{self.side}"], self.space.select(b["joints"])

    def joints(self, b: Batch, retarget: RetargetFn | None = None) -> np.ndarray:
        return self.policy(self.side)(b[self.side]).numpy()

    def make_critic(self) -> Discriminator | None:
        """The soft variants' critic over the alignment features (not part of the model)."""
        v, cfg = self.variant, self.branch_cfg
        if v.consistency != "soft":
            return None
        return Discriminator(
            cfg.embedding if v.point == "early" else (cfg.hidden or (cfg.embedding,))[-1]
        )

    def critic_loss(self, critic: nn.Module) -> torch.Tensor:
        return losses.soft_critic_loss(critic, *self._z)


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
        # a branch that reads the crop's centre (mm, camera frame) as a second input
        self.takes_center = bool(getattr(branch, "takes_center", False))

    def forward(self, x: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
        q = self.bound(self.branch(x, center) if self.takes_center else self.branch(x))
        full = self.fixed.unsqueeze(0).repeat(x.shape[0], 1).index_copy(1, self.active, q)
        if self.has_tied:  # coupled J1 = ratio * J2
            full = full.index_copy(
                1, self.tied, full.index_select(1, self.tied_source) * self.tied_ratio
            )
        return full


class KeypointNet(Family):
    """HandIK's first half: 21 human keypoints from the crop, in mm relative to the wrist.

    Targets are scaled by `scale_mm` (half the crop cube) so they are O(1).
    Retargeting only uses relative vectors, so the wrist offset is not needed.
    Evaluation retargets the predicted keypoints (the paper's HandIK).
    """

    input_keys = ("human", "human_keypoints")

    def __init__(
        self,
        cfg: BranchConfig,
        n_keypoints: int = len(BIGHAND_JOINTS),
        scale_mm: float = CROP.cube_mm / 2,
    ) -> None:
        super().__init__()
        self.branch = Branch(cfg, 3 * n_keypoints)
        self.n_keypoints, self.scale_mm = n_keypoints, float(scale_mm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.branch(x).view(-1, self.n_keypoints, 3) * self.scale_mm

    def target(self, keypoints_mm: torch.Tensor) -> torch.Tensor:
        return keypoints_mm - keypoints_mm[:, :1]

    def loss(
        self, out: torch.Tensor, b: Batch, critic: nn.Module | None = None
    ) -> dict[str, torch.Tensor]:
        s = self.scale_mm
        return {"keypoints": losses.joint_mse(out / s, self.target(b["human_keypoints"]) / s)}

    def predict(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        return self(b["human"]), self.target(b["human_keypoints"])

    def val_metrics(self, pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
        err = float(np.linalg.norm(pred - true, axis=-1).mean())
        return {"val_kp_err_mm": err, "score": err}

    def joints(self, b: Batch, retarget: RetargetFn | None = None) -> np.ndarray:
        if retarget is None:
            raise ValueError("HandIK predicts keypoints: evaluating it needs a retarget function")
        return retarget(self(b["human"]).numpy().astype(np.float64))

    def policy(self, side: str = "human") -> nn.Module:
        raise ValueError(
            "HandIK's network predicts keypoints, not joints: export a TeachNet variant"
        )
