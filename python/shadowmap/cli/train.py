"""``shadowmap train``: train one TeachNet variant (or HandIK's keypoint net) into a run folder.

Two-branch variants (hard-*, soft-*) first train a single-robot teacher for
--teacher-epochs (default 12) epochs, then the student for --epochs:
`--epochs 1` still trains a 12-epoch teacher first (--teacher '' trains both
branches together, as the paper did). Needs `pip install 'shadowmap[train]'`.

Every `TrainConfig` field is an option (``--batch-size``, ``--lr``, ...); a JSON
``--config`` file gives defaults that explicit options override. Multi-GPU or
multi-node: launch the same command through ``torchrun``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path
from typing import NamedTuple

from shadowmap.learning.choices import WORST_WEIGHT  # torch-free, like --help

HELP = {
    "data": "dataset folder from `shadowmap build-dataset`, or fake:N for a synthetic smoke set; "
    "several joined by commas (A,B) train as one set, their val splits as one",
    "out": "run folder (config.json, log.csv, last.pt, best.pt)",
    "variant": "single-human, single-robot, hard-early, hard-late, soft-early, soft-late, handik",
    "model": "branch size: light (real-time CPU) or faithful (the released network)",
    "epochs": "student epochs; two-branch variants train a --teacher-epochs teacher first",
    "teacher_epochs": "epochs of the single-robot teacher that --teacher auto trains first",
    "init": "a run folder (or checkpoint) of the same variant to start from (fine-tuning), "
    "an exported .onnx, or 'bundled' (the shipped model)",
    "joint_loss": "keypose: the head's joint loss (l1 scored 0.3-1.4 points above mse on "
    "validation in the head study, docs/teachnet.md; huber: quadratic within 0.05 rad; "
    f"l1-worst: l1 plus {WORST_WEIGHT:g} x each frame's largest joint error; l1-worst-mean: "
    "that error taken of the head ensemble's mean output)",
    "head_width": "keypose: hidden units of each head MLP",
    "crop_center": "keypose: add to the estimator's keypoints the lateral term no crop shows, "
    "(xc/zc, yc/zc) * (z - zc), from the crop's centre; the model then takes the centre "
    "(N, 3 mm) as a second input (docs/teachnet.md)",
    "head_bones": "keypose: the head also reads each bone's unit direction in the palm frame "
    "(the labels depend on directions, not lengths; docs/teachnet.md)",
    "joint_grad": "keypose: scale of the head's joint-loss gradient into the estimator (0: "
    "the head reads the keypoints detached; > 0 fine-tunes the estimator through the head, "
    "beside its keypoint loss; not with --freeze keypoints)",
    "teacher": "auto: train a single-robot teacher first (two-branch variants); a run "
    "folder: use its robot branch; '': train both branches together (the paper)",
}


def choices() -> dict[str, tuple[str, ...]]:
    """The fixed sets among TrainConfig's fields (``model`` is not: tests add sizes)."""
    from shadowmap.learning.choices import ALL_VARIANTS, BOUND_MODES, JOINT_LOSSES

    return {
        "variant": ALL_VARIANTS,
        "lr_schedule": ("cosine", "step"),
        "bound": BOUND_MODES,
        "joint_loss": JOINT_LOSSES,
        "amp": ("auto", "off", "bf16", "fp16"),
    }


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train a TeachNet variant (two-branch variants: a 12-epoch teacher first)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, help="JSON file of TrainConfig fields (flat or nested)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from last.pt")
    fixed = choices()
    for f in flat_fields():
        flag = "--" + f.name.replace("_", "-")
        default = "" if f.default is dataclasses.MISSING else f"default {f.default!r}"
        text = "; ".join(t for t in (HELP.get(f.name, ""), default) if t)
        if f.type in ("bool", bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=None, help=text)
        else:
            conv = {"int": int, "float": float, "str": str}[str(f.type)]
            p.add_argument(flag, type=conv, default=None, choices=fixed.get(f.name), help=text)
    p.set_defaults(func=run)


class Option(NamedTuple):
    name: str
    type: object
    default: object


def flat_fields() -> list[Option]:
    """The options: TrainConfig's fields, its nested ModelConfig's in their place
    (``ModelConfig.size`` is ``--model``, the branch size)."""
    from shadowmap.learning.config import ModelConfig, TrainConfig, flat_name

    out: list[Option] = []
    for f in dataclasses.fields(TrainConfig):
        if f.name != "model":
            out.append(Option(f.name, f.type, f.default))
            continue
        for m in dataclasses.fields(ModelConfig):
            out.append(Option(flat_name(m.name), m.type, m.default))
    return out


def config_from_args(args: argparse.Namespace):
    from shadowmap.cli import UsageError, message, need_file
    from shadowmap.learning.config import TrainConfig

    values = {}
    if args.config is not None:
        need_file(args.config, "--config")
        try:
            values = json.loads(args.config.read_text())
        except (OSError, ValueError) as e:
            raise UsageError(f"--config {args.config}: {message(e)}") from None
        if not isinstance(values, dict):
            raise UsageError(f"--config {args.config}: expected a JSON object (TrainConfig fields)")
    for f in flat_fields():
        v = getattr(args, f.name, None)
        if v is not None:
            values[f.name] = v
    missing = [k for k in ("data", "out") if k not in values]
    if missing:
        raise UsageError(f"missing {', '.join('--' + m for m in missing)}")
    try:
        cfg = TrainConfig.from_dict(values)
        cfg.validate()
    except (TypeError, ValueError) as e:  # a --config file's values reach here unchecked
        raise UsageError(str(e)) from None
    return cfg


def run(args: argparse.Namespace) -> int:
    from shadowmap.cli import need_extra, need_writable

    need_extra("train", "torch")
    from shadowmap.learning.teacher import AUTO_TEACHER, uses_teacher
    from shadowmap.learning.train import train

    cfg = config_from_args(args)
    need_writable(cfg.out, "--out")
    if uses_teacher(cfg) and cfg.teacher == AUTO_TEACHER and os.environ.get("RANK", "0") == "0":
        print(
            f"[train] {cfg.variant}: first a single-robot teacher, {cfg.teacher_epochs} epochs "
            f"(--teacher-epochs; reused once {cfg.out}/teacher is done), then the student, "
            f"{cfg.epochs} epochs (--teacher '' trains both branches together instead)",
            flush=True,
        )
    train(cfg, resume=args.resume)  # errors: shadowmap.cli.main
    return 0
