"""The losses of METRA/GISD and SAC behave as their equations say."""

import numpy as np
import torch

from gisd.agents import losses


def dual_after_steps(step_size: float, steps: int = 50, slack: float = 1e-3, reduce: str = "mean") -> float:
    """Run the dual update alone on transitions whose latent step has the given length per dimension."""
    log_lam = torch.nn.Parameter(torch.tensor(float(np.log(30.0))))
    opt = torch.optim.Adam([log_lam], lr=1e-2)
    phi_s = torch.zeros(64, 2)
    phi_next = torch.full((64, 2), step_size)
    for _ in range(steps):
        penalty = losses.constraint_penalty(phi_s, phi_next, slack, reduce)
        opt.zero_grad()
        losses.dual_loss(log_lam, penalty).backward()
        opt.step()
    return float(log_lam.detach().exp())


def test_dual_variable_rises_while_the_constraint_is_violated():
    assert dual_after_steps(step_size=2.0) > 30.0 * 1.3  # ‖Δφ‖² per dim = 4 > 1


def test_dual_variable_falls_while_the_constraint_is_slack():
    assert dual_after_steps(step_size=0.1) < 30.0 / 1.3  # penalty = slack > 0


def test_constraint_penalty_is_clamped_at_the_slack_and_mean_vs_sum():
    phi_s, phi_next = torch.zeros(3, 4), torch.tensor([[0.0] * 4, [1.0] * 4, [2.0] * 4])
    pm = losses.constraint_penalty(phi_s, phi_next, 1e-3, "mean")
    ps = losses.constraint_penalty(phi_s, phi_next, 1e-3, "sum")
    torch.testing.assert_close(pm, torch.tensor([1e-3, 0.0, -3.0]))
    torch.testing.assert_close(ps, torch.tensor([1e-3, -3.0, -15.0]))


def test_skill_reward_is_the_latent_step_along_the_skill():
    phi_s = torch.tensor([[1.0, 2.0]])
    phi_next = torch.tensor([[2.0, 4.0]])
    z = torch.tensor([[0.6, 0.8]])
    torch.testing.assert_close(losses.skill_reward(phi_s, phi_next, z), torch.tensor([0.6 + 1.6]))


def test_phi_loss_does_not_move_the_dual_variable():
    log_lam = torch.nn.Parameter(torch.tensor(1.0))
    reward = torch.ones(4, requires_grad=True)
    losses.phi_loss(reward, -torch.ones(4), log_lam.exp()).backward()
    assert log_lam.grad is None and reward.grad is not None


def test_alpha_grows_when_entropy_is_below_target():
    log_alpha = torch.nn.Parameter(torch.tensor(0.0))
    # log π = 5: entropy -5 is below the target -4, so log π + H̄ = 1 > 0
    losses.alpha_loss(log_alpha, torch.full((8,), 5.0), target_entropy=-4.0).backward()
    assert log_alpha.grad < 0  # gradient descent raises log α


def test_bellman_target_and_polyak():
    y = losses.bellman_target(torch.tensor([1.0]), torch.tensor([2.0]), torch.tensor([0.5]), torch.tensor(0.2), 0.9)
    torch.testing.assert_close(y, torch.tensor([1.0 + 0.9 * (2.0 - 0.1)]))
    a, b = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    before = a.weight.detach().clone()
    losses.polyak_update(a, b, 0.25)
    torch.testing.assert_close(a.weight, 0.75 * before + 0.25 * b.weight)
