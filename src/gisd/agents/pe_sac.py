"""Partially equivariant SAC (PE-SAC). Symmetry can break locally (contacts, joint limits, a wall that is
not symmetric). A gate λ(s, z, a) ∈ [0, 1], read as the probability that symmetry is broken there, mixes
an invariant critic and an unconstrained one pointwise, and the actor follows the same gate:
    Q = (1 - λ) Q_inv + λ Q_free,      μ(s, z) = (1 - λ_π) μ_eq + λ_π μ_free,  λ_π(s, z) = λ(s, z, tanh μ_eq(s, z)).
Both critics are trained everywhere on the Bellman target of the mixed target critics, and the free actor
on its own SAC loss beside the mixture's, against the free critics (the min of the two), so the
unconstrained model is ready wherever the gate turns to it: there the mixed critic is the free one, and
the free actor is its greedy policy (a pass through the narrow free critics, not the wide mixed ones).
The gate learns where the symmetry breaks from the unconstrained critic itself: where the data are
symmetric, a well-fitted Q_free agrees with its own group average Q̄_free(x) = (1/|G|) Σ_g Q_free(g·x);
where they are not, it cannot. The gate is regressed (cross-entropy) onto
    λ*(x) = d(x)² / (d(x)² + σ²),   d(x) = Q_free(x) − Q̄_free(x),   σ² = κ · Var(y) + E_free,
with κ·Var(y) a fraction of the spread of the batch's Bellman targets (a network never matches its group
average exactly off its training points) and E_free the free critic's own mean squared Bellman error: a
discrepancy counts only once the free critic fits, so an untrained free model never pulls the policy away
from the equivariant one. λ rises where the discrepancy stands out and falls back where it does not. The
gate is an unconstrained network (where symmetry breaks is itself not symmetric), starts near 0, and the
mixtures use it without gradient. The unconstrained components are narrower than the equivariant ones by
default (`partial_free_hidden`), which keeps PE-SAC's cost close to Equivariant SAC's.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gisd.agents import losses
from gisd.agents.networks import (
    METRA_STYLE,
    ActorHead,
    EquivariantActor,
    InvariantCritic,
    NetworkStyle,
    PlainActor,
    PlainCritic,
    SkillCritic,
    mlp,
)
from gisd.groups import Representation
from gisd.nn.precision import no_autocast


class GroupAverage(nn.Module):
    """f̄(x) = (1/|G|) Σ_g ρ_out(g)⁻¹ f(ρ_in(g) x): the equivariant part of any function f."""

    def __init__(self, rep_in: Representation, rep_out: Representation | None):
        super().__init__()
        self.register_buffer("m_in", torch.as_tensor(rep_in.matrices, dtype=torch.float32))
        out = None if rep_out is None else torch.as_tensor(rep_out.matrices, dtype=torch.float32)
        self.invariant = out is None
        if out is not None:
            self.register_buffer("m_out", out)

    def forward(self, f, x):
        """x is (B, d), or (E, B, d) for a network f of E members; f's outputs (·, G·B, out) are averaged over G."""
        G, B, d = self.m_in.shape[0], x.shape[-2], x.shape[-1]
        with no_autocast(x.device.type):  # the group action is exact; only f may compute in lower precision
            gx = torch.einsum("gij,...bj->...gbi", self.m_in, x.to(self.m_in.dtype))
        fx = f(gx.reshape(*x.shape[:-2], G * B, d)).unflatten(-2, (G, B))
        if not self.invariant:  # ρ(g)⁻¹ = ρ(g)ᵀ
            with no_autocast(x.device.type):
                fx = torch.einsum("gji,...gbj->...gbi", self.m_out, fx.to(self.m_out.dtype))
        return fx.mean(-3)


def gate_target(discrepancy_sq: torch.Tensor, noise: torch.Tensor | float) -> torch.Tensor:
    # λ* = d² / (d² + σ²): near 1 where the unconstrained model departs from its group average beyond the noise
    return discrepancy_sq / (discrepancy_sq + noise + 1e-8)


class PartialActor(ActorHead):
    """PE-SAC actor: μ = (1 - λ_π) μ_eq + λ_π μ_free, the same mix for the log-std, with λ_π read off the
    critic's gate at the equivariant actor's action (see the module docstring). Composed of an equivariant
    actor and a free one, not one of either."""

    def __init__(
        self,
        in_rep: Representation,
        action_rep: Representation,
        hidden,
        free_hidden=(256, 256),
        style: NetworkStyle = METRA_STYLE,
    ):
        super().__init__()
        self.equivariant = EquivariantActor(in_rep, action_rep, hidden, style)
        self.free = PlainActor(in_rep.size, action_rep.size, free_hidden, style)
        self._critic = None  # set by `attach`: [the critic], kept out of this module's parameters

    def attach(self, critic: SkillCritic) -> None:
        """Follow the PE-SAC critic's gate: each run's first twin's (`first_twin_gate`). The critic is held as an
        object, not in a closure, so that a deep copy of the agent follows the copy's own critic."""
        self._critic = [critic]

    def gate(self, x, mean_eq):
        if self._critic is None:
            raise RuntimeError("PartialActor needs the critic's gate: attach(critic) first")
        critic = self._critic[0]
        # the gate lives in the critic: evaluate it in the critic's precision and on its device (a float64 CPU
        # copy of this actor, as the orbit evaluation makes, still reads the float32 critic's gate)
        device = next(critic.parameters()).device
        lam = first_twin_gate(critic)(x.to(device, torch.float32), torch.tanh(mean_eq).to(device, torch.float32))
        return lam.to(x.device, x.dtype).unsqueeze(-1).detach()

    def forward(self, x):
        m_eq, s_eq = self.equivariant(x)
        m_free, s_free = self.free(x)
        lam = self.gate(x, m_eq)
        return (1 - lam) * m_eq + lam * m_free, (1 - lam) * s_eq + lam * s_free


class PartialCritic(nn.Module):
    """PE-SAC critic: Q = (1 - λ) Q_inv + λ Q_free with a learned symmetry-breaking gate λ(s, z, a).

    The gate starts closed everywhere (λ = `gate_init`, its output layer's weights zero), so PE-SAC starts as
    Equivariant SAC: the mixtures equal the equivariant actor and the invariant critic to ~`gate_init`, and
    the gate opens only where training finds the symmetry broken."""

    def __init__(
        self,
        in_rep: Representation,
        hidden,
        free_hidden=(256, 256),
        gate_hidden=(256,),
        tolerance: float = 0.1,
        style: NetworkStyle = METRA_STYLE,
        gate_init: float = 1e-4,
    ):
        super().__init__()
        if not 0 < gate_init < 1:
            raise ValueError(f"gate_init must be in (0, 1), got {gate_init}")
        self.tolerance = tolerance
        self.invariant = InvariantCritic(in_rep, hidden, style)
        self.free = PlainCritic(in_rep.size, free_hidden, style)
        self.gate_net = mlp(in_rep.size, 1, gate_hidden)
        nn.init.zeros_(self.gate_net[-1].weight)
        nn.init.constant_(self.gate_net[-1].bias, float(np.log(gate_init / (1 - gate_init))))
        self.average = GroupAverage(in_rep, None)

    def gate(self, x):
        return torch.sigmoid(self.gate_net(x)).squeeze(-1)

    def forward(self, x):
        lam = self.gate(x).detach()
        return (1 - lam) * self.invariant(x) + lam * self.free(x)

    def td_loss(self, x, target):
        # every term per member (the last axis is the batch)
        q_free = self.free(x)
        free_err = ((q_free - target) ** 2).mean(-1)
        with torch.no_grad():
            d2 = (q_free - self.average(self.free.net, x).squeeze(-1)) ** 2
            # the spread of each run's targets as a 1-D reduction, as one run's (B,) targets are reduced (a row
            # of a 2-D tensor may be summed in another order)
            spread = target.var() if target.dim() == 1 else torch.stack([t.var() for t in target.unbind(0)])
            noise = self.tolerance * spread + free_err
            lam_target = gate_target(d2, noise.unsqueeze(-1) if noise.dim() else noise)
        with no_autocast(x.device.type):  # (autocast refuses binary cross-entropy)
            gate_loss = nn.functional.binary_cross_entropy(self.gate(x), lam_target, reduction="none").mean(-1)
        return self.invariant.td_loss(x, target) + 0.5 * free_err + gate_loss


def first_twin_gate(critic: SkillCritic):
    """PE-SAC's actor gate λ_π(x, a): the gate of each run's first twin, as two separate critics had it.
    x is the actor's input (B, ·), or (S, B, ·) for the seeds of `critic.seeds`."""

    def gate(x, a):
        head = critic.head
        logit = head.gate_net(critic.to_twins(torch.cat([x, a], dim=-1)))  # (2, B, 1) or (2S, B, 1)
        if critic.seeds is None:
            return torch.sigmoid(logit).squeeze(-1)[0]
        # each seed's sigmoid over its own pair of twins: a vectorised sigmoid may round an element by where
        # it falls in the tensor, and acting gives it a few elements only
        return torch.stack([torch.sigmoid(pair).squeeze(-1)[0] for pair in logit.unflatten(0, (critic.seeds, 2))])

    return gate


def free_actor_loss(agent, x, alpha) -> torch.Tensor:
    """PE-SAC's free actor on its own SAC loss, against the free critics (the min of the twins), trained in the
    actor step beside the mixture (see the module docstring)."""
    obs, z = x
    mean, log_std = agent.actor.head.free(agent.actor.inputs(obs, z))
    a, log_prob = agent.sample(mean, log_std)
    q = agent.twin_min(agent.critic.head.free(agent.critic.inputs(obs, z, a)))
    return losses.actor_loss(q, log_prob, alpha)
