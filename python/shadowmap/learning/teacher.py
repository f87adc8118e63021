"""A pretrained, frozen teacher for the two-branch variants (`--teacher RUN`).

The paper trains teacher and student together. The hard losses already stop
the teacher's gradient, so training the teacher first (a `single-robot` run,
a few minutes) and freezing it changes what the student is pulled towards
only in that the target is good from the first step, and it makes each
step cheaper: the robot branch runs forward only. The student starts from
the teacher's head (the shared layers); `teacher_init` starts it from the
whole teacher branch (the same architecture on the same kind of depth
crop).
"""

from __future__ import annotations

from pathlib import Path

from .config import TrainConfig
from .joints import JointSpace
from .runs import TEACHER_DIR, load_run
from .variants import VARIANTS, TeachNet, get_variant

AUTO_TEACHER = "auto"  # `teacher` value: train one first, into the run's TEACHER_DIR


def uses_teacher(cfg: TrainConfig) -> bool:
    """A frozen teacher is used by two-branch variants whenever `teacher` is set."""
    if not cfg.teacher or cfg.variant not in VARIANTS:  # HandIK, Keypose: no robot branch
        return False
    if get_variant(cfg.variant).two_branch:
        return True
    if cfg.teacher != AUTO_TEACHER:
        raise ValueError(f"--teacher needs a two-branch variant, not {cfg.variant}")
    return False  # "auto" is the default: single-branch variants have nothing to teach


def teacher_path(cfg: TrainConfig) -> Path:
    return Path(cfg.out) / TEACHER_DIR if cfg.teacher == AUTO_TEACHER else Path(cfg.teacher)


def attach_teacher(model: TeachNet, path: str | Path, space: JointSpace, whole: bool) -> None:
    """Loads the robot branch of the run at `path` into `model` and freezes it."""
    run = load_run(path)
    teacher = run.model
    if not isinstance(teacher, TeachNet) or teacher.robot is None:
        raise ValueError(f"--teacher {path}: a {run.variant} run has no robot branch to teach with")
    if not model.variant.two_branch:
        raise ValueError(f"--teacher needs a two-branch variant, not {model.variant.name}")
    if run.space != space:
        raise ValueError(f"--teacher {path}: its joint space differs from this dataset's")
    try:
        model.robot.load_state_dict(teacher.robot.state_dict())
    except RuntimeError as e:
        raise ValueError(f"--teacher {path}: a different model size ({e})") from None
    src = teacher.robot
    if whole:
        model.human.load_state_dict(src.state_dict(), strict=False)
    else:
        for name in model.variant.shared_layers:
            getattr(model.human, name).load_state_dict(getattr(src, name).state_dict())
    model.freeze_robot()
