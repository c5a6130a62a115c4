"""An equivariant tanh-Gaussian policy: π(g·a | g·s) = π(a | s).

With a = tanh(u), u ~ N(μ(s), diag σ(s)²) and a signed-permutation action representation ρ_A:
μ(g·s) = ρ_A(g) μ(s) and log σ(g·s) = |ρ_A|(g) log σ(s) (the std permutes with the action but
never changes sign). Then u' = ρ_A(g) u has the density of u, and the tanh correction
Σ log(1 - tanh(u)²) is even in each coordinate and summed over all of them, hence invariant.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from gisd.groups import Representation
from gisd.nn.mlp import EquivariantMLP, Hidden

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def _tanh_gaussian_log_prob_of_u(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    # log N(u; μ, σ²) - log|det ∂tanh(u)/∂u|, with log(1 - tanh(u)²) = 2 (log 2 - u - softplus(-2u)) for stability
    gaussian = -0.5 * ((u - mean) * torch.exp(-log_std)) ** 2 - log_std - _LOG_SQRT_2PI
    log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return (gaussian - log_det).sum(-1)


def tanh_gaussian_sample(mean: torch.Tensor, log_std: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """(a, log π(a)) for a = tanh(u), u = μ + σ ε (reparameterised), or u = μ when deterministic.

    log π(a) = Σ_i [log N(u_i; μ_i, σ_i²) - log(1 - tanh(u_i)²)], summed over the last axis.
    """
    u = mean if deterministic else mean + torch.exp(log_std) * torch.randn_like(mean)
    return torch.tanh(u), _tanh_gaussian_log_prob_of_u(u, mean, log_std)


def tanh_gaussian_log_prob(mean: torch.Tensor, log_std: torch.Tensor, action: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """log π(a) of a given action in (-1, 1) (u = atanh a, clipped `eps` inside the bounds)."""
    u = torch.atanh(action.clamp(-1 + eps, 1 - eps))
    return _tanh_gaussian_log_prob_of_u(u, mean, log_std)


class EquivariantGaussianPolicy(nn.Module):
    """forward(x) -> (μ, log σ) with μ(ρ_in(g)x) = ρ_A(g) μ(x) and log σ(ρ_in(g)x) = |ρ_A|(g) log σ(x).

    One EquivariantMLP outputs ρ_A ⊕ |ρ_A|; log σ is squashed smoothly into `log_std_bounds`
    (lo + (hi - lo)(tanh(·) + 1)/2, a pointwise map, so it commutes with the permutation |ρ_A|).

    :param rep_in: the input representation (state, or state ⊕ skill).
    :param action_rep: ρ_A; must be a signed permutation (see the ValueError for why).
    :param hidden: hidden widths (multiples of |G|).
    :param log_std_bounds: (lo, hi) for log σ.
    """

    def __init__(
        self,
        rep_in: Representation,
        action_rep: Representation,
        hidden: Hidden = (1024, 1024),
        activation=nn.ReLU,
        log_std_bounds: tuple[float, float] = (-5.0, 2.0),
    ):
        super().__init__()
        if not action_rep.is_signed_permutation:
            raise ValueError(
                f"EquivariantGaussianPolicy needs an action representation that acts by signed permutations; "
                f"{action_rep.name} mixes coordinates (e.g. a rotation by other than a multiple of 90°). A diagonal "
                f"Gaussian is then equivariant only with one shared std per rotating block, and elementwise tanh "
                f"does not commute with the rotation (squash by the block's norm instead)"
            )
        self.rep_in, self.action_rep = rep_in, action_rep
        self.action_dim = action_rep.size
        self.log_std_lo, self.log_std_hi = log_std_bounds
        self.net = EquivariantMLP(rep_in, action_rep + action_rep.abs(), hidden, activation)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw = self.net(x).split(self.action_dim, dim=-1)
        log_std = self.log_std_lo + 0.5 * (self.log_std_hi - self.log_std_lo) * (torch.tanh(raw) + 1)
        return mean, log_std

    def sample(self, x: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """(a, log π(a | x)); deterministic gives a = tanh(μ), the evaluation action."""
        return tanh_gaussian_sample(*self(x), deterministic=deterministic)
