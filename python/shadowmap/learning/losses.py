"""TeachNet's losses, all vectorised over the batch and the joints."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def joint_mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared joint-angle error over batch and joints (rad^2)."""
    if pred.shape != target.shape:
        raise ValueError(
            f"joint_mse: prediction {tuple(pred.shape)} vs target {tuple(target.shape)}"
        )
    return F.mse_loss(pred.float(), target.float())


def hard_consistency(z_student: torch.Tensor, z_teacher: torch.Tensor) -> torch.Tensor:
    """MSE between embeddings; the teacher side is detached so only the student moves."""
    return F.mse_loss(z_student.float(), z_teacher.detach().float())


def limit_loss(q: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """Physical loss: mean squared excursion outside [lower, upper] (zero inside)."""
    below = torch.relu(lower - q)
    above = torch.relu(q - upper)
    return (below.square() + above.square()).sum(-1).mean()


class Discriminator(nn.Module):
    """Soft consistency critic: tells teacher embeddings (1) from student ones (0)."""

    def __init__(self, dim: int, hidden: tuple[int, ...] = (64, 64)) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for a, b in zip((dim, *hidden[:-1]), hidden, strict=True):
            layers += [nn.Linear(a, b), nn.LeakyReLU(0.2, inplace=True)]
        layers.append(nn.Linear(hidden[-1], 1))
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z.float()).squeeze(-1)


def soft_generator_loss(disc: nn.Module, z_student: torch.Tensor) -> torch.Tensor:
    """The student's adversarial term: make the critic call its embeddings teacher-like."""
    logits = disc(z_student)
    return F.binary_cross_entropy_with_logits(logits, torch.ones_like(logits))


def soft_critic_loss(
    disc: nn.Module, z_student: torch.Tensor, z_teacher: torch.Tensor
) -> torch.Tensor:
    """The critic's loss on detached embeddings (one forward over both halves)."""
    z = torch.cat([z_teacher.detach(), z_student.detach()])
    labels = torch.cat([torch.ones(len(z_teacher)), torch.zeros(len(z_student))]).to(z.device)
    return F.binary_cross_entropy_with_logits(disc(z), labels)
