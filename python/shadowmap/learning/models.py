"""One TeachNet branch: residual CNN encoder -> embedding -> regressor, in two sizes.

`faithful` follows the released network (docs/reference.md section 8): 7x7/2 conv 64,
3x3/2 max-pool, residual stages of 128/256/512 channels each ending in a
stride-2 1x1 conv (512x4x4 out), FC 8192->512->256->128 and a last layer.
`light` keeps the layout at a fraction of the width for real-time CPU use.

The regressor is split at the two alignment points the variants use:
`early` is the embedding output, `late` is the input of the last layer.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from shadowmap import spec

from .align import Aligner
from .choices import BOUND_MODES
from .upright import Upright, warp

CROP = spec.CROP.size  # network input size in pixels (the dataset's crop size)


@dataclass(frozen=True)
class BranchConfig:
    stem_channels: int
    stem_kernel: int
    stages: tuple[int, ...]  # channels of each residual stage
    blocks: tuple[int, ...]  # residual blocks per stage
    embedding: int  # width at the early alignment point
    hidden: tuple[int, ...]  # regressor widths; the last is the late alignment point

    def to_dict(self) -> dict:
        return asdict(self)


CONFIGS: dict[str, BranchConfig] = {
    "faithful": BranchConfig(64, 7, (128, 256, 512), (1, 2, 1), 512, (256, 128)),
    "light": BranchConfig(16, 5, (32, 64, 96), (1, 1, 1), 128, (128, 64)),
}


def branch_config(name: str) -> BranchConfig:
    try:
        return CONFIGS[name]
    except KeyError:
        raise ValueError(
            f"unknown model config {name!r}; choose one of {sorted(CONFIGS)}"
        ) from None


class ResidualBlock(nn.Module):
    """Two 3x3 convs with BN and an identity (or 1x1 projection) shortcut."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(cin, cout, 3, padding=1, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, padding=1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.short = (
            nn.Identity()
            if cin == cout
            else nn.Sequential(nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout))
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.body(x) + self.short(x))


def _down(c: int) -> nn.Sequential:
    # the released network halves resolution with a 1x1 stride-2 conv at each stage end
    return nn.Sequential(
        nn.Conv2d(c, c, 1, stride=2, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True)
    )


class Encoder(nn.Module):
    """(N, 1, 100, 100) depth crop -> (N, C*H*W) flat features."""

    def __init__(self, cfg: BranchConfig) -> None:
        super().__init__()
        k = cfg.stem_kernel
        layers: list[nn.Module] = [
            nn.Conv2d(1, cfg.stem_channels, k, stride=2, padding=k // 2, bias=False),
            nn.BatchNorm2d(cfg.stem_channels),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
        ]
        c = cfg.stem_channels
        for width, n in zip(cfg.stages, cfg.blocks, strict=True):
            for _ in range(n):
                layers.append(ResidualBlock(c, width))
                c = width
            layers.append(_down(c))
        self.net = nn.Sequential(*layers)
        with torch.no_grad():
            self.out_shape = tuple(self.net(torch.zeros(1, 1, CROP, CROP)).shape[1:])
        self.out_features = int(torch.tensor(self.out_shape).prod())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).flatten(1)


def _fc(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(cin, cout), nn.BatchNorm1d(cout), nn.ReLU(inplace=True))


class Branch(nn.Module):
    """Encoder + embedding + regressor; `forward` returns every alignment point."""

    def __init__(
        self,
        cfg: BranchConfig,
        n_out: int,
        upright: bool = False,
        align: bool = False,
        keypoints: int = 0,
    ) -> None:
        super().__init__()
        # human crops: turned hand-up first (no parameters, so state dicts are the same),
        # then optionally realigned by a learned turn and shift (`Aligner`)
        self.upright = Upright(CROP) if upright else None
        self.aligner = Aligner(CROP) if align else None
        self.encoder = Encoder(cfg)
        self.embed = _fc(self.encoder.out_features, cfg.embedding)
        widths = (cfg.embedding, *cfg.hidden)
        self.hidden = nn.Sequential(
            *[_fc(a, b) for a, b in zip(widths[:-1], widths[1:], strict=True)]
        )
        self.last = nn.Linear(widths[-1], n_out)
        self.early_dim, self.late_dim = cfg.embedding, widths[-1]
        # training-only head: `keypoints` crop keypoints (x, y, depth) from the embedding
        self.keypoint_head = nn.Linear(cfg.embedding, 3 * keypoints) if keypoints else None

    def _prepare(
        self, x: torch.Tensor, with_map: bool = False
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The crop the CNN sees; `with_map` adds the map of crop points onto it
        (`crop_turn` R and `crop_shift` s: p ends at R p - s, grid units)."""
        extra: dict[str, torch.Tensor] = {}
        if self.upright is None and self.aligner is None and not with_map:
            return x, extra
        n = x.shape[0]
        turn = torch.eye(2, device=x.device).expand(n, 2, 2)
        shift = torch.zeros(n, 2, device=x.device)
        if self.upright is not None:
            turn = self.upright.rotation(x)
            x = warp(x, self.upright.grid, turn)
        if self.aligner is not None:
            extra["turn"] = turn  # what the aligner's targets must be turned by
            x, extra["align"] = self.aligner(x)
            r2, s2 = self.aligner.transform(extra["align"])
            turn, shift = r2 @ turn, (r2 @ s2[:, :, None])[..., 0]
        if with_map:
            extra["crop_turn"], extra["crop_shift"] = turn, shift
        return x, extra

    def features(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        x, extra = self._prepare(x, with_map=self.keypoint_head is not None)
        early = self.embed(self.encoder(x))
        late = self.hidden(early)
        if self.keypoint_head is not None:
            extra["keypoints"] = self.keypoint_head(early)
        return {"early": early, "late": late, **extra}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.last(self.hidden(self.embed(self.encoder(self._prepare(x)[0]))))


class Bounded(nn.Module):
    """Keeps outputs in [lower, upper].

    `sigmoid`: bounded by construction. `clamp`: raw offsets from the range
    centre while training (the limit loss keeps them inside), clamped in eval
    mode so nothing out of range ever leaves a deployed model.
    """

    MODES = BOUND_MODES

    def __init__(self, lower: torch.Tensor, upper: torch.Tensor, mode: str = "sigmoid") -> None:
        super().__init__()
        if mode not in self.MODES:
            raise ValueError(f"unknown bound mode {mode!r}; choose one of {self.MODES}")
        self.mode = mode
        self.register_buffer("lower", lower.clone().float())
        self.register_buffer("upper", upper.clone().float())

    def forward(self, raw: torch.Tensor) -> torch.Tensor:
        # a NaN (e.g. from a corrupt crop) becomes the range centre, never a command
        raw = torch.nan_to_num(raw.float(), nan=0.0)
        if self.mode == "sigmoid":
            q = torch.sigmoid(raw) * (self.upper - self.lower) + self.lower
        else:
            q = raw + 0.5 * (self.lower + self.upper)
            if self.training:
                return q  # the limit loss sees the excursion
        return torch.maximum(torch.minimum(q, self.upper), self.lower)  # float rounding


def count_params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())
