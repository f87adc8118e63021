"""Run directories: building a variant's model, saving and safely loading checkpoints.

A checkpoint holds only state dicts, numbers, strings and lists, so it loads
with `torch.load(weights_only=True)` (no unpickling of arbitrary objects). It
records what is needed to rebuild the model without the dataset: the config,
the joint space and the branch architecture.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from .config import CONFIG_FILE, ModelConfig, TrainConfig
from .family import Family
from .joints import JointSpace
from .keypose import Keypose
from .models import BranchConfig, branch_config
from .variants import HANDIK, KEYPOSE, KeypointNet, TeachNet, get_variant

LOG_FILE, LAST, BEST = "log.csv", "last.pt", "best.pt"
DONE_FILE = "done.json"  # written when training ended normally (epochs, patience or budget)
TEACHER_DIR = "teacher"  # the run's own "auto" teacher, a run folder inside it


def run_started(out: Path) -> bool:
    """A run (or its "auto" teacher) has a checkpoint to resume from."""
    return (out / LAST).is_file() or (out / TEACHER_DIR / LAST).is_file()


def build_model(
    variant: str,
    mc: ModelConfig,
    space: JointSpace,
    branch: BranchConfig | None = None,
    frozen_teacher: bool = False,
) -> Family:
    """The family's model for ``variant``; ``branch`` overrides ``mc.size`` (a checkpoint
    records its own architecture); ``frozen_teacher``: a pretrained teacher will fill the
    robot branch."""
    cfg = branch if branch is not None else branch_config(mc.size)
    if variant == HANDIK:
        return KeypointNet(cfg, scale_mm=mc.keypoint_scale_mm)
    if variant == KEYPOSE:
        return Keypose(
            space,
            upright=mc.upright,
            context=mc.head_context,
            members=mc.head_members,
            head_width=mc.head_width,
            joint_loss=mc.joint_loss,
            center=mc.crop_center,
            bones=mc.head_bones,
            joint_grad=mc.joint_grad,
        )
    return TeachNet(get_variant(variant), cfg, space, mc, frozen_teacher=frozen_teacher)


def run_config(config: dict[str, Any]) -> TrainConfig:
    """A stored run's config (nested, or the flat form of runs before `ModelConfig`)."""
    return TrainConfig.from_dict({"data": "", "out": "", **config}, legacy=True)


def save_atomic(obj: dict[str, Any], path: Path) -> None:
    """Write then rename, so a kill never leaves a half-written checkpoint."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # a foreign or corrupted file: say which
        # torch's text is mostly advice (unsafe, for weights_only); keep the reason
        lines = str(e).split("WeightsUnpickler error:")[-1].strip().splitlines()
        reason = lines[0].split(". ")[0] if lines else type(e).__name__
        raise ValueError(f"{path} is not a loadable shadowmap checkpoint ({reason})") from e


@dataclass
class Run:
    path: Path
    config: dict[str, Any]
    space: JointSpace
    model: Family
    epoch: int
    metrics: dict[str, float]

    @property
    def variant(self) -> str:
        return self.config["variant"]

    @property
    def name(self) -> str:
        return self.config.get("name") or self.path.name


def checkpoint_file(path: str | Path, which: str = BEST) -> Path:
    """The checkpoint a run path names: a .pt file itself, or a run folder's ``which``
    checkpoint, else its last."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no training run at {path}")
    if path.is_file():
        return path
    ckpt_path = path / which if (path / which).is_file() else path / LAST
    if not ckpt_path.is_file():
        raise FileNotFoundError(f"{path} is not a training run (no {which} or {LAST})")
    return ckpt_path


def load_run_checkpoint(ckpt_path: Path) -> dict[str, Any]:
    """A checkpoint with what rebuilding its model needs (config, joint space, branch)."""
    ck = load_checkpoint(ckpt_path)
    for key in ("config", "joint_space", "branch", "model"):
        if key not in ck:
            raise ValueError(f"{ckpt_path} lacks {key!r}: not a shadowmap training checkpoint")
    return ck


def load_run(path: str | Path, which: str = BEST) -> Run:
    """A trained run (its best checkpoint, else its last) as an eval-mode model on the CPU."""
    ckpt_path = checkpoint_file(path, which)
    path = ckpt_path.parent
    ck = load_run_checkpoint(ckpt_path)
    space = JointSpace.from_dict(ck["joint_space"])
    cfg = BranchConfig(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in ck["branch"].items()}
    )
    rc = run_config(ck["config"])
    model = build_model(rc.variant, rc.model, space, cfg, frozen_teacher=bool(rc.teacher))
    try:
        model.load_state_dict(ck["model"])
    except RuntimeError as e:  # torch lists every key; its first line says enough
        first = str(e).splitlines()[0]
        raise ValueError(f"{ckpt_path}: weights do not fit its own config ({first})") from e
    model.eval()
    return Run(
        path, ck["config"], space, model, int(ck.get("epoch", -1)), dict(ck.get("metrics", {}))
    )


def init_weights(
    model: Family, path: str | Path, variant: str, space: JointSpace, estimator_only: bool = False
) -> None:
    """Start ``model`` from the weights of the run at ``path`` (`--init`): the same
    variant, architecture and joint space, or a message naming what differs. ``path``
    may also be an exported model (``.onnx`` or export folder; ``bundled``: the
    shipped default model). ``estimator_only`` (keypose, `--freeze keypoints`): when
    the heads differ (a plain head's model into a context head), take the estimator
    and leave the new head as initialised."""
    try:
        _init_weights(model, path, variant, space)
    except ValueError:
        if not (estimator_only and isinstance(model, Keypose)):
            raise
        head = model.head
        upright = model.keypoints.upright is not None
        own = (head.context, head.members, head.hidden, head.bones, model.human.takes_center)
        stored = stored_model(path)
        members = {1, head.members, stored.get("head_members", 1)}
        widths = {head.hidden, stored.get("head_width", 512)}
        bones = {head.bones, bool(stored.get("head_bones", False))}
        centers = {own[4], bool(stored.get("crop_center", False))}
        heads = {
            (c, m, w, b, z)
            for c in (True, False)
            for m in members
            for w in widths
            for b in bones
            for z in centers
        } - {own}
        for context, members, width, bone, center in sorted(heads):
            other = Keypose(
                space,
                upright=upright,
                context=context,
                members=members,
                head_width=width,
                center=center,
                bones=bone,
            )
            try:
                _init_weights(other, path, variant, space)
            except ValueError:
                continue
            model.keypoints.load_state_dict(other.keypoints.state_dict())
            if (context, members, width, bone) == own[:4]:  # the same head, other centre
                model.head.load_state_dict(other.head.state_dict())
                print(f"[train] --init {path}: its estimator and head (it reads other inputs)")
                return
            if (context, members, width) == own[:3] and head.bones and not bone:
                model.head.load_without_bones(other.head)
                print(f"[train] --init {path}: its estimator and head, bone inputs at weight 0")
                return
            print(f"[train] --init {path}: its estimator; a new head (its head differs)")
            return
        raise


def stored_model(path: str | Path) -> dict[str, Any]:
    """The ModelConfig fields recorded with the model at ``path`` (exports since
    2026-12-22 carry them; {} when unknown)."""
    from shadowmap.spec import BUNDLED_MODEL

    from .exported import onnx_metadata, onnx_path_of

    try:
        onnx_file = BUNDLED_MODEL if str(path) == "bundled" else onnx_path_of(path)
        if onnx_file is not None:
            return dict(onnx_metadata(onnx_file).get("model", {}))
        return dict(load_run(path).config.get("model", {}))
    except (OSError, ValueError):
        return {}


def _init_weights(model: Family, path: str | Path, variant: str, space: JointSpace) -> None:
    from shadowmap.spec import BUNDLED_MODEL

    from .exported import onnx_metadata, onnx_path_of

    onnx_file = BUNDLED_MODEL if str(path) == "bundled" else onnx_path_of(path)
    if onnx_file is not None:
        meta = onnx_metadata(onnx_file)
        if meta.get("variant") != variant:
            raise ValueError(f"--init {path}: a {meta.get('variant')} model, not {variant}")
        if "joint_space" not in meta or JointSpace.from_dict(meta["joint_space"]) != space:
            raise ValueError(f"--init {path}: its joint space differs from this dataset's")
        stored = meta.get("model", {})
        members, width = stored.get("head_members", 1), stored.get("head_width", 512)
        if isinstance(model, Keypose) and members != model.head.members:
            raise ValueError(
                f"--init {path}: its joint head has {members} member(s), this model's "
                f"{model.head.members}: train with --head-members {members} to fine-tune it "
                "(or --freeze keypoints for a new head on its estimator)"
            )
        if isinstance(model, Keypose) and width != model.head.hidden:
            raise ValueError(
                f"--init {path}: its joint head is {width} wide, this model's "
                f"{model.head.hidden}: train with --head-width {width} to fine-tune it "
                "(or --freeze keypoints for a new head on its estimator)"
            )
        from .onnx_weights import load_onnx_weights

        try:
            load_onnx_weights(model, onnx_file)
        except ValueError as e:
            raise ValueError(f"--init {path}: {e}") from None
        return
    run = load_run(path)
    if run.variant != variant:
        raise ValueError(f"--init {path}: a {run.variant} run, not {variant}")
    if run.space != space:
        raise ValueError(f"--init {path}: its joint space differs from this dataset's")
    try:
        model.load_state_dict(run.model.state_dict())
    except RuntimeError as e:
        first = str(e).splitlines()[0]
        raise ValueError(f"--init {path}: a different architecture ({first})") from None


def write_config(out: Path, config: dict[str, Any]) -> None:
    (out / CONFIG_FILE).write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")


# -- the per-epoch CSV log ------------------------------------------------------------
def append_log(path: Path, row: dict[str, Any]) -> None:
    rows = read_log(path)
    rows.append({k: f"{v:.6g}" if isinstance(v, float) else v for k, v in row.items()})
    keys = list(dict.fromkeys(k for r in rows for k in r))
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def read_log(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def truncate_log(path: Path, last_epoch: int) -> None:
    """Drop rows a killed run logged after its last checkpoint."""
    rows = [r for r in read_log(path) if int(r["epoch"]) <= last_epoch]
    path.unlink(missing_ok=True)
    for r in rows:
        append_log(path, r)


def format_row(row: dict[str, Any]) -> str:
    return "  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items())
