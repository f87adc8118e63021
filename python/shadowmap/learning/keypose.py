"""Keypose: a dense 3-D keypoint estimator, then a learned keypoint-to-joint head.

Why two stages: the robot joint labels are a smooth function of the 21 human
keypoints in the palm frame (an MLP on exact keypoints scores 91 % of frames
within 0.1 rad), and retargeting noisy keypoints by IK throws most of that
away (docs/mapping.md); so the network estimates keypoints, and a head that
was trained on the estimator's own predictions maps them to joints.

- :class:`DenseKeypoints`: the crop is turned hand-up (:class:`Upright`), a
  small residual CNN gives a 25x25 feature map, and every feature pixel votes
  for every keypoint: a weight and a 3-D offset from the pixel's own position
  (its crop coordinates and depth). A keypoint is the softmax-weighted mean of
  the votes (the A2J / AWR family: translation-equivariant, no fully
  connected regressor to learn the geometry). Output: keypoints relative to
  the crop centre, in half-cube units (mm / 125), turned back to the crop's
  axes (x right, y down, z away from the camera).
- :class:`JointHead` (learning/joint_head.py): the keypoints in a palm frame
  built in the graph (wrist; index, middle and ring MCPs), an MLP (or an
  ensemble of them), joints squashed into limits.
- :class:`Keypose`: both, with the TeachNet-run interface (``human``,
  ``policy("human")``) so evaluation, export and teleop treat it as any run.
"""

from __future__ import annotations

import math
from functools import partial

import torch
from torch import nn
from torch.nn import functional as F
from torch.utils.data import Dataset

from shadowmap.vision import DEFAULT_CROP

from .choices import WORST_WEIGHT
from .family import Batch, Family
from .joint_head import KEYPOINTS, JointHead
from .joints import JointSpace
from .models import CROP
from .upright import Upright, warp
from .variants import JointPolicy

HALF_CUBE_MM = DEFAULT_CROP.cube[2] / 2.0  # keypoint unit: the crop's depth encoding
STRIDE = 4  # crop pixels per feature pixel


class GroupNorm(nn.GroupNorm):
    """GroupNorm on a contiguous (NCHW) copy: on a channels-last bf16 tensor torch's CPU
    kernel took half of each training step; this one step is 1.4x faster, same math
    and weights (bench/bench_train.py --variants keypose)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not x.is_contiguous(memory_format=torch.channels_last) or x.is_contiguous():
            return super().forward(x)
        return super().forward(x.contiguous()).contiguous(memory_format=torch.channels_last)


def norm(c: int) -> nn.GroupNorm:
    """GroupNorm, not BatchNorm: the softmax over the votes turns a small shift of
    BatchNorm's running statistics (eval) against its batch statistics (training)
    into keypoints tens of millimetres off; GroupNorm is the same in both modes."""
    return GroupNorm(min(8, c // 4), c)


class Block(nn.Module):
    """Two 3x3 convs (dilated by ``d``) with an identity or 1x1 shortcut."""

    def __init__(self, cin: int, cout: int, d: int = 1) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(cin, cout, 3, padding=d, dilation=d, bias=False),
            norm(cout),
            nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, padding=d, dilation=d, bias=False),
            norm(cout),
        )
        self.skip = nn.Identity() if cin == cout else nn.Conv2d(cin, cout, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.skip(x) + self.body(x))


class DenseKeypoints(nn.Module):
    """(N, 1, 100, 100) normalised crops -> (N, 21, 3) keypoints, crop centre at 0, mm / 125."""

    def __init__(self, width: int = 32, upright: bool = True) -> None:
        super().__init__()
        w = width
        self.stem = nn.Sequential(
            nn.Conv2d(1, w // 2, 5, stride=2, padding=2, bias=False),  # 50 x 50
            norm(w // 2),
            nn.ReLU(inplace=True),
            nn.Conv2d(w // 2, w, 3, stride=2, padding=1, bias=False),  # 25 x 25
            norm(w),
            nn.ReLU(inplace=True),
        )
        self.body = nn.Sequential(Block(w, w), Block(w, 2 * w), Block(2 * w, 2 * w, 2))
        self.votes = nn.Conv2d(2 * w, KEYPOINTS * 4, 1)
        self.upright = Upright(CROP) if upright else None
        n = CROP // STRIDE
        c = (n - 1) / 2.0
        ax = (torch.arange(n, dtype=torch.float32) - c) / c * ((CROP - STRIDE) / CROP)
        v, u = torch.meshgrid(ax, ax, indexing="ij")
        # feature pixel centres in half-cube units (the crop spans -1..1)
        self.register_buffer("uv", torch.stack([u.reshape(-1), v.reshape(-1)], 0), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)[0]

    def features(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(keypoints, spread, context): the keypoints as :meth:`forward`; per keypoint the
        variance of its votes along the turned crop's axes (N, 21, 3; how sure it is) and
        its vote-weighted mean feature (N, 21, 2 * width; what the crop looks like there)."""
        n = x.shape[0]
        if self.upright is not None:
            r = self.upright.rotation(x)  # R h = up; the turned crop shows input pixel R^T p'
            x = warp(x, self.upright.grid, r)
        feat = self.body(self.stem(x))
        f = self.votes(feat)  # (N, 84, 25, 25)
        f = f.reshape(n, KEYPOINTS, 4, -1).float()
        w = torch.softmax(f[:, :, 0], dim=-1)  # (N, 21, P)
        depth = F.avg_pool2d(x.float(), STRIDE).reshape(n, 1, -1)  # (N, 1, P), background 1
        pos = torch.cat([self.uv.expand(n, 2, -1), depth], 1)  # (N, 3, P)
        votes = pos[:, None] + f[:, :, 1:]  # (N, 21, 3, P)
        kp = (votes * w[:, :, None]).sum(-1)  # (N, 21, 3)
        spread = ((votes - kp[..., None]) ** 2 * w[:, :, None]).sum(-1)
        context = w @ feat.float().reshape(n, feat.shape[1], -1).transpose(1, 2)
        if self.upright is not None:  # back to the crop's axes: p = R^T p'
            kp = torch.cat([kp[..., :2] @ r, kp[..., 2:]], -1)
        return kp, spread, context


#: the estimator's outputs a FeatureCache holds (DenseKeypoints.features)
FEATURES = ("kp", "spread", "context")


class FeatureCache(Dataset):
    """Tensors by key, one row per item; indexed by a list of items it returns a whole
    batch (``learning.data.batched``), as the zarr dataset does."""

    batched = True

    def __init__(self, tensors: dict[str, torch.Tensor]) -> None:
        sizes = {len(v) for v in tensors.values()}
        if len(sizes) != 1:
            raise ValueError(f"FeatureCache: tensors of different lengths {sorted(sizes)}")
        self.tensors = tensors
        self.keys = tuple(tensors)

    def __len__(self) -> int:
        return len(next(iter(self.tensors.values())))

    def __getitem__(self, i):
        return {k: v[i] for k, v in self.tensors.items()}


def add_center_term(kp: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
    """Keypoints relative to the crop centre (N, 21, 3; half-cube units) with the lateral
    term no crop shows added: ``(xc/zc, yc/zc) * (z - zc)`` from the crop's centre
    (N, 3; mm, camera frame). A point at depth offset dz behind the centre's pixel lies
    that much further along the centre's ray; measured, this term was 9.5 of the
    estimator's 12.2 mm (docs/teachnet.md, "The crop centre")."""
    ratio = (center[:, :2] / center[:, 2:3]).to(kp.dtype)
    return torch.cat([kp[..., :2] + ratio[:, None, :] * kp[..., 2:3], kp[..., 2:]], -1)


class _Chain(nn.Module):
    """crop (and its centre) -> keypoints -> active joints (the ``branch`` a JointPolicy
    wraps). ``takes_center``: the chain adds the centre term (:func:`add_center_term`)."""

    def __init__(self, keypoints: DenseKeypoints, head: JointHead, center: bool) -> None:
        super().__init__()
        self.keypoints, self.head, self.takes_center = keypoints, head, center

    def forward(self, x: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
        kp, spread, context = self.keypoints.features(x)
        kp = self.centered(kp, center)
        return self.head.raw(kp, spread, context) if self.head.context else self.head.raw(kp)

    def centered(self, kp: torch.Tensor, center: torch.Tensor | None) -> torch.Tensor:
        """The keypoints the head reads: with the centre term when the chain takes it."""
        if not self.takes_center:
            return kp
        if center is None:
            raise ValueError("this model reads the crop's centre (mm) beside the crop")
        return add_center_term(kp, center)


def worst_joint_l1(
    pred: torch.Tensor, target: torch.Tensor, weight: float = WORST_WEIGHT
) -> torch.Tensor:
    """l1 plus ``weight`` times each frame's largest joint error (its mean over frames):
    the paper's metric counts a frame only when every joint is close, so the worst
    joint of a frame weighs beside the mean (docs/teachnet.md, "The worst joint")."""
    err = (pred.float() - target.float()).abs()
    return err.mean() + weight * err.amax(-1).mean()


def mean_worst_joint_l1(
    pred: torch.Tensor, target: torch.Tensor, weight: float = WORST_WEIGHT
) -> torch.Tensor:
    """:func:`worst_joint_l1` with the worst joint taken of the ensemble's mean (pred
    (K, N, A): the output the metric scores) rather than of each member's own output;
    l1 still on every member. One member (N, A): the same as ``worst_joint_l1``
    (docs/teachnet.md, "The ensemble's worst joint")."""
    if pred.ndim < 3:
        return worst_joint_l1(pred, target, weight)
    err = (pred.float() - target.float()).abs()
    mean = (pred.float().mean(0) - target[0].float()).abs()
    return err.mean() + weight * mean.amax(-1).mean()


#: the head's joint losses by name (choices.JOINT_LOSSES is what the CLI offers). l1
#: scored 0.3-1.4 points above mse under every threshold on validation; huber is
#: quadratic within 0.05 rad, l1 beyond
JOINT_LOSS = {
    "mse": F.mse_loss,
    "l1": F.l1_loss,
    "huber": partial(F.smooth_l1_loss, beta=0.05),
    "l1-worst": worst_joint_l1,
    "l1-worst-mean": mean_worst_joint_l1,
}


class Keypose(Family):
    """The model of the ``keypose`` variant; one human branch, no robot branch.

    Trained with both losses at once: the estimator on the true keypoints, the
    head on the estimator's current predictions (detached), so the head learns
    the error the estimator really makes. ``joint_grad`` > 0 lets the joint loss
    reach the estimator too, scaled by it (`train --joint-grad`): the estimator
    then learns the keypoint errors that cost joints (docs/teachnet.md).
    :meth:`freeze` ``"keypoints"`` trains the head alone on a fixed estimator
    (`train --freeze keypoints`): a new head on a trained estimator, at the cost
    of the estimator's forward pass only.
    """

    robot = None
    input_keys = ("human", "joints", "human_keypoints", "human_center")

    def __init__(
        self,
        space: JointSpace,
        width: int = 32,
        upright: bool = True,
        context: bool = True,
        members: int = 1,
        joint_loss: str = "mse",
        head_width: int = 512,
        center: bool = False,
        bones: bool = False,
        joint_grad: float = 0.0,
    ) -> None:
        super().__init__()
        if joint_loss not in JOINT_LOSS:
            raise ValueError(f"joint_loss must be one of {tuple(JOINT_LOSS)}, got {joint_loss!r}")
        if not (joint_grad >= 0 and math.isfinite(joint_grad)):
            raise ValueError(f"joint_grad must be a finite number >= 0, got {joint_grad}")
        self.joint_grad = float(joint_grad)
        self.space = space
        self.joint_loss = JOINT_LOSS[joint_loss]
        self.keypoints = DenseKeypoints(width, upright)
        self.head = JointHead(
            space,
            hidden=head_width,
            context=2 * width if context else 0,
            members=members,
            bones=bones,
        )
        self.human = _Chain(self.keypoints, self.head, center)
        self.frozen = False

    def freeze(self, part: str) -> None:
        if part != "keypoints":
            raise ValueError(f"keypose can freeze 'keypoints' (the estimator), not {part!r}")
        if self.joint_grad:
            raise ValueError(
                f"joint_grad {self.joint_grad:g} trains the estimator through the head; "
                "with the estimator frozen there is nothing for it to move"
            )
        self.keypoints.requires_grad_(False)
        self.frozen = True

    def forward(
        self,
        human: torch.Tensor,
        robot: torch.Tensor | None = None,
        center: torch.Tensor | None = None,
    ) -> dict:
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.frozen):
            kp, spread, context = self.keypoints.features(human)
        return self._on(kp, spread, context, center)

    def _on(
        self,
        kp: torch.Tensor,
        spread: torch.Tensor,
        context: torch.Tensor,
        center: torch.Tensor | None = None,
    ) -> dict:
        kp = self.human.centered(kp, center)  # with the term the estimator cannot see
        fed = self._fed
        extra = (fed(spread), fed(context.float())) if self.head.context else ()
        if self.head.members == 1:
            return {"keypoints": kp, "q_human": self.head(fed(kp), *extra)}
        members = self.head.members_raw(fed(kp), *extra)  # (K, N, A)
        # each member learns on its own loss (an ensemble); the policy averages them
        q = self.head.bound(members.mean(0))
        return {"keypoints": kp, "q_human": q, "q_members": self.head.bound(members)}

    def _fed(self, t: torch.Tensor) -> torch.Tensor:
        """What the head reads of an estimator output: its value, with the joint loss's
        gradient into the estimator scaled by ``joint_grad`` (0: detached, the head
        learns the estimator's error and the estimator learns keypoints only)."""
        if not self.joint_grad or not t.requires_grad:
            return t.detach()
        return t.detach() + self.joint_grad * (t - t.detach())

    def run(self, net: nn.Module, b: Batch) -> dict:
        center = b.get("human_center")
        if FEATURES[0] in b:  # a FeatureCache batch: the frozen estimator ran already
            return self._on(*(b[k] for k in FEATURES), center)
        return net(b["human"], center=center)

    @torch.no_grad()
    def cache(self, data: Dataset, passes: int, seed: int = 0, batch: int = 256) -> FeatureCache:
        """The frozen estimator's outputs over ``passes`` passes of ``data`` (each with its
        own augmentation when ``data`` augments), with what the losses read: the head
        then trains for many epochs at the cost of ``passes`` estimator passes."""
        if not self.frozen:
            raise ValueError("cache the estimator's outputs only when it is frozen")
        from shadowmap.progress import progress_bar

        from .data import make_loader

        keep = tuple(k for k in self.input_keys if k != "human")  # what the losses read
        out: dict[str, torch.Tensor] = {}
        training, device = self.training, next(self.parameters()).device
        self.eval()
        n = len(data)
        bar = progress_bar(total=passes * n, desc=f"estimator outputs, {passes} pass(es)")
        at = 0
        try:
            for p in range(passes):
                torch.manual_seed(seed * 1009 + p)  # the dataset draws its augmentation from it
                for b in make_loader(data, batch):
                    kp, spread, context = self.keypoints.features(b["human"].to(device))
                    # context in half precision: half the memory
                    rows = dict(
                        zip(FEATURES, (kp.float(), spread.float(), context.half()), strict=True)
                    )
                    rows.update((k, b[k]) for k in keep)
                    if not out:  # written in place: no per-batch list, no final concatenation
                        out = {
                            k: torch.empty((passes * n, *v.shape[1:]), dtype=v.dtype)
                            for k, v in rows.items()
                        }
                    for k, v in rows.items():
                        out[k][at : at + len(kp)] = v
                    at += len(kp)
                    bar.update(len(kp))
        finally:
            bar.close()
            self.train(training)
        if at != passes * n:
            raise RuntimeError(f"the loader gave {at} items for {passes} passes of {n}")
        return FeatureCache(out)

    def loss(self, out: dict, b: Batch, critic: nn.Module | None = None) -> dict[str, torch.Tensor]:
        target = (b["human_keypoints"] - b["human_center"][:, None]) / HALF_CUBE_MM
        kp = F.smooth_l1_loss(out["keypoints"], target.float(), beta=0.02)
        q = out.get("q_members", out["q_human"])
        return {
            "keypoints": kp.detach() if self.frozen else kp,  # frozen: logged, not learnt
            "joints": self.joint_loss(q, self.space.select(b["joints"]).float().expand_as(q)),
        }

    def predict(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        return self.run(self, b)["q_human"], self.space.select(b["joints"])

    def policy(self, side: str = "human") -> JointPolicy:
        if side != "human":
            raise ValueError("keypose has only a human branch")
        return JointPolicy(self.human, self.head.bound, self.space)
