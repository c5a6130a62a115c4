"""The high-level policy π^h(z | s, goal): a task trunk, a tanh-Gaussian actor and twin critics, trained by SAC.

Theorem 2 of the paper: when the dynamics are G-invariant and the skill policy is equivariant,
π^l(g·a | g·s, g·z) = π^l(a | s, z), the K-step kernel is invariant, P_K(g·s' | g·s, g·z) = P_K(s' | s, z),
and with an invariant reward (a goal reached is a goal reached, turned or not) so is the semi-MDP. For
GISD skills, whose z transforms by the Fourier space's representation ρ_Z, the high level is therefore an
Equivariant SAC: actor equivariant from the task observation's representation to ρ_Z, twin critics
invariant. Normalising a to unit length commutes with the orthogonal ρ_Z(g), so the skill it picks is
equivariant too. METRA's skills carry no representation: plain SAC.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from gisd.agents.networks import EquivariantActor, InvariantCritic, PlainActor, PlainCritic, member_cat, twin_critic
from gisd.agents.sac import SoftActorCritic
from gisd.downstream.semi_mdp import to_tensor, unit_skill
from gisd.envs.symmetry import Symmetry
from gisd.errors import UserError
from gisd.groups import Representation, direct_sum
from gisd.nn import FlipEquivariantCNN, PixelEncoder, tanh_gaussian_sample


class TaskTrunk(nn.Module):
    """Task observation → feature vector, and the representation the features carry (None: unconstrained).

    Vector observations pass unchanged (no normalisation: it would warp the symmetry); {"pixels", "goal"}
    goes through a pixel encoder (flip-equivariant when `equivariant`) and the goal is appended.
    """

    def __init__(self, obs_space: gym.Space, symmetry: Symmetry | None, equivariant: bool):
        super().__init__()
        self.pixels = isinstance(obs_space, gym.spaces.Dict)
        if equivariant and symmetry is None:
            raise UserError("an equivariant high-level policy needs a task that declares its symmetry")
        if not self.pixels:
            self.encoder = None
            self.out_dim = int(np.prod(obs_space.shape))
            self.out_rep = symmetry.obs_rep if equivariant else None
            if equivariant and self.out_rep is None:
                raise UserError("an equivariant high-level policy needs the task's observation representation")
            return
        channels, size = obs_space["pixels"].shape[0], obs_space["pixels"].shape[-1]
        if equivariant:
            self.encoder = FlipEquivariantCNN(in_channels=channels, image_size=size)
            if self.encoder.group != symmetry.group or symmetry.xy_rep is None:
                raise UserError(
                    f"the pixel high-level policy is flip-equivariant; the task's group is {symmetry.group.name}"
                )
            self.out_rep = direct_sum([self.encoder.out_rep, symmetry.xy_rep])
        else:
            self.encoder = PixelEncoder(in_channels=channels, image_size=size)
            self.out_rep = None
        self.out_dim = self.encoder.out_dim + 2

    def forward(self, obs) -> torch.Tensor:
        if not self.pixels:
            return obs
        return torch.cat([self.encoder(obs["pixels"]), obs["goal"]], dim=-1)


class HighLevelActor(nn.Module):
    """π^h(a | s): a tanh-Gaussian over R^D on the trunk's features."""

    def __init__(self, trunk: TaskTrunk, head: PlainActor):
        super().__init__()
        self.trunk, self.head = trunk, head

    def forward(self, obs):
        return self.head(self.trunk(obs))


class HighLevelCritic(nn.Module):
    """Q^h(s, a) on the trunk's features and the high-level action."""

    def __init__(self, trunk: TaskTrunk, head: PlainCritic):
        super().__init__()
        self.trunk, self.head = trunk, head

    def inputs(self, obs, a):
        return member_cat([self.trunk(obs), a])

    def forward(self, obs, a):
        return self.head(self.inputs(obs, a))

    def td_loss(self, obs, a, target):
        return self.head.td_loss(self.inputs(obs, a), target)


def build_high_level(
    obs_space: gym.Space, symmetry: Symmetry | None, skill_dim: int, skill_rep: Representation | None, hidden
) -> tuple[HighLevelActor, HighLevelCritic]:
    """Actor and twin critics (one network of 2 members, `twin_critic`): Equivariant SAC when `skill_rep` is
    given (the skills' ρ_Z), plain SAC otherwise."""
    equivariant = skill_rep is not None

    def trunk():
        return TaskTrunk(obs_space, symmetry, equivariant)

    try:
        t = trunk()
        if not equivariant:
            actor = HighLevelActor(t, PlainActor(t.out_dim, skill_dim, hidden))
        else:
            actor = HighLevelActor(t, EquivariantActor(t.out_rep, skill_rep, hidden))

        def critic():
            t = trunk()
            if not equivariant:
                return HighLevelCritic(t, PlainCritic(t.out_dim + skill_dim, hidden))
            return HighLevelCritic(t, InvariantCritic(direct_sum([t.out_rep, skill_rep]), hidden))

        return actor, twin_critic(critic)
    # a width that is not a multiple of |G|, a skill representation that is not a signed permutation
    except ValueError as exc:
        raise UserError(f"cannot build the high-level networks: {exc}") from None


class HighLevelSAC(SoftActorCritic):
    """SAC (`gisd.agents.sac`) on semi-MDP transitions (s, a, R, s'): twin critics, then the actor, then α,
    then the targets; γ per high-level step, and episodes end by time limit only."""

    def __init__(
        self,
        actor: HighLevelActor,
        critic: HighLevelCritic,
        *,
        skill_dim: int,
        lr: float,
        device: torch.device,
        **sac,
    ):
        """:param sac: the SAC learner's own settings (`SoftActorCritic`: discount, tau, alpha_init,
        target_entropy, tanh_correction)."""
        super().__init__(actor, critic, **sac)
        self.skill_dim = skill_dim
        self.to(device)
        self.device = device
        self.optimizers = self.sac_optimizers(lr, device)

    @torch.no_grad()
    def act(self, obs, deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(a, z): the high-level action and the unit skill z = a / ‖a‖ it selects."""
        a, _ = tanh_gaussian_sample(*self.actor(to_tensor(obs, self.device)), deterministic=deterministic)
        return a.cpu().numpy(), unit_skill(a).cpu().numpy()

    def update(self, batch: dict) -> dict[str, torch.Tensor]:
        return self.sac_update((batch["obs"],), batch["action"], batch["reward"], (batch["next_obs"],))
