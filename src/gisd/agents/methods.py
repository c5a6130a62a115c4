"""The methods: METRA, and GISD with one of three SAC variants.

Both methods learn a state encoder φ under ‖φ(s′) − φ(s)‖ ≤ 1 per step and a skill policy π(a | s, z)
rewarded by (φ(s′) − φ(s))ᵀz; `gisd.agents.skill_discovery` holds that shared objective. GISD departs from
METRA in exactly three places, each one attribute of `Gisd` below:

1. **φ is equivariant**, φ(g·s) = ρ_Z(g) φ(s) (`equivariant_phi`): its head is an `EquivariantMLP` into the
   skill space instead of an unconstrained MLP.
2. **Skills live in the group Fourier space** (`skill_space`): z is a vector of chosen irreps (the frequency
   mask, e.g. `rot1`), so g acts on skills by ρ_Z(g) and a skill transfers as z → ρ_Z(g) z. METRA's skills are
   plain vectors of `skill_dim` numbers.
3. **SAC respects the symmetry** (`policy`): `Equivariant` (actor equivariant, critics invariant),
   `Partial` (PE-SAC: gated mixtures of equivariant and unconstrained networks, `gisd.agents.pe_sac`) or
   `Plain` (METRA's networks).

A method is read from a config once (`method_of`); everything else asks the method, never the config's
strings.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import ClassVar

import torch
from torch import nn

from gisd.agents.networks import (
    ACTOR_INPUTS,
    CRITIC_INPUTS,
    METRA_STYLE,
    EquivariantActor,
    InvariantCritic,
    NetworkStyle,
    Normalizer,
    Phi,
    PlainActor,
    PlainCritic,
    SkillActor,
    SkillCritic,
    input_representation,
    input_size,
    make_trunk,
    orbit_averaged_statistics,
    twin_critic,
)
from gisd.agents.pe_sac import PartialActor, PartialCritic, free_actor_loss
from gisd.agents.skill_discovery import SkillAgent
from gisd.errors import UserError
from gisd.groups import FourierSpace, Representation
from gisd.nn.precision import resolve_precision


# ------------------------------------------------------------------ SAC variants
class SacVariant:
    """How the actor and the twin critics treat the symmetry: what they read (`symmetric` variants read the
    observation through its representation, with ρ_obs ⊕ ρ_Z (⊕ ρ_A for the critics) as their input
    representation), how they are built, and what the actor step trains beside the actor (`extra_actor_loss`)."""

    name: ClassVar[str]
    symmetric: ClassVar[bool] = True

    def actor(self, trunk, skill, action, hidden, cfg, style) -> SkillActor:
        """π(a | s, z) over `trunk`; `skill` and `action` are (size, representation) of z and a."""
        in_rep = input_representation(ACTOR_INPUTS, obs=trunk.out_rep, skill=skill[1])
        return SkillActor(trunk, self.actor_head(in_rep, action[1], hidden, cfg, style))

    def critic(self, trunk, skill, action, hidden, cfg, style) -> SkillCritic:
        in_rep = input_representation(CRITIC_INPUTS, obs=trunk.out_rep, skill=skill[1], action=action[1])
        return SkillCritic(trunk, self.critic_head(in_rep, hidden, cfg, style))

    def actor_head(self, in_rep: Representation, action_rep: Representation, hidden, cfg, style) -> nn.Module:
        raise NotImplementedError

    def critic_head(self, in_rep: Representation, hidden, cfg, style) -> nn.Module:
        raise NotImplementedError

    def check_observations(self, obs_shape) -> None:
        """Refuse observations the variant cannot read (ValueError)."""

    def extra_actor_loss(self, agent, x, alpha) -> torch.Tensor | float:
        """The loss of further policies trained in the actor step beside the actor (critics frozen)."""
        return 0.0

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __eq__(self, other) -> bool:
        return type(self) is type(other)

    def __hash__(self) -> int:
        return hash(type(self))


class Plain(SacVariant):
    """METRA's actor and critics: unconstrained MLPs on the concatenated inputs."""

    name = "plain"
    symmetric = False

    def actor(self, trunk, skill, action, hidden, cfg, style):
        size = input_size(ACTOR_INPUTS, obs=trunk.out_dim, skill=skill[0])
        return SkillActor(trunk, PlainActor(size, action[0], hidden, style))

    def critic(self, trunk, skill, action, hidden, cfg, style):
        size = input_size(CRITIC_INPUTS, obs=trunk.out_dim, skill=skill[0], action=action[0])
        return SkillCritic(trunk, PlainCritic(size, hidden, style))


class Equivariant(SacVariant):
    """Equivariant SAC: π(g·a | g·s, g·z) = π(a | s, z), Q(g·s, g·z, g·a) = Q(s, z, a)."""

    name = "equivariant"

    def actor_head(self, in_rep, action_rep, hidden, cfg, style):
        return EquivariantActor(in_rep, action_rep, hidden, style)

    def critic_head(self, in_rep, hidden, cfg, style):
        return InvariantCritic(in_rep, hidden, style)


class Partial(SacVariant):
    """PE-SAC: the equivariant networks mixed pointwise with unconstrained ones by a learned symmetry-breaking
    gate (`gisd.agents.pe_sac`); it starts as Equivariant SAC. Its actor reads the gate of the critic it is
    trained with (`PartialActor.attach`, called by the agent), and its free actor trains beside it."""

    name = "partial"

    def actor_head(self, in_rep, action_rep, hidden, cfg, style):
        return PartialActor(in_rep, action_rep, hidden, free_hidden=tuple(cfg.partial_free_hidden), style=style)

    def critic_head(self, in_rep, hidden, cfg, style):
        free = tuple(cfg.partial_free_hidden)
        return PartialCritic(in_rep, hidden, free_hidden=free, tolerance=cfg.partial_gate_tolerance, style=style)

    def check_observations(self, obs_shape):
        if len(obs_shape) != 1:
            raise ValueError("PE-SAC (policy 'partial') needs vector observations: its actor reads the critic's gate")

    def extra_actor_loss(self, agent, x, alpha):
        """The free actor on its own SAC loss, against the free critics."""
        return free_actor_loss(agent, x, alpha)


POLICIES: dict[str, SacVariant] = {v.name: v for v in (Equivariant(), Partial(), Plain())}


# ------------------------------------------------------------------ methods
@dataclass(frozen=True)
class Method:
    """What a skill-discovery method contributes beyond the shared objective."""

    name: ClassVar[str]
    equivariant_phi: ClassVar[bool]
    baseline: ClassVar[bool] = False
    """The method every other one is compared against (METRA)."""
    fields: ClassVar[tuple[str, ...]]
    """Config fields this method reads (the others are shared by all methods)."""
    policy: SacVariant = Plain()

    @property
    def symmetric_policy(self) -> bool:
        return self.policy.symmetric

    @property
    def variant(self) -> str | None:
        """The name of the method's SAC variant where the method lets one choose it (GISD), else None."""
        return self.policy.name if "policy" in self.fields else None

    @property
    def needs_symmetry(self) -> bool:
        """Whether the method cannot run on an environment that declares no symmetry."""
        return self.equivariant_phi or self.policy.symmetric

    def skill_space(self, symmetry, irreps: str) -> FourierSpace | None:
        """GISD's Fourier skill space (the frequency mask), or None for unconstrained skills."""
        return None

    def skill_dim(self, cfg, space: FourierSpace | None) -> int:
        return space.dim if space is not None else cfg.skill_dim

    def check(self, cfg) -> None:
        """Refuse config values the method cannot honour (UserError naming the problem)."""

    def label(self, cfg, default_irreps: str | None = None) -> str:
        """The method's name in tables and figures."""
        return self.name

    def networks(self, cfg, obs_shape, action_dim: int, symmetry, space: FourierSpace | None, normalizer_stats):
        """φ, the actor and the twin critics (one network of 2 members), drawn from torch's random stream in
        that order: φ, the actor, then the two critics one after the other (`twin_critic`)."""
        group = symmetry.group if symmetry is not None else None
        obs_rep = symmetry.obs_rep if symmetry is not None else None
        skill_rep = space.representation if space is not None else None
        skill_dim = self.skill_dim(cfg, space)
        hidden = tuple(cfg.hidden)
        style = NetworkStyle(
            actor_activation=cfg.actor_activation, init=cfg.init, log_std=cfg.log_std, head_scale=cfg.policy_head_scale
        )
        policy = self.policy

        def trunk(equivariant: bool):
            normalizer = Normalizer(*normalizer_stats) if normalizer_stats is not None else Normalizer()
            return make_trunk(obs_shape, obs_rep, group, equivariant, normalizer)

        phi_rep = skill_rep if self.equivariant_phi else None
        phi = Phi(trunk(self.equivariant_phi), skill_dim, hidden, phi_rep, style)

        skill, action = (skill_dim, skill_rep), (action_dim, symmetry.action_rep if symmetry is not None else None)
        policy.check_observations(obs_shape)
        pi = policy.actor(trunk(policy.symmetric), skill, action, hidden, cfg, style)
        q = twin_critic(lambda: policy.critic(trunk(policy.symmetric), skill, action, hidden, cfg, style))
        return phi, pi, q


@dataclass(frozen=True)
class Metra(Method):
    """METRA: unconstrained φ, skills of `skill_dim` numbers, METRA's SAC."""

    name = "metra"
    equivariant_phi = False
    baseline = True
    fields = ("skill_dim",)

    def __post_init__(self):
        if self.policy.symmetric:
            raise ValueError(f"METRA's SAC is unconstrained, not {self.policy.name}")


@dataclass(frozen=True)
class Gisd(Method):
    """GISD: equivariant φ_F into the group Fourier space of the frequency mask, with `policy`'s SAC."""

    name = "gisd"
    equivariant_phi = True
    fields = ("policy", "irreps")
    policy: SacVariant = Equivariant()

    def skill_space(self, symmetry, irreps: str) -> FourierSpace:
        try:
            return FourierSpace.from_spec(symmetry.group, irreps or symmetry.skill_irreps)
        except ValueError as exc:
            raise UserError(str(exc)) from None

    def check(self, cfg) -> None:
        if cfg.normalize_obs == "preset":
            raise UserError(
                "normalize_obs=preset breaks GISD's equivariance (METRA's statistics are not invariant "
                "under the group); use normalize_obs=orbit, the orbit-averaged statistics, or none"
            )

    def label(self, cfg, default_irreps: str | None = None) -> str:
        name = f"gisd-{self.policy.name}"
        return name if not cfg.irreps or cfg.irreps == default_irreps else f"{name}[{cfg.irreps}]"


METHODS: dict[str, type[Method]] = {"metra": Metra, "gisd": Gisd}


def method_of(cfg) -> Method:
    """The method a config names (`algo`, and `policy` for GISD): the one place its strings are read."""
    if cfg.algo not in METHODS:
        raise UserError(f"unknown algorithm {cfg.algo!r}; valid: {', '.join(METHODS)}")
    if cfg.policy not in POLICIES:
        raise UserError(f"unknown policy {cfg.policy!r}; valid: {', '.join(POLICIES)}")
    if METHODS[cfg.algo] is Metra:
        return Metra()
    return Gisd(policy=POLICIES[cfg.policy])


def method_named(algo: str, policy: str = "equivariant") -> Method:
    """The method of an algorithm name (and GISD's SAC variant), e.g. from a run's saved config."""
    return method_of(SimpleNamespace(algo=algo, policy=policy))


# ------------------------------------------------------------------ the agent factory
def skill_space(cfg, symmetry) -> FourierSpace | None:
    """The config's skill space: GISD's Fourier space of the frequency mask, or None for METRA."""
    method = method_of(cfg)
    if method.needs_symmetry and symmetry is None:  # the one check: every agent and skill space comes here
        raise UserError(f"{method.label(cfg)} needs an environment that declares a symmetry; {cfg.env} declares none")
    return method.skill_space(symmetry, cfg.irreps)


def normalizer_stats(cfg, symmetry):
    """The observation statistics (mean, std) of `normalize_obs`, or None."""
    if cfg.normalize_obs == "none":
        return None
    from gisd.envs.statistics import observation_statistics

    mean, std = observation_statistics(cfg.env, cfg.obs_stats)
    if cfg.normalize_obs == "orbit":
        if symmetry is None or symmetry.obs_rep is None:
            raise UserError("orbit-averaged normalisation needs an environment with a vector observation symmetry")
        mean, std = orbit_averaged_statistics(mean, std, symmetry.obs_rep)
    return mean, std


def build_agent(cfg, obs_shape, action_dim: int, symmetry, device: torch.device) -> SkillAgent:
    """The skill agent of a config: the method's networks and the shared objective."""
    method = method_of(cfg)
    space = skill_space(cfg, symmetry)
    phi, actor, critic = method.networks(cfg, obs_shape, action_dim, symmetry, space, normalizer_stats(cfg, symmetry))
    return SkillAgent(
        phi,
        actor,
        critic,
        action_dim=action_dim,
        skill_dim=method.skill_dim(cfg, space),
        **cfg.sac_arguments(action_dim),
        variant=method.policy,
        dual_lam_init=cfg.dual_lam_init,
        dual_slack=cfg.dual_slack,
        constraint=cfg.constraint,
        device=device,
        precision=resolve_precision(cfg.precision, device)[0],
    )


__all__ = [
    "METHODS",
    "METRA_STYLE",
    "POLICIES",
    "Equivariant",
    "Gisd",
    "Method",
    "Metra",
    "Partial",
    "Plain",
    "SacVariant",
    "build_agent",
    "method_named",
    "method_of",
    "normalizer_stats",
    "skill_space",
]
