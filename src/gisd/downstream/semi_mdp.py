"""The semi-MDP over frozen skills: every K low-level steps the high level picks a unit skill z, which the
skill policy π^l(a | s, z) of a finished skill run then follows; one high-level step is one transition

    (s_t, a_t, R_t = Σ_{i<K} r_{t+i}, s_{t+K}),

stored in a `TransitionBuffer` for the high level's SAC updates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gisd.agents.methods import method_of, skill_space
from gisd.downstream.tasks import TaskEnvs
from gisd.envs.symmetry import Symmetry
from gisd.errors import UserError
from gisd.evaluation.evaluate import load_run_state, spaces_of
from gisd.groups import FourierSpace
from gisd.training.config import Config


# ---------------------------------------------------------------------------------------- the frozen skills
@dataclass
class SkillRun:
    """A finished skill run: its config, its agent (frozen) and what its skills are."""

    path: Path
    config: Config
    agent: nn.Module
    symmetry: Symmetry | None
    space: FourierSpace | None
    epoch: int
    env_steps: int

    @property
    def skill_dim(self) -> int:
        return self.agent.skill_dim

    @property
    def equivariant(self) -> bool:
        """Whether π^l(g·a | g·s, g·z) = π^l(a | s, z) holds by construction (up to PE-SAC's gates)."""
        method = method_of(self.config)
        return method.equivariant_phi and method.symmetric_policy

    def act(self, obs, z: np.ndarray) -> np.ndarray:
        """The skill policy's deterministic action, tanh(μ(s, z))."""
        return self.agent.act(obs, z, deterministic=True)


def load_skill_run(run_dir, device: torch.device) -> SkillRun:
    """The skill policy of a run folder (its newest readable checkpoint), frozen."""
    loaded = load_run_state(run_dir, str(device))
    symmetry = spaces_of(loaded.cfg.env)[2]
    loaded.agent.requires_grad_(False)
    return SkillRun(
        Path(run_dir),
        loaded.cfg,
        loaded.agent,
        symmetry,
        skill_space(loaded.cfg, symmetry),
        loaded.epoch,
        loaded.env_steps,
    )


def unit_skill(a: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    # z = a / ‖a‖: the skill policy was trained on unit skills; ‖ρ_Z(g) a‖ = ‖a‖, so this commutes with g
    return a / a.norm(dim=-1, keepdim=True).clamp_min(eps)


def to_tensor(obs, device: torch.device):
    """Observations as tensors: uint8 pixels stay uint8 (the encoders scale them), the rest float32."""
    if isinstance(obs, dict):
        return {k: to_tensor(v, device) for k, v in obs.items()}
    t = torch.as_tensor(obs, device=device)
    return t if t.dtype == torch.uint8 else t.float()


# ---------------------------------------------------------------------------------------- episodes and transitions
@dataclass
class SemiMDPEpisodes:
    """N episodes of the semi-MDP, H = ⌈T / K⌉ high-level steps each.

    :ivar obs: the H + 1 high-level observations, each a batch of N (arrays, or dicts of arrays).
    :ivar actions: (N, H, D) high-level actions a; `skills` (N, H, D) the unit skills z they selected.
    :ivar rewards: (N, H) task rewards summed over each high-level step's K low-level steps.
    :ivar skill_trace: (N, T, D) the skill the skill policy ran at every low-level step.
    :ivar xy: (N, T + 1, 2) torso positions.
    """

    obs: list
    actions: np.ndarray
    skills: np.ndarray
    rewards: np.ndarray
    skill_trace: np.ndarray
    xy: np.ndarray

    @property
    def returns(self) -> np.ndarray:
        return self.rewards.sum(axis=1)


def rollout(
    envs: TaskEnvs, skills: SkillRun, choose, k: int, obs, high_level_steps: int | None = None
) -> SemiMDPEpisodes:
    """Run the episodes that `obs` (just reset) starts: every K steps `choose(obs) -> (a, z)` picks the skills.

    The last high-level step is shorter when K does not divide the horizon T; `high_level_steps` stops
    the episodes after that many high-level steps (T becomes their length).
    """
    n = envs.num_envs
    H = math.ceil(envs.horizon / k) if high_level_steps is None else min(high_level_steps, math.ceil(envs.horizon / k))
    T = min(envs.horizon, H * k)
    D = skills.skill_dim
    out = SemiMDPEpisodes(
        obs=[obs],
        actions=np.zeros((n, H, D), np.float32),
        skills=np.zeros((n, H, D), np.float32),
        rewards=np.zeros((n, H)),
        skill_trace=np.zeros((n, T, D), np.float32),
        xy=np.zeros((n, T + 1, 2)),
    )
    out.xy[:, 0] = [e.unwrapped.xy for e in envs.envs]
    for h in range(H):
        a, z = choose(obs)
        out.actions[:, h], out.skills[:, h] = a, z
        for t in range(h * k, min(T, (h + 1) * k)):
            obs, r, xy = envs.step(skills.act(envs.task.skill_obs(obs), z))
            out.rewards[:, h] += r
            out.skill_trace[:, t] = z
            out.xy[:, t + 1] = xy
        out.obs.append(obs)
    return out


class TransitionBuffer:
    """A ring buffer of semi-MDP transitions (s, a, R, s'), vector or dict observations."""

    def __init__(self, capacity: int, obs_example, action_dim: int):
        self.capacity, self.size, self.pos = capacity, 0, 0

        def like(x):
            x = np.asarray(x)
            return np.zeros((capacity, *x.shape), dtype=np.uint8 if x.dtype == np.uint8 else np.float32)

        keys = list(obs_example) if isinstance(obs_example, dict) else [None]
        self.obs = {k: like(obs_example[k] if k is not None else obs_example) for k in keys}
        self.next_obs = {k: np.zeros_like(v) for k, v in self.obs.items()}
        self.action = np.zeros((capacity, action_dim), np.float32)
        self.reward = np.zeros(capacity, np.float32)

    def __len__(self) -> int:
        return self.size

    def add_episodes(self, ep: SemiMDPEpisodes) -> None:
        for h in range(ep.actions.shape[1]):
            for i in range(ep.actions.shape[0]):
                j = self.pos
                for k in self.obs:
                    self.obs[k][j] = ep.obs[h][k][i] if k is not None else ep.obs[h][i]
                    self.next_obs[k][j] = ep.obs[h + 1][k][i] if k is not None else ep.obs[h + 1][i]
                self.action[j], self.reward[j] = ep.actions[i, h], ep.rewards[i, h]
                self.pos = (self.pos + 1) % self.capacity
                self.size = min(self.size + 1, self.capacity)

    def sample(self, n: int, rng: np.random.Generator, device: torch.device) -> dict:
        idx = rng.integers(0, self.size, size=n)

        def pick(store):
            if None in store:
                return to_tensor(store[None][idx], device)
            return {k: to_tensor(v[idx], device) for k, v in store.items()}

        return {
            "obs": pick(self.obs),
            "next_obs": pick(self.next_obs),
            "action": to_tensor(self.action[idx], device),
            "reward": to_tensor(self.reward[idx], device),
        }

    def _stores(self) -> dict[str, np.ndarray]:
        """Every array, by a flat name ("obs", or "obs/pixels" for dict observations)."""
        out = {}
        for name, store in (("obs", self.obs), ("next_obs", self.next_obs)):
            out.update({name if k is None else f"{name}/{k}": v for k, v in store.items()})
        return {**out, "action": self.action, "reward": self.reward}

    def state_dict(self) -> dict:
        """The filled slots as tensors viewing the buffer's own memory, the ring position and the capacity."""
        n = self.size
        return {
            "arrays": {name: torch.from_numpy(v[:n]) for name, v in self._stores().items()},
            "size": n,
            "pos": self.pos,
            "capacity": self.capacity,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a saved buffer. At the saved capacity the slots come back as they were (batches then sample
        the same transitions); at another capacity (a resumed run with more `steps` gets a larger buffer) the
        newest transitions come back in the order they were added, as a buffer of this capacity holds them."""
        n, pos, capacity = int(state["size"]), int(state["pos"]), int(state["capacity"])
        if not (0 <= n <= capacity and 0 <= pos < max(capacity, 1)):
            raise UserError(
                f"the saved transition buffer is inconsistent (size {n}, position {pos}, capacity {capacity})"
            )
        ours, saved = self._stores(), state["arrays"]
        if set(saved) != set(ours):
            raise UserError(f"the saved transition buffer holds {sorted(saved)}, this run's {sorted(ours)}")
        for name, v in ours.items():
            if tuple(saved[name].shape) != (n, *v.shape[1:]):
                raise UserError(
                    f"the saved transition buffer's {name} have shape {tuple(saved[name].shape)}, "
                    f"this run's hold {(n, *v.shape[1:])}"
                )
        if capacity == self.capacity:
            order, self.size, self.pos = np.arange(n), n, pos
        else:
            order = np.arange(n) if n < capacity else np.roll(np.arange(n), -pos)  # oldest first
            order = order[max(0, n - self.capacity) :]
            self.size, self.pos = len(order), len(order) % self.capacity
        for name, v in ours.items():
            v[: len(order)] = saved[name].numpy()[order]
