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
- :class:`JointHead`: the keypoints in a palm frame built in the graph
  (wrist; index, middle and ring MCPs), an MLP, joints squashed into limits.
- :class:`Keypose`: both, with the TeachNet-run interface (``human``,
  ``policy("human")``) so evaluation, export and teleop treat it as any run.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F
from torch.utils.data import Dataset

from shadowmap.spec import BIGHAND_JOINTS, BIGHAND_PALM
from shadowmap.vision import DEFAULT_CROP

from .family import Batch, Family
from .joints import JointSpace
from .models import CROP, Bounded
from .upright import Upright, warp
from .variants import JointPolicy

KEYPOINTS = len(BIGHAND_JOINTS)
HALF_CUBE_MM = DEFAULT_CROP.cube[2] / 2.0  # keypoint unit: the crop's depth encoding
STRIDE = 4  # crop pixels per feature pixel
# the fitted palm frame's points
WRIST, IMCP, MMCP, RMCP = BIGHAND_PALM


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


def palm_frame(kp: torch.Tensor) -> torch.Tensor:
    """(N, 21, 3) keypoints -> the same in a palm frame: wrist at 0, z to the mean of
    the index, middle and ring MCPs, x from ring to index MCP (Gram-Schmidt: plain
    tensor ops, so it exports). Well conditioned: a 44 mm baseline across the palm."""
    w = kp[:, WRIST]
    z = kp[:, [IMCP, MMCP, RMCP]].mean(1) - w
    z = z / torch.linalg.vector_norm(z, dim=-1, keepdim=True).clamp_min(1e-6)
    a = kp[:, IMCP] - kp[:, RMCP]
    x = a - (a * z).sum(-1, keepdim=True) * z
    x = x / torch.linalg.vector_norm(x, dim=-1, keepdim=True).clamp_min(1e-6)
    y = torch.cross(z, x, dim=-1)
    rot = torch.stack([x, y, z], 1)  # rows: the frame's axes
    return (kp - w[:, None]) @ rot.transpose(1, 2)


class Grouped(nn.Linear):
    """``members`` independent linear layers applied at once: (K, N, in) -> (K, N, out),
    each initialised as ``nn.Linear`` is (one batched matmul; it exports to ONNX)."""

    def __init__(self, members: int, d_in: int, d_out: int) -> None:
        nn.Module.__init__(self)
        self.in_features, self.out_features = d_in, d_out
        self.weight = nn.Parameter(torch.empty(members, d_in, d_out))
        self.bias = nn.Parameter(torch.empty(members, 1, d_out))
        bound = d_in**-0.5
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class GroupedNorm(nn.Module):
    """LayerNorm over the last axis with each member's own scale and shift: (K, N, d)."""

    def __init__(self, members: int, d: int) -> None:
        super().__init__()
        self.d = d  # a constant shape: the ONNX exporter cannot take x.shape here
        self.weight = nn.Parameter(torch.ones(members, 1, d))
        self.bias = nn.Parameter(torch.zeros(members, 1, d))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.layer_norm(x, (self.d,)) * self.weight + self.bias


class JointHead(nn.Module):
    """(N, 21, 3) keypoints (mm / 125) -> (N, A) active joints within limits.

    ``context``: the head also reads, per keypoint, the estimator's vote spread and
    its vote-weighted feature (:meth:`DenseKeypoints.features`), so it can tell a
    sure keypoint from a guess and see the hand beyond 21 points (docs/teachnet.md:
    +2.9 points under 0.2 rad on validation with the estimator unchanged).
    ``members`` > 1: that many MLPs, each trained on its own loss (:meth:`members_raw`),
    their raw outputs averaged (an ensemble; docs/teachnet.md).
    """

    def __init__(
        self,
        space: JointSpace,
        hidden: int = 512,
        layers: int = 3,
        context: int = 0,
        project: int = 16,
        dropout: float = 0.1,
        members: int = 1,
    ) -> None:
        super().__init__()
        if members < 1:
            raise ValueError(f"a joint head has at least one member, got {members}")
        self.context, self.members = context > 0, members
        # one member: plain layers, so the weights of models stored before ensembles load
        linear = nn.Linear if members == 1 else (lambda a, b: Grouped(members, a, b))
        layer_norm = nn.LayerNorm if members == 1 else (lambda d: GroupedNorm(members, d))
        d = 3 * KEYPOINTS
        if self.context:
            self.project = linear(context, project)
            d += KEYPOINTS * (project + 3)
        mods: list[nn.Module] = []
        for _ in range(layers):
            mods += [linear(d, hidden), layer_norm(hidden), nn.GELU()]
            if self.context and dropout:
                mods.append(nn.Dropout(dropout))
            d = hidden
        mods.append(linear(d, space.n_active))
        self.mlp = nn.Sequential(*mods)
        self.bound = Bounded(*space.active_limits())

    def raw(
        self,
        kp: torch.Tensor,
        spread: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Before the bound (what a JointPolicy's branch returns): the members' mean."""
        if self.members > 1:
            return self.members_raw(kp, spread, context).mean(0)
        n = kp.shape[0]
        x = palm_frame(kp).reshape(n, -1) * 4.0  # x4: palm-sized to O(1)
        if self.context:
            sure, c = self._context(n, spread, context)
            x = torch.cat([x, self.project(c).reshape(n, -1), sure], 1)
        return self.mlp(x)

    def members_raw(
        self,
        kp: torch.Tensor,
        spread: torch.Tensor | None = None,
        context: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(K, N, A): every member's output before the bound."""
        n, k = kp.shape[0], self.members
        if k == 1:
            return self.raw(kp, spread, context)[None]
        x = (palm_frame(kp).reshape(n, -1) * 4.0).expand(k, n, -1)
        if self.context:
            sure, c = self._context(n, spread, context)
            c = self.project(c.reshape(1, -1, c.shape[-1]).expand(k, -1, -1))
            x = torch.cat([x, c.reshape(k, n, -1), sure.expand(k, n, -1)], -1)
        return self.mlp(x)

    def _context(self, n: int, spread, context) -> tuple[torch.Tensor, torch.Tensor]:
        if spread is None or context is None:
            raise ValueError("this head reads the estimator's spread and context too")
        # log-variance: O(1) over the range the votes spread (1e-4 .. 1 half-cubes^2)
        return torch.log(spread + 1e-6).reshape(n, -1) / 5.0, context

    def forward(self, kp: torch.Tensor, *extra: torch.Tensor) -> torch.Tensor:
        return self.bound(self.raw(kp, *extra))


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


class _Chain(nn.Module):
    """crop -> keypoints -> active joints (the ``branch`` a JointPolicy wraps)."""

    def __init__(self, keypoints: DenseKeypoints, head: JointHead) -> None:
        super().__init__()
        self.keypoints, self.head = keypoints, head

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.head.context:
            return self.head.raw(*self.keypoints.features(x))
        return self.head.raw(self.keypoints(x))


class Keypose(Family):
    """The model of the ``keypose`` variant; one human branch, no robot branch.

    Trained with both losses at once: the estimator on the true keypoints, the
    head on the estimator's current predictions (detached), so the head learns
    the error the estimator really makes. :meth:`freeze` ``"keypoints"`` trains
    the head alone on a fixed estimator (`train --freeze keypoints`): a new head
    on a trained estimator, at the cost of the estimator's forward pass only.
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
    ) -> None:
        super().__init__()
        self.space = space
        self.keypoints = DenseKeypoints(width, upright)
        self.head = JointHead(space, context=2 * width if context else 0, members=members)
        self.human = _Chain(self.keypoints, self.head)
        self.frozen = False

    def freeze(self, part: str) -> None:
        if part != "keypoints":
            raise ValueError(f"keypose can freeze 'keypoints' (the estimator), not {part!r}")
        self.keypoints.requires_grad_(False)
        self.frozen = True

    def forward(self, human: torch.Tensor, robot: torch.Tensor | None = None) -> dict:
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.frozen):
            kp, spread, context = self.keypoints.features(human)
        return self._on(kp, spread, context)

    def _on(self, kp: torch.Tensor, spread: torch.Tensor, context: torch.Tensor) -> dict:
        extra = (spread.detach(), context.detach().float()) if self.head.context else ()
        if self.head.members == 1:
            return {"keypoints": kp, "q_human": self.head(kp.detach(), *extra)}
        members = self.head.members_raw(kp.detach(), *extra)  # (K, N, A)
        # each member learns on its own loss (an ensemble); the policy averages them
        q = self.head.bound(members.mean(0))
        return {"keypoints": kp, "q_human": q, "q_members": self.head.bound(members)}

    def run(self, net: nn.Module, b: Batch) -> dict:
        if FEATURES[0] in b:  # a FeatureCache batch: the frozen estimator ran already
            return self._on(*(b[k] for k in FEATURES))
        return net(b["human"])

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
        parts: dict[str, list[torch.Tensor]] = {k: [] for k in FEATURES + keep}
        training, device = self.training, next(self.parameters()).device
        self.eval()
        n = len(data)
        bar = progress_bar(total=passes * n, desc=f"estimator outputs, {passes} pass(es)")
        try:
            for p in range(passes):
                torch.manual_seed(seed * 1009 + p)  # the dataset draws its augmentation from it
                for b in make_loader(data, batch):
                    out = self.keypoints.features(b["human"].to(device))
                    kp, spread, context = (v.float().cpu() for v in out)
                    for k, v in zip(FEATURES, (kp, spread, context.half()), strict=True):
                        parts[k].append(v)  # context in half precision: half the memory
                    for k in keep:
                        parts[k].append(b[k])
                    bar.update(len(kp))
        finally:
            bar.close()
            self.train(training)
        return FeatureCache({k: torch.cat(v) for k, v in parts.items()})

    def loss(self, out: dict, b: Batch, critic: nn.Module | None = None) -> dict[str, torch.Tensor]:
        target = (b["human_keypoints"] - b["human_center"][:, None]) / HALF_CUBE_MM
        kp = F.smooth_l1_loss(out["keypoints"], target.float(), beta=0.02)
        q = out.get("q_members", out["q_human"])
        return {
            "keypoints": kp.detach() if self.frozen else kp,  # frozen: logged, not learnt
            "joints": F.mse_loss(q, self.space.select(b["joints"]).float().expand_as(q)),
        }

    def predict(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        return self.run(self, b)["q_human"], self.space.select(b["joints"])

    def policy(self, side: str = "human") -> JointPolicy:
        if side != "human":
            raise ValueError("keypose has only a human branch")
        return JointPolicy(self.human, self.head.bound, self.space)
