"""The networks of skill discovery, built from the environment's symmetry and the chosen method.

METRA: unconstrained MLPs for φ, the actor and the twin critics.
GISD: φ_F equivariant into the Fourier space of the frequency mask, and an actor/critics chosen by
`policy`: `equivariant` (Equivariant SAC: actor equivariant, critics invariant by group pooling),
`partial` (PE-SAC, below) or `plain`.

Partially equivariant SAC (PE-SAC). Symmetry can break locally (contacts, joint limits, a wall that is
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

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from gisd.groups import Representation, direct_sum
from gisd.nn import EquivariantGaussianPolicy, EquivariantMLP, FlipEquivariantCNN, InvariantMLP, PixelEncoder
from gisd.nn.members import MemberLinear, init_linear, stack_members, unstack_members
from gisd.nn.policy import LOG_STDS, bound_log_std
from gisd.nn.precision import no_autocast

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
    """

    actor_activation: str = "tanh"
    init: str = "xavier"
    log_std: str = "clamp"

    def __post_init__(self):
        if self.actor_activation not in ACTIVATIONS:
            raise ValueError(f"unknown actor_activation {self.actor_activation!r}; valid: {', '.join(ACTIVATIONS)}")
        if self.init not in NETWORK_INITS:
            raise ValueError(f"unknown init {self.init!r}; valid: {', '.join(NETWORK_INITS)}")
        if self.log_std not in LOG_STDS:
            raise ValueError(f"unknown log_std {self.log_std!r}; valid: {', '.join(LOG_STDS)}")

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
class PlainActor(nn.Module):
    """METRA's policy: a two-headed MLP, mean and log-std heads on a shared trunk (`NetworkStyle`)."""

    def __init__(self, in_dim: int, action_dim: int, hidden, style: NetworkStyle = METRA_STYLE):
        super().__init__()
        init, out_init = style.inits("actor")
        self.trunk = nn.Sequential(*hidden_layers(in_dim, hidden, style.activation, init))
        d = hidden[-1] if len(hidden) else in_dim
        self.mean_head = init_linear(MemberLinear(d, action_dim, full_precision=True), out_init)
        self.log_std_head = init_linear(MemberLinear(d, action_dim, full_precision=True), out_init)
        self.log_std_mode = style.log_std

    def forward(self, x):
        h = self.trunk(x)
        return self.mean_head(h), bound_log_std(self.log_std_head(h), self.log_std_mode)

    def extra_policies(self, x):
        """Further policies trained on the SAC actor loss beside the acting one (PE-SAC's free actor)."""
        return []


class EquivariantActor(PlainActor):
    """π(g·a | g·s, g·z) = π(a | s, z): the mean moves by ρ_A, the log-std by |ρ_A|."""

    def __init__(self, in_rep: Representation, action_rep: Representation, hidden, style: NetworkStyle = METRA_STYLE):
        nn.Module.__init__(self)
        init, out_init = style.inits("actor")
        self.net = EquivariantGaussianPolicy(
            in_rep,
            action_rep,
            hidden=hidden,
            activation=style.activation,
            init=init,
            out_init=out_init,
            log_std=style.log_std,
        )

    def forward(self, x):
        return self.net(x)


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


class PartialActor(PlainActor):
    """PE-SAC actor: μ = (1 - λ_π) μ_eq + λ_π μ_free, the same mix for the log-std, with λ_π read off the
    critic's gate at the equivariant actor's action (see the module docstring)."""

    def __init__(
        self,
        in_rep: Representation,
        action_rep: Representation,
        hidden,
        free_hidden=(256, 256),
        style: NetworkStyle = METRA_STYLE,
    ):
        nn.Module.__init__(self)
        self.equivariant = EquivariantActor(in_rep, action_rep, hidden, style)
        self.free = PlainActor(in_rep.size, action_rep.size, free_hidden, style)
        self._critic_gate = None  # set by `follow`; kept out of this module's parameters

    def follow(self, critic_gate) -> None:
        """Use critic_gate(x, a) -> λ (the PE-SAC critic's gate) as this actor's gate."""
        self._critic_gate = [critic_gate]

    def gate(self, x, mean_eq):
        if self._critic_gate is None:
            raise RuntimeError("PartialActor needs the critic's gate: call follow(critic_gate) first")
        gate_fn = self._critic_gate[0]
        # the gate lives in the critic: evaluate it in the critic's precision (a float64 copy of this actor,
        # as the orbit evaluation makes, still reads the float32 critic's gate)
        lam = gate_fn(x.float(), torch.tanh(mean_eq).float())
        return lam.to(x.dtype).unsqueeze(-1).detach()

    def forward(self, x):
        m_eq, s_eq = self.equivariant(x)
        m_free, s_free = self.free(x)
        lam = self.gate(x, m_eq)
        return (1 - lam) * m_eq + lam * m_free, (1 - lam) * s_eq + lam * s_free

    def extra_policies(self, x):
        return [self.free(x)]


# ------------------------------------------------------------------ critics
def td_error(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """½ E[(Q − y)²] of each member: (E,) for Q (E, B) against y (E, B) or (B,); a scalar for a single critic's (B,)."""
    return 0.5 * ((q - target) ** 2).mean(-1)


class PlainCritic(nn.Module):
    def __init__(self, in_dim: int, hidden, style: NetworkStyle = METRA_STYLE):
        super().__init__()
        init, out_init = style.inits("critic")
        self.net = mlp(in_dim, 1, hidden, init=init, out_init=out_init)

    def forward(self, x):
        return self.net(x).squeeze(-1)

    def td_loss(self, x, target):
        return td_error(self(x), target)


class InvariantCritic(PlainCritic):
    """Q(g·s, g·z, g·a) = Q(s, z, a): an equivariant trunk ending in group pooling."""

    def __init__(self, in_rep: Representation, hidden, style: NetworkStyle = METRA_STYLE):
        nn.Module.__init__(self)
        init, out_init = style.inits("critic")
        self.net = InvariantMLP(in_rep, 1, hidden=hidden, init=init, out_init=out_init)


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

    def free_value(self, x):
        return self.free(x)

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


def first_twin_gate(critic: "SkillCritic"):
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


def split_twin(critic: nn.Module) -> list[nn.Module]:
    """The two members of a `twin_critic` as the two critics alone (copies): what it would be without members."""
    trunk = critic.trunk
    trunks = list(trunk.trunks) if isinstance(trunk, MemberTrunks) else [trunk, trunk]
    return [type(critic)(copy.deepcopy(t), head) for t, head in zip(trunks, unstack_members(critic.head))]


class SkillActor(nn.Module):
    """π(a | s, z) over an observation trunk: the skill is concatenated to the trunk's features."""

    def __init__(self, trunk: Trunk, head: nn.Module):
        super().__init__()
        self.trunk, self.head = trunk, head

    def inputs(self, obs, z):
        return torch.cat([self.trunk(obs), z], dim=-1)

    def forward(self, obs, z):
        return self.head(self.inputs(obs, z))

    def extra_policies(self, obs, z):
        return self.head.extra_policies(self.inputs(obs, z))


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
        return self.to_twins(member_cat([self.trunk(obs), z, a]))

    def forward(self, obs, z, a):
        return self.head(self.inputs(obs, z, a))

    def td_loss(self, obs, z, a, target):
        """½ E[(Q_e − y)²] of each member e (PE-SAC: its whole critic loss), (2,) or (2S,) for seed-batched runs."""
        return self.head.td_loss(self.inputs(obs, z, a), self.to_twins(target))

    def free_value(self, obs, z, a):
        """The unconstrained critic that an actor's extra policies are trained against (PE-SAC)."""
        return self.head.free_value(self.inputs(obs, z, a))


def build_networks(
    *,
    obs_shape,
    action_dim: int,
    skill_dim: int,
    hidden,
    algo: str,
    policy: str,
    symmetry,
    skill_rep: Representation | None,
    normalizer_stats=None,
    free_hidden=(256, 256),
    gate_tolerance: float = 0.1,
    style: NetworkStyle = METRA_STYLE,
):
    """φ, actor and the twin critics (one network of 2 members, `twin_critic`) for METRA (algo='metra') or
    GISD (algo='gisd', with `policy`)."""
    group = symmetry.group if symmetry is not None else None
    obs_rep = symmetry.obs_rep if symmetry is not None else None

    def normalizer():
        return Normalizer(*normalizer_stats) if normalizer_stats is not None else Normalizer()

    gisd = algo == "gisd"
    phi = Phi(
        make_trunk(obs_shape, obs_rep, group, gisd, normalizer()), skill_dim, hidden, skill_rep if gisd else None, style
    )
    symmetric_policy = gisd and policy in ("equivariant", "partial")

    def actor():
        trunk = make_trunk(obs_shape, obs_rep, group, symmetric_policy, normalizer())
        if not symmetric_policy:
            return SkillActor(trunk, PlainActor(trunk.out_dim + skill_dim, action_dim, hidden, style))
        in_rep = direct_sum([trunk.out_rep, skill_rep])
        if policy == "equivariant":
            return SkillActor(trunk, EquivariantActor(in_rep, symmetry.action_rep, hidden, style))
        return SkillActor(
            trunk, PartialActor(in_rep, symmetry.action_rep, hidden, free_hidden=free_hidden, style=style)
        )

    def critic():
        trunk = make_trunk(obs_shape, obs_rep, group, symmetric_policy, normalizer())
        if not symmetric_policy:
            return SkillCritic(trunk, PlainCritic(trunk.out_dim + skill_dim + action_dim, hidden, style))
        in_rep = direct_sum([trunk.out_rep, skill_rep, symmetry.action_rep])
        if policy == "equivariant":
            return SkillCritic(trunk, InvariantCritic(in_rep, hidden, style))
        return SkillCritic(
            trunk, PartialCritic(in_rep, hidden, free_hidden=free_hidden, tolerance=gate_tolerance, style=style)
        )

    pi, q = actor(), twin_critic(critic)
    if policy == "partial" and gisd:
        if len(obs_shape) != 1:
            raise ValueError("PE-SAC (policy 'partial') needs vector observations: its actor reads the critic's gate")
        pi.head.follow(first_twin_gate(q))
    return phi, pi, q
