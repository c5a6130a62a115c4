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
from gisd.nn.linear import EquivariantLinear
from gisd.nn.members import scale_parameters
from gisd.nn.mlp import Hidden, equivariant_trunk

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def _clipped_log_det(u: torch.Tensor) -> torch.Tensor:
    a = torch.tanh(u.float())
    return torch.log((1.0 - a * a).clamp(0.0, 1.0) + 1e-6).to(u.dtype)


def _exact_log_det(u: torch.Tensor) -> torch.Tensor:
    return 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))


_LOG_DETS = {"metra": _clipped_log_det, "exact": _exact_log_det}
TANH_CORRECTIONS = tuple(_LOG_DETS)
"""How log|det ∂tanh(u)/∂u| = Σ log(1 − tanh(u)²) enters log π(a): `metra`, log(clip(1 − a², 0, 1) + 1e-6) on
a = tanh(u) in float32 (garage's tanh_normal.py, METRA's code), which caps each dimension's correction at
log 1e-6 ≈ −13.8 where the action saturates; or `exact`, 2 (log 2 − u − softplus(−2u)), which agrees with it
below |u| ≈ 5 and keeps growing beyond. Both are even in u, so both commute with signed permutations."""


def tanh_log_det(u: torch.Tensor, correction: str = "metra") -> torch.Tensor:
    """log(1 − tanh(u)²) per coordinate, as `correction` (one of `TANH_CORRECTIONS`) computes it."""
    if correction not in _LOG_DETS:
        raise ValueError(f"unknown tanh correction {correction!r}; valid: {', '.join(TANH_CORRECTIONS)}")
    return _LOG_DETS[correction](u)


def _tanh_gaussian_log_prob_of_u(
    u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor, correction: str = "metra"
) -> torch.Tensor:
    # log N(u; μ, σ²) − log|det ∂tanh(u)/∂u|
    gaussian = -0.5 * ((u - mean) * torch.exp(-log_std)) ** 2 - log_std - _LOG_SQRT_2PI
    return (gaussian - tanh_log_det(u, correction)).sum(-1)


def tanh_gaussian_sample(
    mean: torch.Tensor,
    log_std: torch.Tensor,
    deterministic: bool = False,
    noise: torch.Tensor | None = None,
    correction: str = "metra",
) -> tuple[torch.Tensor, torch.Tensor]:
    """(a, log π(a)) for a = tanh(u), u = μ + σ ε (reparameterised), or u = μ when deterministic.

    log π(a) = Σ_i [log N(u_i; μ_i, σ_i²) − log(1 − tanh(u_i)²)], summed over the last axis, the second term
    as `correction` computes it (`TANH_CORRECTIONS`). ε ~ N(0, I) is drawn from torch's global generator unless
    given as `noise`.
    """
    if noise is None and not deterministic:
        noise = torch.randn_like(mean)
    u = mean if deterministic else mean + torch.exp(log_std) * noise
    return torch.tanh(u), _tanh_gaussian_log_prob_of_u(u, mean, log_std, correction)


def tanh_gaussian_log_prob(
    mean: torch.Tensor, log_std: torch.Tensor, action: torch.Tensor, eps: float = 1e-6, correction: str = "metra"
) -> torch.Tensor:
    """log π(a) of a given action in (-1, 1) (u = atanh a, clipped `eps` inside the bounds)."""
    u = torch.atanh(action.clamp(-1 + eps, 1 - eps))
    return _tanh_gaussian_log_prob_of_u(u, mean, log_std, correction)


LOG_STD_BOUNDS = (math.log(1e-6), 2.0)
"""METRA's hard bounds on log σ: σ ∈ [1e-6, e²] (garage's min_std and max_std)."""
SQUASHED_LOG_STD_BOUNDS = (-5.0, 2.0)
LOG_STDS = ("clamp", "squash")
"""How a raw log-std output becomes log σ: `clamp` to `LOG_STD_BOUNDS` (METRA's), or `squash` smoothly into
`SQUASHED_LOG_STD_BOUNDS` by lo + (hi − lo)(tanh(·) + 1)/2. Both are pointwise, so they commute with |ρ_A|."""


def bound_log_std(raw: torch.Tensor, mode: str = "clamp") -> torch.Tensor:
    if mode == "clamp":
        return raw.clamp(*LOG_STD_BOUNDS)
    lo, hi = SQUASHED_LOG_STD_BOUNDS
    return lo + 0.5 * (hi - lo) * (torch.tanh(raw) + 1)


class EquivariantGaussianPolicy(nn.Module):
    """forward(x) -> (μ, log σ) with μ(ρ_in(g)x) = ρ_A(g) μ(x) and log σ(ρ_in(g)x) = |ρ_A|(g) log σ(x).

    METRA's two-headed policy made equivariant: a shared equivariant trunk, a mean head into ρ_A and a
    log-std head into |ρ_A|, whose bias starts at 0 (σ ≈ 1, as METRA's init_std = 1), bounded by `log_std`.

    :param rep_in: the input representation (state, or state ⊕ skill).
    :param action_rep: ρ_A; must be a signed permutation (see the ValueError for why).
    :param hidden: hidden widths (multiples of |G|).
    :param activation: the trunk's pointwise activation (METRA's policy: tanh).
    :param init, out_init: the trunk's and the heads' initialisation (`gisd.nn.commutant.INITS`).
    :param log_std: one of `LOG_STDS`.
    :param head_scale: both heads start at this multiple of their init (METRA's: 0.1).
    :param members: E independent policies in one (`gisd.nn.members`).
    """

    def __init__(
        self,
        rep_in: Representation,
        action_rep: Representation,
        hidden: Hidden = (1024, 1024),
        activation=nn.Tanh,
        init: str = "xavier_uniform",
        out_init: str = "xavier_normal",
        log_std: str = "clamp",
        head_scale: float = 1.0,
        members: int = 1,
    ):
        super().__init__()
        if not action_rep.is_signed_permutation:
            raise ValueError(
                f"EquivariantGaussianPolicy needs an action representation that acts by signed permutations; "
                f"{action_rep.name} mixes coordinates (e.g. a rotation by other than a multiple of 90°). A diagonal "
                f"Gaussian is then equivariant only with one shared std per rotating block, and elementwise tanh "
                f"does not commute with the rotation (squash by the block's norm instead)"
            )
        if log_std not in LOG_STDS:
            raise ValueError(f"unknown log_std {log_std!r}; valid: {', '.join(LOG_STDS)}")
        self.rep_in, self.action_rep = rep_in, action_rep
        self.action_dim = action_rep.size
        self.log_std_mode = log_std
        layers, last = equivariant_trunk(rep_in, hidden, activation, init, members)
        self.trunk = nn.Sequential(*layers)
        self.mean_head = EquivariantLinear(last, action_rep, full_precision=True, init=out_init, members=members)
        self.log_std_head = EquivariantLinear(
            last, action_rep.abs(), full_precision=True, init=out_init, members=members
        )
        for head in (self.mean_head, self.log_std_head):
            scale_parameters(head, head_scale)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(x)
        return self.mean_head(h), bound_log_std(self.log_std_head(h), self.log_std_mode)

    def sample(self, x: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """(a, log π(a | x)); deterministic gives a = tanh(μ), the evaluation action."""
        return tanh_gaussian_sample(*self(x), deterministic=deterministic)
