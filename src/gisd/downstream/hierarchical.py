"""Hierarchical control over frozen skills: a high-level SAC π^h(z | s, goal) picks a skill every K steps.

The skill policy π^l(a | s, z) of a finished skill run acts deterministically and is never updated; it
sees the skill environment's observation (the Ant's 29 numbers, the Quadruped's pixels), the high level
the whole task observation, goal included. The high-level action is a tanh-Gaussian sample a ∈ (-1, 1)^D,
passed to the skill policy as the unit skill z = a / ‖a‖ (METRA's skills lie on the unit sphere). Each
high-level step runs K low-level steps and is one transition of the fixed-interval semi-MDP

    (s_t, a_t, R_t = Σ_{i<K} r_{t+i}, s_{t+K}),   discounted by γ per high-level step.

Theorem 2 of the paper: when the dynamics are G-invariant and the skill policy is equivariant,
π^l(g·a | g·s, g·z) = π^l(a | s, z), the K-step kernel is invariant, P_K(g·s' | g·s, g·z) = P_K(s' | s, z),
and with an invariant reward (a goal reached is a goal reached, turned or not) so is the semi-MDP. For
GISD skills, whose z transforms by the Fourier space's representation ρ_Z, the high level is therefore an
Equivariant SAC: actor equivariant from the task observation's representation to ρ_Z, twin critics
invariant. Normalising a to unit length commutes with the orthogonal ρ_Z(g), so the skill it picks is
equivariant too. A policy trained on goals in one quadrant acts on the turned quadrant by z → g·z, with
no data from there (`evaluate_transfer`, with a permutation test of the returns on the trained quadrant's
images against its own). METRA's skills carry no representation: plain SAC. The final evaluation sets every
return beside two references on the same episodes: a random unit skill every K steps, and standing still.

One epoch collects `num_envs` task episodes side by side (one batched high-level call every K steps, one
batched skill-policy call every step), then takes `grad_steps` SAC updates (METRA: 8 episodes, 50 updates).

The run folder holds config.json, metrics.csv (one row per epoch), TensorBoard events (tb/), checkpoints
(ckpt_<epoch>.pt, the newest `keep_checkpoints` kept), and at the end highlevel.pt (the trained policy,
read by `load_downstream`) and transfer.json. A checkpoint is written atomically every `checkpoint_every`
epochs, after the last one, and at the end of the epoch during which a SIGINT or SIGTERM arrived (the run
then stops; `gisd downstream` exits with 130 or 143). It holds what the run carries from one epoch to the
next: the high-level SAC (networks, targets, optimisers, α), the transition buffer's filled part, the
numpy generator that samples the batches, torch's RNG state (exploration noise, the SAC updates), the
counters and the config. Nothing else needs saving: the training episodes are reset with seeds derived
from (seed, epoch), every evaluation with fixed seeds, the task environments draw all their randomness
(start pose, goals) at reset, and the skill policy acts deterministically. So `--resume` continues a CPU
run exactly as `gisd train --resume` does (`gisd.training.trainer`): from the newest usable checkpoint (an
unreadable one is reported and the previous one used), with the metrics rows and TensorBoard events past
it dropped; a stopped-and-resumed run writes the rows of an uninterrupted one, `sps` and `wall_time` aside.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import time
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from gisd.agents.networks import EquivariantActor, InvariantCritic, PlainActor, PlainCritic, member_cat, twin_critic
from gisd.agents.sac import SoftActorCritic
from gisd.envs import make, symmetry_of
from gisd.envs.ant import OBS_DIM as ANT_OBS_DIM
from gisd.envs.symmetry import Symmetry
from gisd.errors import UserError
from gisd.evaluation.statistics import permutation_p_value
from gisd.groups import FourierSpace, Representation, direct_sum
from gisd.nn import FlipEquivariantCNN, PixelEncoder, tanh_gaussian_sample
from gisd.runs.lock import hold
from gisd.training import checkpoint as ckpt
from gisd.training import provenance
from gisd.training.config import Config
from gisd.training.trainer import (
    MetricsLog,
    config_changes,
    end_epoch,
    event_writer,
    owned,
    restore_newest,
    rng_state_from,
    rng_state_to,
    stop_signals,
    writing,
)

# ---------------------------------------------------------------------------------------- tasks
# The signs of (x, y) in each quadrant, counter-clockwise from (+, +): a quarter turn maps quadrant q to q + 1.
QUADRANT_SIGNS = {1: (1.0, 1.0), 2: (-1.0, 1.0), 3: (-1.0, -1.0), 4: (1.0, -1.0)}


def quadrant_of(signs) -> int:
    return next(q for q, s in QUADRANT_SIGNS.items() if tuple(np.sign(signs)) == s)


class Task:
    """A downstream task: which skills it runs on, what the skill policy sees, where its goals live.

    :ivar name: the task environment's short name.
    :ivar skill_env: the environment the skill run must have been trained on.
    """

    name: str
    skill_env: str

    def skill_obs(self, obs):
        """The skill policy's view of a (batch of) task observation(s)."""
        raise NotImplementedError

    def goals(self, env) -> np.ndarray:
        """The episode's goals (n, 2), in the order they become current."""
        raise NotImplementedError

    def set_goals(self, env, goals: np.ndarray) -> None:
        raise NotImplementedError

    def goal_origin(self, env) -> np.ndarray:
        """The point the first goal is drawn around."""
        raise NotImplementedError

    def current_goal(self, env) -> np.ndarray:
        raise NotImplementedError

    def with_goal(self, obs, goal: np.ndarray):
        """The observation with its goal entries replaced by `goal`."""
        raise NotImplementedError


class AntMultiGoalTask(Task):
    """AntMultiGoals: the skill policy sees the Ant's 29 numbers, the high level also the current goal."""

    name, skill_env = "ant-multigoal", "ant"

    def skill_obs(self, obs):
        return obs[..., :ANT_OBS_DIM]

    def goals(self, env):
        return env.goals.copy()

    def set_goals(self, env, goals):
        env.goals = np.asarray(goals, dtype=np.float64).copy()

    def goal_origin(self, env):
        return env.xy  # at reset: the start, around which the first goal is drawn

    def current_goal(self, env):
        return env.goal.copy()

    def with_goal(self, obs, goal):
        out = np.array(obs, copy=True)
        out[..., ANT_OBS_DIM:] = goal
        return out


class QuadrupedGoalTask(Task):
    """QuadrupedGoal: the skill policy sees the pixel stack, the high level the pixels and the goal."""

    name, skill_env = "quadruped-goal", "quadruped"

    def skill_obs(self, obs):
        return obs["pixels"]

    def goals(self, env):
        return env.goal[None].copy()

    def set_goals(self, env, goals):
        env.goal = np.asarray(goals, dtype=np.float64)[0].copy()

    def goal_origin(self, env):
        return np.zeros(2)  # the goal is uniform in [-7.5, 7.5]² around the origin, where every episode starts

    def current_goal(self, env):
        return env.goal.copy()

    def with_goal(self, obs, goal):
        return {**obs, "goal": np.asarray(goal, dtype=np.float64).copy()}


class QuadrupedStateGoalTask(QuadrupedGoalTask):
    """QuadrupedGoal on state observations: the skill policy sees qpos ⊕ qvel, the high level also the goal."""

    name, skill_env = "quadruped-state-goal", "quadruped-state"

    def skill_obs(self, obs):
        return obs[..., :-2]  # the goal's (x, y) comes last

    def with_goal(self, obs, goal):
        out = np.array(obs, copy=True)
        out[..., -2:] = goal
        return out


TASKS: dict[str, Task] = {t.name: t for t in (AntMultiGoalTask(), QuadrupedGoalTask(), QuadrupedStateGoalTask())}


def task_named(name: str) -> Task:
    if name not in TASKS:
        raise UserError(f"unknown downstream task {name!r}; valid: {', '.join(TASKS)}")
    return TASKS[name]


class GoalQuadrant(gym.Wrapper):
    """Goals restricted to one quadrant: every goal's offset from the previous one (from the start, for the
    first) gets the signs of `quadrant`. Each coordinate of the task's offsets is uniform on a symmetric
    interval, so |offset| with those signs is uniform on the quadrant's square, and a quarter turn (a
    mirror, for C2) maps the task of one quadrant onto the task of another. `quadrant=None` leaves the task as it is.
    """

    def __init__(self, env: gym.Env, task: Task, quadrant: int | None = None):
        super().__init__(env)
        self.task = task
        self.quadrant = quadrant

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.quadrant is None:
            return obs, info
        u, task = self.env.unwrapped, self.task
        origin = task.goal_origin(u)
        offsets = np.diff(np.vstack([origin, task.goals(u)]), axis=0)
        task.set_goals(u, origin + np.cumsum(np.abs(offsets) * QUADRANT_SIGNS[self.quadrant], axis=0))
        goal = task.current_goal(u)
        info["goal"] = goal
        return task.with_goal(obs, goal), info


def stack_obs(items: list):
    """A batch from a list of observations (arrays, or dicts of arrays)."""
    if isinstance(items[0], dict):
        return {k: np.stack([o[k] for o in items]) for k in items[0]}
    return np.stack(items)


def take_obs(obs, index):
    if isinstance(obs, dict):
        return {k: v[index] for k, v in obs.items()}
    return obs[index]


class TaskEnvs:
    """N task environments stepped one after another; unlike the generic vector loop it keeps the rewards.

    :param quadrant: restrict goals to this quadrant (see `GoalQuadrant`); settable between episodes.
    """

    def __init__(self, task: Task, num_envs: int, quadrant: int | None = None):
        self.task = task
        self.envs = [GoalQuadrant(make(task.name), task, quadrant) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.symmetry: Symmetry | None = symmetry_of(self.envs[0])
        self.observation_space = self.envs[0].observation_space
        self.action_space = self.envs[0].action_space
        self.horizon = int(self.envs[0].spec.max_episode_steps)
        self._obs: list = []

    @property
    def quadrant(self) -> int | None:
        return self.envs[0].quadrant

    @quadrant.setter
    def quadrant(self, q: int | None) -> None:
        for e in self.envs:
            e.quadrant = q

    def reset(self, seeds) -> object:
        self._obs = [env.reset(seed=int(s))[0] for env, s in zip(self.envs, seeds, strict=True)]
        return stack_obs(self._obs)

    def set_goals(self, goals) -> object:
        """Give environment i the goals goals[i] (after a reset) and return the observations."""
        for i, (env, g) in enumerate(zip(self.envs, goals, strict=True)):
            self.task.set_goals(env.unwrapped, g)
            self._obs[i] = self.task.with_goal(self._obs[i], self.task.current_goal(env.unwrapped))
        return stack_obs(self._obs)

    def set_states(self, states) -> object:
        """Put environment i in states[i] (its full `get_state()` vector, goals included); the observations."""
        self._obs = [env.unwrapped.set_state(s) for env, s in zip(self.envs, states, strict=True)]
        return stack_obs(self._obs)

    def step(self, actions) -> tuple[object, np.ndarray, np.ndarray]:
        """(observations, rewards (N,), torso xy (N, 2))."""
        rewards, xy = np.zeros(self.num_envs), np.zeros((self.num_envs, 2))
        for i, (env, a) in enumerate(zip(self.envs, actions)):
            self._obs[i], rewards[i], _, _, info = env.step(a)
            xy[i] = info["xy"]
        return stack_obs(self._obs), rewards, xy

    def close(self) -> None:
        for e in self.envs:
            e.close()


def episode_seeds(seed: int, n: int) -> list[int]:
    return np.random.SeedSequence(seed).generate_state(n).tolist()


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
        return self.config.algo == "gisd" and self.config.policy in ("equivariant", "partial")

    def act(self, obs, z: np.ndarray) -> np.ndarray:
        """The skill policy's deterministic action, tanh(μ(s, z))."""
        return self.agent.act(obs, z, deterministic=True)


def load_skill_run(run_dir, device: torch.device) -> SkillRun:
    """The skill policy of a run folder (its newest readable checkpoint), frozen."""
    from gisd.agents.methods import skill_space
    from gisd.evaluation.evaluate import load_run_state, spaces_of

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


# ---------------------------------------------------------------------------------------- the high level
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
    except (
        ValueError
    ) as exc:  # a width that is not a multiple of |G|, a skill representation that is not a signed permutation
        raise UserError(f"cannot build the high-level networks: {exc}") from None


def unit_skill(a: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    # z = a / ‖a‖: the skill policy was trained on unit skills; ‖ρ_Z(g) a‖ = ‖a‖, so this commutes with g
    return a / a.norm(dim=-1, keepdim=True).clamp_min(eps)


def to_tensor(obs, device: torch.device):
    """Observations as tensors: uint8 pixels stay uint8 (the encoders scale them), the rest float32."""
    if isinstance(obs, dict):
        return {k: to_tensor(v, device) for k, v in obs.items()}
    t = torch.as_tensor(obs, device=device)
    return t if t.dtype == torch.uint8 else t.float()


def act_on_task_obs(symmetry: Symmetry, g, obs):
    """g·s for a batch of task observations (numpy), by the task's declared action."""
    if isinstance(obs, dict):
        return stack_obs([symmetry.act_obs(g, take_obs(obs, i)) for i in range(len(obs["goal"]))])
    return symmetry.act_obs(g, obs)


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
        discount: float,
        tau: float,
        alpha_init: float,
        target_entropy: float,
        device: torch.device,
    ):
        super().__init__(
            actor, critic, discount=discount, tau=tau, alpha_init=alpha_init, target_entropy=target_entropy
        )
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


# ---------------------------------------------------------------------------------------- the semi-MDP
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


# ---------------------------------------------------------------------------------------- configuration
@dataclass
class DownstreamConfig:
    """A downstream run. Saved as `config.json` in its folder. METRA's protocol; smaller networks by default."""

    run: str = ""
    """The skill run folder whose (frozen) skill policy the high level commands."""
    task: str = "ant-multigoal"
    """`ant-multigoal` (needs an `ant` skill run), `quadruped-goal` (a `quadruped` one) or `quadruped-state-goal`
    (a `quadruped-state` one)."""
    steps: int = 100_000
    """Total low-level environment steps of training."""
    k: int = 25
    """Low-level steps per high-level step (METRA: 25)."""
    seed: int = 0
    device: str = "auto"
    goal_quadrant: int = 0
    """Train on goals in this quadrant only (1: x > 0, y > 0, counter-clockwise to 4); 0: everywhere."""
    high_level: str = "auto"
    """`auto` (equivariant over equivariant GISD skills, plain otherwise), `equivariant` or `plain`."""

    num_envs: int = 8
    """Episodes collected side by side per epoch (METRA: 8)."""
    grad_steps: int = 50
    """SAC updates per epoch (METRA: 50 per 8 episodes)."""
    learning_starts: int = 256
    """Transitions stored before the first update."""
    buffer_size: int = 1_000_000
    batch_size: int = 256
    hidden: tuple[int, ...] = (256, 256)
    """Widths of the actor and critics (METRA: 1024, 1024)."""
    lr: float = 3e-4
    """Adam's step size for every network and α (METRA: 1e-4 with its wider networks)."""
    discount: float = 0.99
    """γ per high-level step."""
    tau: float = 5e-3
    alpha_init: float = 0.1
    target_entropy_scale: float = 0.5
    """Target entropy = -scale · D."""

    eval_every: int = 10
    """Evaluate the deterministic high-level policy every this many epochs."""
    eval_episodes: int = 16
    transfer_episodes: int = 64
    """Episodes per quadrant in the final evaluation (transfer.json), the same ones for the policy and for each of
    its references (random skills, standing still)."""
    torch_threads: int = 1
    """CPU threads for torch: small networks gain little from more, and cores shared with other runs lose a lot."""
    checkpoint_every: int = 10
    """Write a checkpoint (ckpt_<epoch>.pt) every this many epochs; also after the last and on SIGINT/SIGTERM."""
    keep_checkpoints: int = 2
    """Checkpoints kept in the folder (the newest); older ones are deleted."""
    progress: bool = True

    def validate(self) -> None:
        task_named(self.task)
        if self.high_level not in ("auto", "equivariant", "plain"):
            raise UserError(f"unknown high_level {self.high_level!r}; valid: auto, equivariant, plain")
        if self.goal_quadrant not in (0, 1, 2, 3, 4):
            raise UserError(f"goal_quadrant must be 0 (everywhere) or 1-4, got {self.goal_quadrant}")
        for name in (
            "steps",
            "k",
            "num_envs",
            "grad_steps",
            "buffer_size",
            "batch_size",
            "eval_every",
            "eval_episodes",
            "transfer_episodes",
            "torch_threads",
            "checkpoint_every",
            "keep_checkpoints",
        ):
            if getattr(self, name) < 1:
                raise UserError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0:
            raise UserError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise UserError(f"hidden must be a non-empty list of positive widths, got {self.hidden}")
        for name in ("lr", "tau", "alpha_init"):
            if not getattr(self, name) > 0:
                raise UserError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.discount < 1:
            raise UserError(f"discount must be in [0, 1), got {self.discount}")

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "hidden": list(self.hidden)}

    @classmethod
    def from_dict(cls, d: dict) -> "DownstreamConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise UserError(f"unknown downstream config field(s) {unknown}")
        return cls(**{**d, "hidden": tuple(d.get("hidden", cls.hidden))})

    @classmethod
    def load(cls, path) -> "DownstreamConfig":
        """The config a downstream run saved (its config.json); UserError if missing or not a downstream config."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise UserError(f"{path} not found: not a downstream run folder") from None
        except json.JSONDecodeError as exc:
            raise UserError(f"{path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
        if not isinstance(d, dict):
            raise UserError(f"{path} is not a downstream config (not a JSON object)")
        try:
            return cls.from_dict(d)
        except (UserError, TypeError) as exc:
            raise UserError(f"{path} is not a downstream config ({exc})") from None


# fields a resumed run may change: train longer, on another device or with other threads, with or without a bar
RESUMABLE_CHANGES = ("steps", "device", "torch_threads", "progress")


def downstream_config_changes(mine: dict, theirs: dict) -> str:
    """The fields (other than RESUMABLE_CHANGES) where two downstream configs differ, as text; empty when equal."""
    return config_changes({k: v for k, v in mine.items() if k not in RESUMABLE_CHANGES}, theirs)


def quadrant_label(q: int) -> str:
    return "all" if not q else str(q)


# ---------------------------------------------------------------------------------------- evaluation
REFERENCES = ("random_skill", "stand_still")
"""What the high-level policy's returns are compared with, on the same episodes. `random_skill`: a unit skill
drawn uniformly on the sphere every K steps, run by the skill policy (skills without a high level to choose
them). `stand_still`: the zero high-level action; a unit skill has no zero (z = 0 lies off the sphere the
skills were trained on), so the skill policy is not run and the robot gets zero actions throughout."""


class StandStill:
    """The skill policy's stand-in for the `stand_still` reference: zero actions, whatever the skill."""

    def __init__(self, skill_dim: int, action_dim: int):
        self.skill_dim, self.action_dim = skill_dim, action_dim

    def act(self, obs, z: np.ndarray) -> np.ndarray:
        return np.zeros((len(z), self.action_dim), np.float32)


def evaluate(
    policy: HighLevelSAC,
    skills: SkillRun,
    envs: TaskEnvs,
    *,
    k: int,
    episodes: int,
    seed: int,
    reference: str | None = None,
) -> np.ndarray:
    """Returns of `episodes` episodes on the envs' current goals: of the deterministic high-level policy, or of
    one of the REFERENCES in its place. The episodes (start states and goals) are fixed by `seed`, so the
    policy and its references are evaluated on the same ones."""
    if reference not in (None, *REFERENCES):
        raise ValueError(f"unknown reference {reference!r}; valid: {', '.join(REFERENCES)}")
    n, D = envs.num_envs, skills.skill_dim
    low = StandStill(D, int(np.prod(envs.action_space.shape))) if reference == "stand_still" else skills
    rng = np.random.default_rng(seed)

    def choose(obs):
        if reference is None:
            return policy.act(obs, deterministic=True)
        # a standard normal a makes a / ‖a‖ uniform on the unit sphere; stand-still's a = 0 gives z = 0
        a = (
            rng.standard_normal((n, D)).astype(np.float32)
            if reference == "random_skill"
            else np.zeros((n, D), np.float32)
        )
        return a, unit_skill(torch.from_numpy(a)).numpy()

    returns = []
    for b in range(math.ceil(episodes / n)):
        obs = envs.reset(episode_seeds(seed + 7919 * b, n))
        returns.extend(rollout(envs, low, choose, k, obs).returns.tolist())
    return np.asarray(returns[:episodes])


def return_summary(r: np.ndarray) -> dict:
    """{"return": mean, "stderr": standard error of the mean} of episode returns."""
    return {"return": float(r.mean()), "stderr": float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else 0.0}


def returns_p_value(a: np.ndarray, b: np.ndarray, seed: int = 0) -> float | None:
    """Two-sided permutation p-value of the difference of mean returns (None with fewer than 2 episodes each)."""
    if min(len(a), len(b)) < 2:
        return None
    return permutation_p_value(a, b, seed=seed)


def quadrant_orbit(symmetry: Symmetry | None, quadrant: int) -> list[int]:
    """The quadrants g·(quadrant) for g in G: where the task of `quadrant`, turned or mirrored, lands."""
    if symmetry is None or symmetry.xy_rep is None:
        return [quadrant]
    signs = np.asarray(QUADRANT_SIGNS[quadrant])
    return sorted({quadrant_of(symmetry.xy_rep.apply(g, signs)) for g in symmetry.group})


def orbit_test(returns: dict[str, np.ndarray], trained_quadrant: int, orbit: list[int]) -> dict:
    """Do the returns on the trained quadrant's images g·q differ from those on q? A permutation test of the
    pooled image quadrants' returns against the trained quadrant's (same seeds, so the episodes differ only
    by the group action on their goals; the test treats them as independent samples, which is conservative).
    Under Theorem 2 an equivariant π^h has the same return distribution on every quadrant of the orbit."""
    trained = returns[quadrant_label(trained_quadrant)]
    images = [q for q in orbit if q != trained_quadrant]
    pooled = np.concatenate([returns[quadrant_label(q)] for q in images]) if images else np.zeros(0)
    return {
        "trained": trained_quadrant,
        "images": images,
        "return_trained": float(trained.mean()),
        "return_images": float(pooled.mean()) if images else None,
        "p_value": returns_p_value(pooled, trained),
    }


def evaluate_transfer(
    policy: HighLevelSAC,
    skills: SkillRun,
    envs: TaskEnvs,
    *,
    k: int,
    episodes: int = 64,
    seed: int = 0,
    trained_quadrant: int = 0,
    equivariant: bool = False,
) -> dict:
    """Per-quadrant returns of the deterministic high-level policy, and on unrestricted goals, each beside the
    REFERENCES' returns on the same episodes and the permutation p-value of the policy against random skills.

    For an equivariant π^h, acting on quadrant g·q is acting on quadrant q with the skill turned,
    π^h(g·s) = g·π^h(s): its returns on the orbit of the training quadrant measure how far the
    semi-MDP really is invariant (Theorem 2; PE-SAC skills and contacts break it a little); `orbit_test`
    asks whether they differ from the trained quadrant's, and every other quadrant carries its own
    p-value against the trained one. A plain policy has no such map, and the quadrants it never saw test
    plain generalisation.
    """
    saved = envs.quadrant
    out = {
        "method": skills.config.algo,
        "high_level": "equivariant" if equivariant else "plain",
        "k": k,
        "trained_on": quadrant_label(trained_quadrant),
        "episodes": episodes,
        "references": list(REFERENCES),
        "quadrants": {},
    }
    returns = {}
    try:
        for q in (0, 1, 2, 3, 4):
            envs.quadrant = q or None
            label = quadrant_label(q)
            r = returns[label] = evaluate(policy, skills, envs, k=k, episodes=episodes, seed=seed)
            refs = {
                name: evaluate(policy, skills, envs, k=k, episodes=episodes, seed=seed, reference=name)
                for name in REFERENCES
            }
            out["quadrants"][label] = {
                **return_summary(r),
                **{name: return_summary(v) for name, v in refs.items()},
                "p_vs_random_skill": returns_p_value(r, refs["random_skill"]),
            }
    finally:
        envs.quadrant = saved
    if trained_quadrant:
        orbit = out["orbit_of_trained_quadrant"] = quadrant_orbit(envs.symmetry, trained_quadrant)
        for q in (1, 2, 3, 4):
            if q != trained_quadrant:
                out["quadrants"][str(q)]["p_vs_trained"] = returns_p_value(
                    returns[str(q)], returns[str(trained_quadrant)]
                )
        out["orbit_test"] = orbit_test(returns, trained_quadrant, orbit)
    return out


# ---------------------------------------------------------------------------------------- the run
METRIC_FIELDS = [
    "epoch",
    "env_steps",
    "episodes",
    "return",
    "return_std",
    "eval_return",
    "sps",
    "wall_time",
    "loss/critic",
    "loss/actor",
    "loss/alpha",
    "alpha",
    "q",
    "entropy",
]


class DownstreamMetricsLog(MetricsLog):
    """The skill trainer's `MetricsLog` (a cut-short last row is left out, rows past a checkpoint dropped on
    resume, each row on disk before the checkpoint that counts it) with the downstream columns."""

    fields = METRIC_FIELDS

    def start(self) -> None:
        """A fresh metrics.csv: the header only."""
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.fields).writeheader()
        with writing(self.path):
            ckpt.atomic_write_text(self.path, buf.getvalue())


def uses_equivariant_high_level(cfg: DownstreamConfig, skills: SkillRun) -> bool:
    if cfg.high_level == "plain":
        return False
    if cfg.high_level == "equivariant" or skills.equivariant:
        if skills.space is None:
            raise UserError(
                f"an equivariant high-level policy needs GISD skills; {skills.path} is a {skills.config.algo} run"
            )
        return True
    return False


class Downstream:
    """A downstream run: the frozen skills of `cfg.run`, the task envs, the high-level SAC, its folder `out`.

    :param resume: continue the run in `out` from its newest usable checkpoint (a folder that holds no run
        yet starts one); a folder made with another config (RESUMABLE_CHANGES aside) is refused before
        the skills are loaded.
    :ivar resumed_from: the checkpoint the run continued from (None for a fresh start).
    :ivar stopped_by: the signal that stopped `train` early ("SIGINT", "SIGTERM"), else None.
    """

    def __init__(
        self, cfg: DownstreamConfig, out: Path | None = None, *, skills: SkillRun | None = None, resume: bool = False
    ):
        from gisd.training.trainer import resolve_device

        cfg.validate()
        self.cfg, self.out = cfg, Path(out) if out is not None else None
        if resume and self.out is None:
            raise UserError("--resume needs --out, the downstream folder to continue")
        self.resume = resume and self._check_resumable()
        self.task = task_named(cfg.task)
        self.device = resolve_device(cfg.device)
        self.skills = skills or load_skill_run(cfg.run, self.device)
        if self.skills.config.env != self.task.skill_env:
            raise UserError(
                f"task {cfg.task} runs on skills learnt on {self.task.skill_env}; "
                f"{self.skills.path} was trained on {self.skills.config.env}"
            )
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.envs = TaskEnvs(self.task, cfg.num_envs, cfg.goal_quadrant or None)
        if cfg.k > self.envs.horizon:
            raise UserError(f"k must be at most the episode length {self.envs.horizon}, got {cfg.k}")
        self.equivariant = uses_equivariant_high_level(cfg, self.skills)
        D = self.skills.skill_dim
        rep = self.skills.space.representation if self.equivariant else None
        actor, critic = build_high_level(self.envs.observation_space, self.envs.symmetry, D, rep, tuple(cfg.hidden))
        self.agent = HighLevelSAC(
            actor,
            critic,
            skill_dim=D,
            lr=cfg.lr,
            discount=cfg.discount,
            tau=cfg.tau,
            alpha_init=cfg.alpha_init,
            target_entropy=-cfg.target_entropy_scale * D,
            device=self.device,
        )
        self.steps_per_epoch = cfg.num_envs * self.envs.horizon
        self.epochs = math.ceil(cfg.steps / self.steps_per_epoch)
        per_epoch = cfg.num_envs * math.ceil(self.envs.horizon / cfg.k)
        self.buffer = TransitionBuffer(
            min(cfg.buffer_size, self.epochs * per_epoch), self.envs.observation_space.sample(), D
        )
        self.metrics = DownstreamMetricsLog(self.out / "metrics.csv") if self.out is not None else None
        self.epoch, self.env_steps, self.wall_time = 0, 0, 0.0
        self.resumed_from: Path | None = None
        self.stopped_by: str | None = None
        self._lock = hold(self.out, "downstream") if self.out is not None else None  # before the first write
        try:
            if self.resume:
                self._restore()
        except BaseException:
            self._lock.release(abandon=True)
            raise

    # ---------------------------------------------------------------- folder
    def _check_resumable(self) -> bool:
        """Whether `out` holds a downstream run made with this config (False: none yet); UserError if it
        holds another run, or a finished one that has no checkpoint to continue from."""
        if self.out.exists() and not self.out.is_dir():
            raise UserError(f"--resume: {self.out} is not a folder")
        cfg_path = self.out / "config.json"
        if not cfg_path.exists():
            return False
        try:
            saved = DownstreamConfig.load(cfg_path)
        except UserError as exc:
            raise UserError(f"--resume: {self.out} holds no downstream run: {exc}") from None
        diff = downstream_config_changes(self.cfg.to_dict(), saved.to_dict())
        if diff:
            raise UserError(f"--resume: {self.out} was made with another config ({diff})")
        if not ckpt.checkpoint_paths(self.out) and (self.out / "highlevel.pt").exists():
            raise UserError(
                f"--resume: {self.out} holds a finished run without checkpoints to continue from; choose another --out"
            )
        return True

    def prepare_folder(self) -> None:
        """Create the run folder (config.json, an empty metrics.csv); a resumed run updates config.json,
        where only RESUMABLE_CHANGES can differ."""
        if not self.resume and (self.out / "config.json").exists():
            raise UserError(
                f"{self.out} already holds a downstream run; pass --resume to continue it or choose another --out"
            )
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot write to {self.out}: {exc.strerror or exc}") from None
        ckpt.atomic_write_text(self.out / "config.json", json.dumps(self.cfg.to_dict(), indent=2) + "\n")
        if not self.resume:
            self.metrics.start()
            provenance.record(self.out, threads=self.cfg.torch_threads)

    def _restore(self) -> None:
        self.resumed_from = restore_newest(self.out, self._apply)
        self.metrics.truncate_after(self.epoch)
        provenance.record(self.out, resumed_at=self.env_steps, threads=self.cfg.torch_threads)

    def _apply(self, state: dict, path: Path) -> None:
        try:
            diff = downstream_config_changes(self.cfg.to_dict(), dict(state["config"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"checkpoint {path} does not fit this run (no config: {type(exc).__name__})") from None
        if diff:
            raise UserError(f"checkpoint {path} belongs to a run with another config ({diff})")
        try:
            self.agent.load_training_state(owned(state["highlevel"]))
            self.buffer.load_state_dict(state["buffer"])
            self.rng.bit_generator.state = rng_state_from(state["numpy_rng"])
            torch.set_rng_state(state["torch_rng"])
            cuda_rng = state.get("cuda_rng")
            if cuda_rng and torch.cuda.is_available() and len(cuda_rng) == torch.cuda.device_count():
                torch.cuda.set_rng_state_all(cuda_rng)
            self.epoch, self.env_steps, self.wall_time = (
                int(state["epoch"]),
                int(state["env_steps"]),
                float(state["wall_time"]),
            )
        except UserError as exc:  # the buffer's shapes
            raise UserError(f"checkpoint {path} does not fit this run ({exc})") from None
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
            raise UserError(
                f"checkpoint {path} does not fit this run ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0][:160] if str(exc) else ''})"
            ) from None

    def save_checkpoint(self) -> Path:
        """ckpt_<epoch>.pt, written atomically: everything `--resume` needs to continue exactly."""
        path = self.out / f"ckpt_{self.epoch}.pt"
        payload = {
            "highlevel": self.agent.training_state(),
            "buffer": self.buffer.state_dict(),
            "numpy_rng": rng_state_to(self.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
            "epoch": self.epoch,
            "env_steps": self.env_steps,
            "wall_time": self.wall_time,
            "config": self.cfg.to_dict(),
            "equivariant": self.equivariant,
        }
        if self.device.type == "cuda":
            payload["cuda_rng"] = torch.cuda.get_rng_state_all()
        with writing(path):
            ckpt.save_checkpoint(path, payload)
            ckpt.rotate(self.out, self.cfg.keep_checkpoints)
        return path

    def save(self) -> Path:
        """highlevel.pt, the trained policy that `load_downstream` reads."""
        path = self.out / "highlevel.pt"
        with writing(path):
            ckpt.save_checkpoint(
                path,
                {
                    "highlevel": self.agent.training_state(),
                    "config": self.cfg.to_dict(),
                    "equivariant": self.equivariant,
                    "epoch": self.epoch,
                    "env_steps": self.env_steps,
                },
            )
        return path

    # ---------------------------------------------------------------- one epoch
    def collect_epoch(self) -> SemiMDPEpisodes:
        obs = self.envs.reset(episode_seeds(self.cfg.seed * 1_000_003 + self.epoch, self.cfg.num_envs))
        ep = rollout(self.envs, self.skills, lambda o: self.agent.act(o), self.cfg.k, obs)
        self.buffer.add_episodes(ep)
        self.env_steps += self.steps_per_epoch
        return ep

    def update_epoch(self) -> dict:
        if len(self.buffer) < max(self.cfg.learning_starts, 1):
            return {}
        acc: dict[str, list] = {}
        for _ in range(self.cfg.grad_steps):
            for key, v in self.agent.update(self.buffer.sample(self.cfg.batch_size, self.rng, self.device)).items():
                acc.setdefault(key, []).append(v)
        return {key: float(torch.stack(v).mean()) for key, v in acc.items()}

    def train(self) -> dict:
        """Train until `cfg.steps`, logging to metrics.csv and TensorBoard and checkpointing, then write
        highlevel.pt; a stop signal ends it after the current epoch with a checkpoint and `stopped_by` set
        (no highlevel.pt). Returns the last row (a run with nothing left to train: the last one logged)."""
        self.prepare_folder()
        bar = _progress(self.cfg, self.epochs * self.steps_per_epoch, self.env_steps)
        last: dict = {}
        try:
            with event_writer(self.out, self.env_steps if self.resume else None) as writer, stop_signals() as sig:
                while self.epoch < self.epochs:
                    t0 = time.perf_counter()
                    ep = self.collect_epoch()
                    stats = self.update_epoch()
                    self.epoch += 1
                    row = {
                        "epoch": self.epoch,
                        "env_steps": self.env_steps,
                        "episodes": self.epoch * self.cfg.num_envs,
                        "return": float(ep.returns.mean()),
                        "return_std": float(ep.returns.std()),
                        **stats,
                    }
                    if self.epoch % self.cfg.eval_every == 0 or self.epoch == self.epochs:
                        row["eval_return"] = float(
                            evaluate(
                                self.agent,
                                self.skills,
                                self.envs,
                                k=self.cfg.k,
                                episodes=self.cfg.eval_episodes,
                                seed=10_000 + self.cfg.seed,
                            ).mean()
                        )
                    dt = time.perf_counter() - t0
                    self.wall_time += dt
                    row.update(sps=round(self.steps_per_epoch / dt, 1), wall_time=round(self.wall_time, 2))
                    if bar is not None:
                        bar.update(self.steps_per_epoch)
                        bar.set_postfix(ret=f"{row['return']:.1f}")
                    last = row
                    if end_epoch(
                        self, writer, row, sig, total_epochs=self.epochs, checkpoint_every=self.cfg.checkpoint_every
                    ):
                        break
        finally:
            if bar is not None:
                bar.close()
        if self.stopped_by is None:
            self.save()
        return last or self.last_logged_row()

    def last_logged_row(self) -> dict:
        """The last row of metrics.csv, numbers as numbers and empty cells left out ({} when there is none)."""
        rows = self.metrics.read() if self.metrics is not None and self.metrics.path.exists() else []
        out: dict = {}
        for key, v in rows[-1].items() if rows else ():
            with suppress(TypeError, ValueError):
                out[key] = int(v) if key in ("epoch", "env_steps", "episodes") else float(v)
        return out

    def transfer(self) -> dict:
        """`evaluate_transfer` of the trained policy, written to transfer.json."""
        result = evaluate_transfer(
            self.agent,
            self.skills,
            self.envs,
            k=self.cfg.k,
            episodes=self.cfg.transfer_episodes,
            seed=20_000 + self.cfg.seed,
            trained_quadrant=self.cfg.goal_quadrant,
            equivariant=self.equivariant,
        )
        if self.out is not None:
            ckpt.atomic_write_text(self.out / "transfer.json", json.dumps(result, indent=2) + "\n")
        return result

    def close(self) -> None:
        self.envs.close()
        if self._lock is not None:
            self._lock.release()


def load_downstream(folder, device: str | None = None) -> Downstream:
    """A finished downstream run (config.json and highlevel.pt in `folder`), its skills and policy restored."""
    folder = Path(folder)
    cfg = DownstreamConfig.load(folder / "config.json")
    if device is not None:
        cfg = dataclasses.replace(cfg, device=device)
    state = ckpt.load_checkpoint(folder / "highlevel.pt")
    run = Downstream(dataclasses.replace(cfg, num_envs=2, steps=1, buffer_size=1), folder)
    run.cfg = cfg
    run.agent.load_training_state(state["highlevel"])
    run.epoch, run.env_steps = int(state["epoch"]), int(state["env_steps"])
    return run


def _progress(cfg: DownstreamConfig, total: int, initial: int = 0):
    if not cfg.progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True, desc=f"downstream/{cfg.task}")
