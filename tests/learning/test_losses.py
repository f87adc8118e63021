"""The losses: values, gradients (who learns from what), vectorisation."""

from __future__ import annotations

import pytest
import torch

from shadowmap.learning import losses


def test_joint_mse_value_and_shape_check():
    p, t = torch.tensor([[0.0, 1.0], [2.0, 0.0]]), torch.zeros(2, 2)
    assert losses.joint_mse(p, t).item() == pytest.approx(5 / 4)
    with pytest.raises(ValueError, match="prediction"):
        losses.joint_mse(p, torch.zeros(2, 3))


def test_hard_consistency_moves_only_the_student():
    zs = torch.randn(4, 8, requires_grad=True)
    zt = torch.randn(4, 8, requires_grad=True)
    losses.hard_consistency(zs, zt).backward()
    assert zs.grad is not None and zs.grad.abs().sum() > 0
    assert zt.grad is None


def test_limit_loss_is_zero_inside_and_matches_a_loop_outside():
    lo, hi = torch.tensor([0.0, -1.0, 0.0]), torch.tensor([1.0, 1.0, 2.0])
    inside = torch.tensor([[0.5, 0.0, 1.0], [0.0, 1.0, 2.0]])
    assert losses.limit_loss(inside, lo, hi).item() == 0.0
    q = torch.randn(16, 3) * 3
    expected = 0.0
    for row in q.tolist():
        for v, a, b in zip(row, lo.tolist(), hi.tolist(), strict=True):
            expected += (a - v) ** 2 if v < a else (v - b) ** 2 if v > b else 0.0
    assert losses.limit_loss(q, lo, hi).item() == pytest.approx(expected / 16, rel=1e-5)


def test_soft_losses_train_the_right_parties():
    disc = losses.Discriminator(8)
    zs = torch.randn(6, 8, requires_grad=True)
    zt = torch.randn(6, 8, requires_grad=True)
    losses.soft_critic_loss(disc, zs, zt).backward()
    assert zs.grad is None and zt.grad is None  # the critic sees detached embeddings
    assert all(p.grad is not None for p in disc.parameters())
    disc.zero_grad()
    losses.soft_generator_loss(disc, zs).backward()
    assert zs.grad is not None and zs.grad.abs().sum() > 0


def test_critic_learns_to_separate_distinct_embeddings():
    torch.manual_seed(0)
    disc = losses.Discriminator(4)
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    zs, zt = torch.randn(64, 4) - 2, torch.randn(64, 4) + 2
    first = losses.soft_critic_loss(disc, zs, zt).item()
    for _ in range(100):
        opt.zero_grad()
        loss = losses.soft_critic_loss(disc, zs, zt)
        loss.backward()
        opt.step()
    assert loss.item() < 0.2 * first
