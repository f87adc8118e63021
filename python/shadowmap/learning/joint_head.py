"""The keypoint-to-joint head of Keypose (learning/keypose.py): the 21 keypoints in a
palm frame built in the graph, an MLP (or an ensemble of them), joints squashed into
limits. Optionally it reads the estimator's vote spread and features per keypoint.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from shadowmap.spec import BIGHAND_JOINTS, BIGHAND_OF_FINGER, BIGHAND_PALM

from .joints import JointSpace
from .models import Bounded

KEYPOINTS = len(BIGHAND_JOINTS)
# the fitted palm frame's points
WRIST, IMCP, MMCP, RMCP = BIGHAND_PALM
# the hand's 20 bones, (parent, child): wrist -> MCP -> PIP -> DIP -> tip per finger
BONES = tuple((a, b) for f in BIGHAND_OF_FINGER for a, b in zip((WRIST, *f[:3]), f, strict=True))
_PARENT, _CHILD = (list(i) for i in zip(*BONES, strict=True))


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


def bone_directions(palm: torch.Tensor) -> torch.Tensor:
    """(N, 21, 3) palm-frame keypoints -> (N, 20 * 3): each bone's unit direction. The
    labels keep the human's segment directions at the robot's lengths (docs/mapping.md),
    so directions are what they depend on; positions also carry the hand's size."""
    d = palm[:, _CHILD] - palm[:, _PARENT]
    d = d / torch.linalg.vector_norm(d, dim=-1, keepdim=True).clamp_min(1e-6)
    return d.reshape(palm.shape[0], -1)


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
    ``bones``: the head also reads each bone's unit direction (:func:`bone_directions`).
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
        bones: bool = False,
    ) -> None:
        super().__init__()
        if members < 1:
            raise ValueError(f"a joint head has at least one member, got {members}")
        self.context, self.members, self.hidden = context > 0, members, hidden
        self.bones = bones
        # one member: plain layers, so the weights of models stored before ensembles load
        linear = nn.Linear if members == 1 else (lambda a, b: Grouped(members, a, b))
        layer_norm = nn.LayerNorm if members == 1 else (lambda d: GroupedNorm(members, d))
        d = 3 * KEYPOINTS + (3 * len(BONES) if bones else 0)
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
        x = self._inputs(kp)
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
        x = self._inputs(kp).expand(k, n, -1)
        if self.context:
            sure, c = self._context(n, spread, context)
            c = self.project(c.reshape(1, -1, c.shape[-1]).expand(k, -1, -1))
            x = torch.cat([x, c.reshape(k, n, -1), sure.expand(k, n, -1)], -1)
        return self.mlp(x)

    @torch.no_grad()
    def load_without_bones(self, other: JointHead) -> None:
        """Take the weights of ``other``, the same head that does not read bones: the bone
        inputs join with zero weights, so this head starts as exactly ``other``'s function
        and fine-tuning finds what the bones add (docs/teachnet.md, "Bone directions")."""
        if not self.bones or other.bones:
            raise ValueError("load_without_bones: from a head without bones into one with")
        state = other.state_dict()
        w = state["mlp.0.weight"]  # the input dimension is 1 for nn.Linear and Grouped
        at, n = 3 * KEYPOINTS, 3 * len(BONES)
        zeros = w.new_zeros((*w.shape[:1], n, *w.shape[2:]))
        state["mlp.0.weight"] = torch.cat([w[:, :at], zeros, w[:, at:]], 1)
        self.load_state_dict(state)

    def _inputs(self, kp: torch.Tensor) -> torch.Tensor:
        """(N, 63 or 123): palm-frame positions (x4: palm-sized to O(1)), then bones."""
        palm = palm_frame(kp)
        x = palm.reshape(kp.shape[0], -1) * 4.0
        return torch.cat([x, bone_directions(palm)], 1) if self.bones else x

    def _context(self, n: int, spread, context) -> tuple[torch.Tensor, torch.Tensor]:
        if spread is None or context is None:
            raise ValueError("this head reads the estimator's spread and context too")
        # log-variance: O(1) over the range the votes spread (1e-4 .. 1 half-cubes^2)
        return torch.log(spread + 1e-6).reshape(n, -1) / 5.0, context

    def forward(self, kp: torch.Tensor, *extra: torch.Tensor) -> torch.Tensor:
        return self.bound(self.raw(kp, *extra))
