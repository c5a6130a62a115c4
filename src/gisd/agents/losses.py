"""The losses of METRA / GISD and of SAC, as plain functions of tensors (testable one by one).

Expectations are means over the last axis, the batch: a batch (B,) gives a scalar, a seed-batched one (S, B)
one loss per seed, with λ and α of shape (S, 1)."""

from __future__ import annotations

import torch


def skill_reward(phi_s: torch.Tensor, phi_next: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    # r(s, z, s') = (φ(s') − φ(s))ᵀ z
    return ((phi_next - phi_s) * z).sum(-1)


CONSTRAINTS = ("mean", "sum")
"""How ‖φ(s′) − φ(s)‖² is reduced over the latent dims: a mean (METRA's code) or a sum (the papers)."""


def constraint_penalty(phi_s: torch.Tensor, phi_next: torch.Tensor, slack: float, reduce: str = "mean") -> torch.Tensor:
    # min(ε, 1 − ‖φ(s') − φ(s)‖²), the squared norm as a mean over latent dims (METRA's code) or a sum (the papers)
    sq = (phi_next - phi_s) ** 2
    dist = sq.mean(-1) if reduce == "mean" else sq.sum(-1)
    return torch.clamp(1.0 - dist, max=slack)


def phi_loss(reward: torch.Tensor, penalty: torch.Tensor, dual_lam: torch.Tensor) -> torch.Tensor:
    # J_φ = E[r + λ · min(ε, 1 − ‖Δφ‖²)], maximised with λ held fixed
    return -(reward + dual_lam.detach() * penalty).mean(-1)


def dual_loss(log_dual_lam: torch.Tensor, penalty: torch.Tensor) -> torch.Tensor:
    # J_λ = log λ · E[min(ε, 1 − ‖Δφ‖²)], minimised: λ grows while the constraint is violated (penalty < 0)
    return log_dual_lam * penalty.detach().mean(-1)


def bellman_target(
    reward: torch.Tensor,
    next_q: torch.Tensor,
    next_log_prob: torch.Tensor,
    alpha: torch.Tensor,
    discount: float,
    done: torch.Tensor | None = None,
) -> torch.Tensor:
    # y = r + γ (1 − d) (min_i Q̄_i(s', a') − α log π(a' | s')),  a' ~ π(· | s'); d = 1 on a path's stored last step
    not_done = 1.0 if done is None else 1.0 - done
    return reward + discount * not_done * (next_q - alpha.detach() * next_log_prob)


def actor_loss(q: torch.Tensor, log_prob: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    # J_π = E[α log π(a | s) − min_i Q_i(s, a)],  a ~ π(· | s)
    return (alpha.detach() * log_prob - q).mean(-1)


def alpha_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    # J_α = −E[log α · (log π(a | s) + H̄)]: α grows while the entropy is below its target H̄
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean(-1)


@torch.no_grad()
def polyak_update(target: torch.nn.Module, source: torch.nn.Module, tau: float) -> None:
    # θ̄ ← (1 − τ) θ̄ + τ θ
    for t, s in zip(target.parameters(), source.parameters()):
        t.lerp_(s, tau)
