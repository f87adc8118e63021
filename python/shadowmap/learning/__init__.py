"""TeachNet for shadowmap: models, variants, losses, training, evaluation and export.

See docs/teachnet.md. Networks read 100x100 normalised depth crops and emit
the dataset's active joints, bounded to the hand model's limits and expanded
to the canonical 24-joint vector for consumers. Train with
`shadowmap.learning.train.train(TrainConfig(...))` (the module keeps its name).
"""

from .data import FakePairs, open_split
from .evaluate import Predictions, compare, predict
from .export import export_onnx, export_run, export_torchscript
from .joints import JointSpace
from .losses import Discriminator, hard_consistency, joint_mse, limit_loss
from .models import CONFIGS, Branch, BranchConfig, branch_config
from .runs import Run, load_run
from .study import evaluate_datasets, evaluate_runs, run_study
from .train import TrainConfig, Trainer
from .variants import ALL_VARIANTS, HANDIK, VARIANTS, JointPolicy, KeypointNet, TeachNet

__all__ = [
    "ALL_VARIANTS",
    "CONFIGS",
    "HANDIK",
    "VARIANTS",
    "Branch",
    "BranchConfig",
    "Discriminator",
    "FakePairs",
    "JointPolicy",
    "JointSpace",
    "KeypointNet",
    "Predictions",
    "Run",
    "TeachNet",
    "TrainConfig",
    "Trainer",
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
