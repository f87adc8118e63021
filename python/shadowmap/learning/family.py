"""`Family`: what the generic `Trainer`, evaluation and export ask of a model.

A model family (TeachNet's two branches, HandIK's keypoint net, Keypose)
says which batch keys it reads, runs itself on a batch, computes its own
weighted loss terms, and predicts; the trainer knows none of their names.
A new family subclasses this and is listed in `runs.build_model`.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch
from torch import nn

from .metrics import joint_errors, summary

Batch = Mapping[str, torch.Tensor]
#: (N, 21, 3) mm keypoints -> (N, 24) joints: how keypoint families reach the robot
RetargetFn = Callable[[np.ndarray], np.ndarray]


class Family(nn.Module, abc.ABC):
    """A trainable model. Subclasses set `input_keys` and implement `loss` and `predict`."""

    #: the batch keys the family reads (the loader moves only these to the device)
    input_keys: tuple[str, ...] = ("human", "joints")

    def run(self, net: nn.Module, b: Batch) -> Any:
        """The training forward pass through ``net``: this model or its DDP wrapper."""
        return net(b["human"])

    @abc.abstractmethod
    def loss(self, out: Any, b: Batch, critic: nn.Module | None = None) -> dict[str, torch.Tensor]:
        """Weighted loss terms (their sum is minimised; each is logged by name)."""

    @abc.abstractmethod
    def predict(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """Validation: (prediction, truth) for one batch, compared by `val_metrics`."""

    def val_metrics(self, pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
        """Validation numbers; ``score`` (lower is better) picks the best checkpoint."""
        m = {
            f"val_{k}": v
            for k, v in summary(joint_errors(pred, true, range(pred.shape[1]))).items()
        }
        m["score"] = m["val_mean_abs_err"]
        return m

    def joints(self, b: Batch, retarget: RetargetFn | None = None) -> np.ndarray:
        """Evaluation: (N, 24) canonical joints for a batch."""
        policy = self.policy("human")
        if getattr(policy, "takes_center", False):
            return policy(b["human"], b["human_center"]).numpy()
        return policy(b["human"]).numpy()

    def freeze(self, part: str) -> None:
        """Keep ``part``'s weights fixed while the rest trains (`train --freeze`)."""
        raise ValueError(f"{type(self).__name__} has no part {part!r} to freeze")

    def policy(self, side: str = "human") -> nn.Module:
        """The deployable crop -> (N, 24) joints module (what export writes)."""
        raise ValueError(f"{type(self).__name__} has no deployable crop -> joints policy")

    # -- an optional adversarial critic, trained by its own optimiser ---------------------
    def make_critic(self) -> nn.Module | None:
        return None

    def critic_loss(self, critic: nn.Module) -> torch.Tensor:
        """The critic's loss on the last batch (only for a family whose `make_critic` made one)."""
        raise TypeError(f"{type(self).__name__} makes no critic, so it has no critic loss")
