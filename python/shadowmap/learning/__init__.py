"""TeachNet for shadowmap: models, variants, losses, training, evaluation and export.

See docs/teachnet.md. Networks read 100x100 normalised depth crops and emit
the dataset's active joints, bounded to the hand model's limits and expanded
to the canonical 24-joint vector for consumers. Train with
`shadowmap.learning.train.train(TrainConfig(...))` (the module keeps its name).
"""

import importlib
from typing import TYPE_CHECKING

# Public name -> submodule. Loaded on first use (PEP 562): most submodules import
# torch, and ``shadowmap.learning.config`` / ``.choices`` (what the CLI reads) do not.
_LAZY = {
    "average_runs": "average",
    "Family": "family",
    "ModelConfig": "config",
    "open_split": "data",
    "Predictions": "evaluate",
    "compare": "evaluate",
    "predict": "evaluate",
    "export_onnx": "export",
    "export_run": "export",
    "export_torchscript": "export",
    "JointSpace": "joints",
    "Discriminator": "losses",
    "hard_consistency": "losses",
    "joint_mse": "losses",
    "limit_loss": "losses",
    "CONFIGS": "models",
    "Branch": "models",
    "BranchConfig": "models",
    "branch_config": "models",
    "Run": "runs",
    "load_run": "runs",
    "evaluate_datasets": "study",
    "evaluate_runs": "study",
    "run_study": "study",
    "TrainConfig": "config",
    "Trainer": "train",
    "ALL_VARIANTS": "choices",
    "HANDIK": "choices",
    "VARIANTS": "choices",
    "JointPolicy": "variants",
    "KeypointNet": "variants",
    "TeachNet": "variants",
}

if TYPE_CHECKING:
    from .average import average_runs
    from .choices import ALL_VARIANTS, HANDIK, VARIANTS
    from .config import ModelConfig, TrainConfig
    from .data import open_split
    from .evaluate import Predictions, compare, predict
    from .export import export_onnx, export_run, export_torchscript
    from .family import Family
    from .joints import JointSpace
    from .losses import Discriminator, hard_consistency, joint_mse, limit_loss
    from .models import CONFIGS, Branch, BranchConfig, branch_config
    from .runs import Run, load_run
    from .study import evaluate_datasets, evaluate_runs, run_study
    from .train import Trainer
    from .variants import JointPolicy, KeypointNet, TeachNet


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "ALL_VARIANTS",
    "CONFIGS",
    "HANDIK",
    "VARIANTS",
    "Branch",
    "BranchConfig",
    "Discriminator",
    "Family",
    "JointPolicy",
    "JointSpace",
    "KeypointNet",
    "ModelConfig",
    "Predictions",
    "Run",
    "TeachNet",
    "TrainConfig",
    "Trainer",
    "average_runs",
    "branch_config",
    "compare",
    "evaluate_datasets",
    "evaluate_runs",
    "export_onnx",
    "export_run",
    "export_torchscript",
    "hard_consistency",
    "joint_mse",
    "limit_loss",
    "load_run",
    "open_split",
    "predict",
    "run_study",
]
