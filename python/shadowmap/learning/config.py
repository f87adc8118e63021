"""`TrainConfig`: every setting of a training run, recorded as the run's config.json.

What shapes the network and its losses is one nested `ModelConfig`
(``config.model``); the rest says how to train it. The CLI and ``--config``
files use flat keys (``--bound``, ``--upright``): `TrainConfig.from_dict`
accepts both forms, and a run's config.json holds the nested one.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from shadowmap.spec import CROP

from .choices import ALL_VARIANTS, BOUND_MODES, JOINT_LOSSES, KEYPOSE

CONFIG_FILE = "config.json"  # runs.CONFIG_FILE (this module imports no torch: the CLI reads it)


@dataclass
class ModelConfig:
    """The network and its training objective (what a run's checkpoint is rebuilt from)."""

    size: str = "light"  # branch size (models.CONFIGS): light, faithful; `--model` on the CLI
    bound: str = "sigmoid"  # or "clamp" + the joint-limit loss
    limit_weight: float = 1.0  # used with bound="clamp"
    share_head: bool = True
    upright: bool = True  # human branch turns its crop hand-up (learning/upright.py)
    align: bool = False  # then a learned turn and shift (learning/align.py)
    align_weight: float = 1.0
    consistency_weight: float = 1.0  # hard variants
    soft_alpha: float = 0.1  # soft variants (the paper's alpha)
    keypoint_weight: float = 0.0  # > 0: auxiliary crop-keypoint head (learning/crop_keypoints.py)
    keypoint_scale_mm: float = CROP.cube_mm / 2  # HandIK target scale (half the crop cube)
    head_context: bool = True  # keypose: the head also reads vote spread and features
    head_members: int = 1  # keypose: an ensemble of this many head MLPs, outputs averaged
    head_width: int = 512  # keypose: hidden units of each head MLP
    joint_loss: str = "mse"  # keypose: the head's joint loss, JOINT_LOSSES (docs/teachnet.md)
    crop_center: bool = False  # keypose: keypoints get the crop centre's term (a 2nd input)
    head_bones: bool = False  # keypose: the head also reads each bone's unit direction
    joint_grad: float = 0.0  # keypose: scale of the joint loss's gradient into the estimator

    def validate(self) -> None:
        from .models import branch_config  # torch: only when a run is configured

        branch_config(self.size)
        if self.bound not in BOUND_MODES:
            raise ValueError(f"bound must be one of {list(BOUND_MODES)}, got {self.bound!r}")
        if not (self.keypoint_weight >= 0 and math.isfinite(self.keypoint_weight)):
            raise ValueError(f"keypoint_weight must be >= 0, got {self.keypoint_weight}")
        if self.head_members < 1:
            raise ValueError(f"head_members must be >= 1, got {self.head_members}")
        if not (self.joint_grad >= 0 and math.isfinite(self.joint_grad)):
            raise ValueError(f"joint_grad must be a finite number >= 0, got {self.joint_grad}")
        if self.head_width < 1:
            raise ValueError(f"head_width must be >= 1, got {self.head_width}")
        if self.joint_loss not in JOINT_LOSSES:
            raise ValueError(
                f"joint_loss must be one of {list(JOINT_LOSSES)}, got {self.joint_loss!r}"
            )

    #: what a missing key meant in the flat configs runs recorded before `ModelConfig`
    LEGACY = {"upright": False}
    #: fields added since, and what their absence means in any stored config
    ADDED = {
        "head_context": False,
        "head_members": 1,
        "head_width": 512,
        "joint_loss": "mse",
        "crop_center": False,
        "head_bones": False,
        "joint_grad": 0.0,
    }


#: flat (CLI) key -> ModelConfig field; every other ModelConfig field keeps its name
_FLAT = {"model": "size"}
_FLAT_OF = {v: k for k, v in _FLAT.items()}
MODEL_FIELDS = tuple(f.name for f in fields(ModelConfig))


@dataclass
class TrainConfig:
    data: str
    out: str
    variant: str = "hard-late"
    model: ModelConfig = field(default_factory=ModelConfig)
    epochs: int = 40  # hard-late, light, 15K training pairs: about 25 min on 2 cores
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    lr_schedule: str = "cosine"  # cosine: warm-up, then to 0 at `epochs`; step: StepLR
    lr_step: int = 8  # StepLR period in epochs (the paper: 80 of 200)
    lr_gamma: float = 0.5
    warmup_epochs: float = 0.5  # cosine only: linear warm-up from lr/10
    # two-branch variants: "auto" trains a single-robot teacher first (OUT/teacher), then
    # freezes it; a run folder uses that run's robot branch; "" trains both jointly (the paper)
    teacher: str = "auto"
    teacher_init: bool = True  # the student starts as a copy of the teacher's branch
    teacher_epochs: int = 12  # "auto" teacher's epochs
    init: str = ""  # a run folder (or .pt) whose weights the model starts from: fine-tuning
    freeze: str = ""  # a part of the model kept fixed (keypose: "keypoints", the estimator)
    # with freeze: the frozen part's outputs over this many augmented passes of the training
    # split (and once over validation), computed once; epochs then cycle over them. 0: none
    cache_passes: int = 0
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
        self.model.validate()
        for f in ("epochs", "batch_size"):
            if getattr(self, f) < 1:
                raise ValueError(f"{f} must be >= 1, got {getattr(self, f)}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.lr_schedule not in ("step", "cosine"):
            raise ValueError(f"lr_schedule must be step or cosine, got {self.lr_schedule!r}")
        if self.teacher_epochs < 1:
            raise ValueError(f"teacher_epochs must be >= 1, got {self.teacher_epochs}")
        if self.freeze not in ("", "keypoints"):
            raise ValueError(f"freeze must be '' or keypoints, got {self.freeze!r}")
        if self.cache_passes < 0 or (self.cache_passes and not self.freeze):
            raise ValueError(f"cache_passes needs --freeze and >= 0, got {self.cache_passes}")
        if self.model.crop_center and self.variant != KEYPOSE:
            raise ValueError("--crop-center: only keypose reads the crop's centre")
        if self.model.joint_loss != "mse" and self.variant != KEYPOSE:
            raise ValueError(f"--joint-loss {self.model.joint_loss}: only keypose has the choice")
        if self.freeze and self.variant != KEYPOSE:
            raise ValueError(f"--freeze {self.freeze}: only keypose has a part to freeze")
        if self.model.joint_grad and (self.variant != KEYPOSE or self.freeze):
            raise ValueError(
                f"--joint-grad {self.model.joint_grad:g}: only keypose, with its estimator "
                "trained (not --freeze), has a head to send the joint loss through"
            )
        if self.amp not in ("auto", "off", "bf16", "fp16"):
            raise ValueError(f"amp must be auto, off, bf16 or fp16, got {self.amp!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def of(cls, **flat: Any) -> TrainConfig:
        """From flat keys, as the CLI names them: ``TrainConfig.of(data=..., model="light",
        upright=False)``."""
        return cls.from_dict(flat)

    @classmethod
    def from_dict(cls, d: dict[str, Any], legacy: bool = False) -> TrainConfig:
        """Nested (config.json) or flat (CLI, ``--config``) keys; ``legacy``: a stored flat
        config of an older run, whose missing model keys take `ModelConfig.LEGACY`."""
        d = dict(d)
        model = d.pop("model", None)
        m: dict[str, Any] = dict(model) if isinstance(model, dict) else {}
        if isinstance(model, str):
            m["size"] = model
        for k in list(d):
            if k in _FLAT or (k in MODEL_FIELDS and k not in _TRAIN_FIELDS):
                m[_FLAT.get(k, k)] = d.pop(k)
        if legacy and not isinstance(model, dict):
            m = {**ModelConfig.LEGACY, **m}
            d.setdefault("teacher", "")  # before the "auto" teacher: trained jointly
        if legacy:
            m = {**ModelConfig.ADDED, **m}
        unknown = set(d) - set(_TRAIN_FIELDS)
        unknown |= {f"model.{k}" for k in set(m) - set(MODEL_FIELDS)}
        if unknown:
            raise ValueError(f"unknown training config keys {sorted(unknown)}")
        return cls(**d, model=ModelConfig(**m))

    def flat(self) -> dict[str, Any]:
        """The flat form (CLI names): train fields, then the model's."""
        d = {k: v for k, v in self.to_dict().items() if k != "model"}
        d.update({flat_name(k): v for k, v in asdict(self.model).items()})
        return d


_TRAIN_FIELDS = tuple(f.name for f in fields(TrainConfig) if f.name != "model")


def flat_name(model_field: str) -> str:
    """A ModelConfig field's flat (CLI) name: ``size`` is ``model``, the rest keep theirs."""
    return _FLAT_OF.get(model_field, model_field)


def stored_config(out: Path) -> dict[str, Any]:
    try:
        return json.loads((out / CONFIG_FILE).read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"--resume: {out / CONFIG_FILE} does not exist") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{out / CONFIG_FILE} is not valid JSON: {e}") from None
