"""`TrainConfig`: every setting of a training run, recorded as the run's config.json."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from shadowmap.spec import CROP

from .choices import ALL_VARIANTS

CONFIG_FILE = "config.json"  # runs.CONFIG_FILE (this module imports no torch: the CLI reads it)


@dataclass
class TrainConfig:
    data: str
    out: str
    variant: str = "hard-late"
    model: str = "light"
    epochs: int = 40  # hard-late, light, 15K training pairs: about 25 min on 2 cores
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    lr_schedule: str = "cosine"  # cosine: warm-up, then to 0 at `epochs`; step: StepLR
    lr_step: int = 8  # StepLR period in epochs (the paper: 80 of 200)
    lr_gamma: float = 0.5
    warmup_epochs: float = 0.5  # cosine only: linear warm-up from lr/10
    consistency_weight: float = 1.0  # hard variants
    soft_alpha: float = 0.1  # soft variants (the paper's alpha)
    bound: str = "sigmoid"  # or "clamp" + the joint-limit loss
    limit_weight: float = 1.0  # used with bound="clamp"
    share_head: bool = True
    upright: bool = True  # human branch turns its crop hand-up (learning/upright.py)
    align: bool = False  # then a learned turn and shift (learning/align.py)
    align_weight: float = 1.0
    # two-branch variants: "auto" trains a single-robot teacher first (OUT/teacher), then
    # freezes it; a run folder uses that run's robot branch; "" trains both jointly (the paper)
    teacher: str = "auto"
    teacher_init: bool = True  # the student starts as a copy of the teacher's branch
    teacher_epochs: int = 12  # "auto" teacher's epochs
    keypoint_weight: float = 0.0  # > 0: auxiliary crop-keypoint head (learning/crop_keypoints.py)
    keypoint_scale_mm: float = CROP.cube_mm / 2  # HandIK target scale (half the crop cube)
    patience: int = 10  # epochs without validation improvement before stopping; 0 = never
    max_minutes: float = 0.0  # wall-clock budget, checked per epoch; 0 = none
    seed: int = 0
    workers: int = 0
    device: str = "auto"
    amp: str = "auto"  # auto (GPU: bf16/fp16; CPU: bf16 if native), off, bf16, fp16
    threads: int = 0  # torch intra-op threads; 0 = torch's default
    channels_last: bool = True
    max_train_batches: int = 0  # per epoch, 0 = all (smoke tests, budgets)
    name: str = ""

    # fields that may differ when resuming (they do not change what is learnt)
    RESUMABLE = ("epochs", "patience", "max_minutes", "workers", "device", "threads", "out", "data")

    def validate(self) -> None:
        if self.variant not in ALL_VARIANTS:
            raise ValueError(
                f"unknown variant {self.variant!r}; choose one of {list(ALL_VARIANTS)}"
            )
        from .models import branch_config  # torch: only when a run is configured

        branch_config(self.model)
        for f in ("epochs", "batch_size"):
            if getattr(self, f) < 1:
                raise ValueError(f"{f} must be >= 1, got {getattr(self, f)}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.lr_schedule not in ("step", "cosine"):
            raise ValueError(f"lr_schedule must be step or cosine, got {self.lr_schedule!r}")
        if self.teacher_epochs < 1:
            raise ValueError(f"teacher_epochs must be >= 1, got {self.teacher_epochs}")
        if not (self.keypoint_weight >= 0 and math.isfinite(self.keypoint_weight)):
            raise ValueError(f"keypoint_weight must be >= 0, got {self.keypoint_weight}")
        if self.amp not in ("auto", "off", "bf16", "fp16"):
            raise ValueError(f"amp must be auto, off, bf16 or fp16, got {self.amp!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown training config keys {sorted(unknown)}")
        return cls(**d)


def stored_config(out: Path) -> dict[str, Any]:
    try:
        return json.loads((out / CONFIG_FILE).read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"--resume: {out / CONFIG_FILE} does not exist") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{out / CONFIG_FILE} is not valid JSON: {e}") from None
