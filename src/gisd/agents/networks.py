"""The networks of skill discovery, built from the environment's symmetry and the chosen method.

METRA: unconstrained MLPs for φ, the actor and the twin critics.
GISD: φ_F equivariant into the Fourier space of the frequency mask, and an actor/critics chosen by
`policy`: `equivariant` (Equivariant SAC: actor equivariant, critics invariant by group pooling),
`partial` (PE-SAC, `gisd.agents.pe_sac`) or `plain`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from gisd.groups import Representation, direct_sum
from gisd.nn import EquivariantGaussianPolicy, EquivariantMLP, FlipEquivariantCNN, InvariantMLP, PixelEncoder
from gisd.nn.members import MemberLinear, init_linear, scale_parameters, stack_members, unstack_members
from gisd.nn.policy import LOG_STDS, bound_log_std

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
NETWORK_INITS = ("xavier", "torch")


@dataclass(frozen=True)
class NetworkStyle:
    """How METRA's official code builds its networks (the defaults), one ablatable choice a field.

    GISD's equivariant networks follow the same style: the same activations, the same log-std head and
    bounds, and the same initial scale, expressed in the commutant basis (`gisd.nn.linear`).

    :param actor_activation: the policy's hidden activation (garage's default: tanh); φ and Q use ReLU.
    :param init: `xavier` (policy: hidden xavier-uniform, heads xavier-normal; φ xavier-uniform; Q
        xavier-normal; every bias zero, so the log-std head starts at log σ = 0) or `torch` (nn.Linear's default).
    :param log_std: `clamp` to σ ∈ [1e-6, e²] (METRA's) or `squash` smoothly into [−5, 2].
    :param head_scale: the policy's mean and log-std heads start at this multiple of their init (METRA's
        `xavier_normal_ex`: xavier-normal times 0.1), so that an untrained policy's mean action is near zero.
    """

    actor_activation: str = "tanh"
    init: str = "xavier"
    log_std: str = "clamp"
    head_scale: float = 0.1

    def __post_init__(self):
        if self.actor_activation not in ACTIVATIONS:
            raise ValueError(f"unknown actor_activation {self.actor_activation!r}; valid: {', '.join(ACTIVATIONS)}")
        if self.init not in NETWORK_INITS:
            raise ValueError(f"unknown init {self.init!r}; valid: {', '.join(NETWORK_INITS)}")
        if self.log_std not in LOG_STDS:
            raise ValueError(f"unknown log_std {self.log_std!r}; valid: {', '.join(LOG_STDS)}")
        if not self.head_scale > 0:
            raise ValueError(f"head_scale must be > 0, got {self.head_scale}")

    @property
    def activation(self):
        return ACTIVATIONS[self.actor_activation]

    def inits(self, role: str) -> tuple[str, str]:
        """(hidden, output) layer inits of a network in `role`: `actor`, `phi` or `critic`."""
        if self.init == "torch":
            return "torch", "torch"
        return {
            "actor": ("xavier_uniform", "xavier_normal"),
            "phi": ("xavier_uniform", "xavier_uniform"),
            "critic": ("xavier_normal", "xavier_normal"),
        }[role]


METRA_STYLE = NetworkStyle()


def hidden_layers(
    in_dim: int, hidden: tuple[int, ...], activation=nn.ReLU, init: str = "torch", members: int = 1
) -> list[nn.Module]:
    # the input layer computes in float32 also under autocast (gisd.nn.precision)
    layers, d = [], in_dim
    for i, h in enumerate(hidden):
        layers += [init_linear(MemberLinear(d, h, members=members, full_precision=i == 0), init), activation()]
        d = h
    return layers


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: tuple[int, ...],
    activation=nn.ReLU,
    init: str = "torch",
    out_init: str | None = None,
    members: int = 1,
) -> nn.Sequential:
    """An MLP of `members` independent networks (`gisd.nn.members`); the output layer computes in float32
    also under autocast."""
    last = hidden[-1] if len(hidden) else in_dim
    out = MemberLinear(last, out_dim, members=members, full_precision=True)
    return nn.Sequential(*hidden_layers(in_dim, hidden, activation, init, members), init_linear(out, out_init or init))


class Normalizer(nn.Module):
    """x ↦ (x - mean) / std with fixed statistics (METRA's preset normalisation), or the identity."""

    def __init__(self, mean: np.ndarray | None = None, std: np.ndarray | None = None):
        super().__init__()
        self.active = mean is not None
        if self.active:
            self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
            self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std if self.active else x


def orbit_averaged_statistics(mean: np.ndarray, std: np.ndarray, rep: Representation) -> tuple[np.ndarray, np.ndarray]:
    """Statistics that keep equivariance: the mean projected on the invariant subspace, (1/|G|) Σ_g ρ(g) m,
    and the variance averaged over each orbit of coordinates (ρ must be a signed permutation)."""
    if not rep.is_signed_permutation:
        raise ValueError("orbit-averaged normalisation needs a signed-permutation observation representation")
    m = np.mean([rep.apply(g, mean) for g in rep.group], axis=0)
    var = np.mean([rep.abs().apply(g, std**2) for g in rep.group], axis=0)
    return m, np.sqrt(var)


class Trunk(nn.Module):
    """Observation → feature vector, with the representation the features carry (None when unconstrained)."""

    def __init__(self, module: nn.Module, out_dim: int, out_rep: Representation | None):
        super().__init__()
        self.module, self.out_dim, self.out_rep = module, out_dim, out_rep

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.module(obs)


def make_trunk(
    obs_shape: tuple[int, ...], obs_rep: Representation | None, group, equivariant: bool, normalizer: Normalizer
) -> Trunk:
    """Vector observations pass through the normaliser; pixel stacks through a CNN (one per network, as METRA)."""
    if len(obs_shape) == 1:
        return Trunk(normalizer, obs_shape[0], obs_rep if equivariant else None)
    if equivariant:
        cnn = FlipEquivariantCNN(in_channels=obs_shape[0], image_size=obs_shape[-1])
        if group != cnn.group:
            raise ValueError(
                f"equivariant pixel encoders exist for the image flip (D1); the environment's group is {group.name}"
            )
        return Trunk(cnn, cnn.out_rep.size, cnn.out_rep)
    cnn = PixelEncoder(in_channels=obs_shape[0], image_size=obs_shape[-1])
    return Trunk(cnn, cnn.out_dim, None)


# ------------------------------------------------------------------ φ
class Phi(nn.Module):
    """The state encoder φ (METRA) or φ_F (GISD): obs → R^D."""

    def __init__(
        self, trunk: Trunk, skill_dim: int, hidden, skill_rep: Representation | None, style: NetworkStyle = METRA_STYLE
    ):
        super().__init__()
        self.trunk = trunk
        init, out_init = style.inits("phi")
        if skill_rep is None:
            self.head = mlp(trunk.out_dim, skill_dim, hidden, init=init, out_init=out_init)
        else:
            self.head = EquivariantMLP(trunk.out_rep, skill_rep, hidden=hidden, init=init, out_init=out_init)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(obs))


# ------------------------------------------------------------------ actors
class ActorHead(nn.Module):
    """x = (features, skill) -> (μ, log σ) of the action."""

    def attach(self, critic) -> None:
        """Read the critic the actor is trained with, where the actor follows it (PE-SAC's gate)."""


class PlainActor(ActorHead):
    """METRA's policy: a two-headed MLP, mean and log-std heads on a shared trunk (`NetworkStyle`)."""

    def __init__(self, in_dim: int, action_dim: int, hidden, style: NetworkStyle = METRA_STYLE):
        super().__init__()
        init, out_init = style.inits("actor")
        self.trunk = nn.Sequential(*hidden_layers(in_dim, hidden, style.activation, init))
        d = hidden[-1] if len(hidden) else in_dim
        self.mean_head = scale_parameters(
            init_linear(MemberLinear(d, action_dim, full_precision=True), out_init), style.head_scale
        )
        self.log_std_head = scale_parameters(
            init_linear(MemberLinear(d, action_dim, full_precision=True), out_init), style.head_scale
        )
        self.log_std_mode = style.log_std

    def forward(self, x):
        h = self.trunk(x)
        return self.mean_head(h), bound_log_std(self.log_std_head(h), self.log_std_mode)


class EquivariantActor(ActorHead):
    """π(g·a | g·s, g·z) = π(a | s, z): the mean moves by ρ_A, the log-std by |ρ_A|."""

    def __init__(self, in_rep: Representation, action_rep: Representation, hidden, style: NetworkStyle = METRA_STYLE):
        super().__init__()
        init, out_init = style.inits("actor")
        self.net = EquivariantGaussianPolicy(
            in_rep,
            action_rep,
            hidden=hidden,
            activation=style.activation,
            init=init,
            out_init=out_init,
            log_std=style.log_std,
            head_scale=style.head_scale,
        )

    def forward(self, x):
        return self.net(x)


# ------------------------------------------------------------------ critics
def td_error(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """½ E[(Q − y)²] of each member: (E,) for Q (E, B) against y (E, B) or (B,); a scalar for a single critic's (B,)."""
    return 0.5 * ((q - target) ** 2).mean(-1)


class CriticHead(nn.Module):
    """Q(x) of a network `net` with one output; its loss is the TD error."""

    net: nn.Module

    def forward(self, x):
        return self.net(x).squeeze(-1)

    def td_loss(self, x, target):
        return td_error(self(x), target)


class PlainCritic(CriticHead):
    def __init__(self, in_dim: int, hidden, style: NetworkStyle = METRA_STYLE):
        super().__init__()
        init, out_init = style.inits("critic")
        self.net = mlp(in_dim, 1, hidden, init=init, out_init=out_init)


class InvariantCritic(CriticHead):
    """Q(g·s, g·z, g·a) = Q(s, z, a): an equivariant trunk ending in group pooling."""

    def __init__(self, in_rep: Representation, hidden, style: NetworkStyle = METRA_STYLE):
        super().__init__()
        init, out_init = style.inits("critic")
        self.net = InvariantMLP(in_rep, 1, hidden=hidden, init=init, out_init=out_init)


def member_cat(parts: list[torch.Tensor]) -> torch.Tensor:
    """Concatenate features on the last axis; 2-D parts (B, ·) are shared by the members of 3-D ones (E, B, ·)."""
    lead = max(parts, key=lambda t: t.dim()).shape[:-1]
    return torch.cat([t.expand(*lead, t.shape[-1]) for t in parts], dim=-1)


class MemberTrunks(nn.Module):
    """The trunks of E critics that learn their own features (pixel encoders), side by side: (E, B, F)."""

    def __init__(self, trunks: list[Trunk]):
        super().__init__()
        self.trunks = nn.ModuleList(trunks)
        self.out_dim, self.out_rep = trunks[0].out_dim, trunks[0].out_rep

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.stack([t(obs) for t in self.trunks])


def twin_critic(make) -> nn.Module:
    """Two critics from `make()` (each built alone, from the random stream in turn) as one network of 2 members.

    The heads are stacked on their member axis (`stack_members`), so one batched pass computes both and
    member e is bit for bit the e-th critic alone. A trunk without parameters (the fixed normaliser) is
    shared; trunks that learn (pixel encoders) stay one per critic (`MemberTrunks`).
    """
    critics = [make(), make()]
    first = critics[0]
    trunk = first.trunk if not any(True for _ in first.trunk.parameters()) else MemberTrunks([c.trunk for c in critics])
    return type(first)(trunk, stack_members([c.head for c in critics]))


def split_twin(critic: nn.Module) -> list[nn.Module]:
    """The two members of a `twin_critic` as the two critics alone (copies): what it would be without members."""
    trunk = critic.trunk
    trunks = list(trunk.trunks) if isinstance(trunk, MemberTrunks) else [trunk, trunk]
    return [type(critic)(copy.deepcopy(t), head) for t, head in zip(trunks, unstack_members(critic.head))]


ACTOR_INPUTS = ("obs", "skill")
CRITIC_INPUTS = ("obs", "skill", "action")
"""The parts of the actor's and the critics' inputs, in the order they are concatenated: the input
representation of a symmetric network is the direct sum of theirs in the same order (`input_representation`)."""


def input_representation(parts: tuple[str, ...], **reps: Representation) -> Representation:
    """ρ_in of a network reading `parts` (e.g. obs ⊕ skill ⊕ action), in their concatenation order."""
    return direct_sum([reps[name] for name in parts])


def input_size(parts: tuple[str, ...], **sizes: int) -> int:
    return sum(sizes[name] for name in parts)


class SkillActor(nn.Module):
    """π(a | s, z) over an observation trunk: the skill is concatenated to the trunk's features."""

    def __init__(self, trunk: Trunk, head: nn.Module):
        super().__init__()
        self.trunk, self.head = trunk, head

    def inputs(self, obs, z):
        parts = {"obs": self.trunk(obs), "skill": z}
        return torch.cat([parts[name] for name in ACTOR_INPUTS], dim=-1)

    def forward(self, obs, z):
        return self.head(self.inputs(obs, z))

    def attach(self, critic) -> None:
        self.head.attach(critic)


class SkillCritic(nn.Module):
    """Q(s, z, a) over an observation trunk.

    `seeds` is None for one run's twin critics, or S for the 2S members of S seeds (`gisd.agents.seeds`): their
    inputs (S, B, ·) and targets (S, B) are then repeated for each seed's twins, member 2s + i reading seed s."""

    seeds: int | None = None

    def __init__(self, trunk: Trunk, head: nn.Module):
        super().__init__()
        self.trunk, self.head = trunk, head

    def to_twins(self, x: torch.Tensor) -> torch.Tensor:
        return x if self.seeds is None else x.repeat_interleave(2, dim=0)

    def inputs(self, obs, z, a):
        parts = {"obs": self.trunk(obs), "skill": z, "action": a}
        return self.to_twins(member_cat([parts[name] for name in CRITIC_INPUTS]))

    def forward(self, obs, z, a):
        return self.head(self.inputs(obs, z, a))

    def td_loss(self, obs, z, a, target):
        """½ E[(Q_e − y)²] of each member e (PE-SAC: its whole critic loss), (2,) or (2S,) for seed-batched runs."""
        return self.head.td_loss(self.inputs(obs, z, a), self.to_twins(target))
