"""AntMultiGoals, METRA's downstream task: reach four goals in turn, 50 steps each.

The first goal is uniform in [-7.5, 7.5]² around the Ant's start, each next one uniform in [-7.5, 7.5]²
around the previous goal. Every step that ends within distance 3 of the current goal earns +1. The
observation is the Ant's 29-d vector followed by the current goal's (x, y).

The goals do not depend on what the Ant does, so all four are drawn at reset and kept in the state
(get_state = Ant state ⊕ the four goals ⊕ the step count): steps are then deterministic functions of the
state, and the task is C4-invariant because the square [-7.5, 7.5]² is, the goals turn like the torso's
(x, y), and the reward depends only on the distance between the two.
"""

from __future__ import annotations

import numpy as np

from gisd.envs.ant import ANT_OBS_GROUPS, EPISODE_STEPS, OBS_DIM, AntEnv, ant_symmetry, xy_representation
from gisd.envs.spec import EnvSpec, register
from gisd.envs.symmetry import Symmetry
from gisd.groups import CyclicGroup, direct_sum

NUM_GOALS = 4
STEPS_PER_GOAL = EPISODE_STEPS // NUM_GOALS  # 50
GOAL_RANGE = 7.5  # each goal is uniform in [-7.5, 7.5]² around the previous one (the start, for the first)
SUCCESS_RADIUS = 3.0

MULTIGOAL_OBS_GROUPS = {**ANT_OBS_GROUPS, "goal xy": [OBS_DIM, OBS_DIM + 1]}


def sample_goals(start_xy: np.ndarray, rng: np.random.Generator, num_goals: int = NUM_GOALS) -> np.ndarray:
    """(num_goals, 2) goals: a random walk from `start_xy` with steps uniform in [-GOAL_RANGE, GOAL_RANGE]²."""
    steps = rng.uniform(-GOAL_RANGE, GOAL_RANGE, size=(num_goals, 2))
    return np.asarray(start_xy, dtype=np.float64) + np.cumsum(steps, axis=0)


def goal_index(step: int) -> int:
    """Which goal is current after `step` low-level steps (the last one stays current past the episode)."""
    return min(int(step) // STEPS_PER_GOAL, NUM_GOALS - 1)


def goal_reward(xy: np.ndarray, goal: np.ndarray) -> float:
    """+1 when the torso is within SUCCESS_RADIUS of the goal, else 0."""
    return float(np.linalg.norm(np.asarray(xy) - np.asarray(goal)) <= SUCCESS_RADIUS)


def multigoal_symmetry(ant: Symmetry | None = None) -> Symmetry:
    """The Ant's C4 symmetry extended to the goal: every goal's (x, y) turns like the torso's."""
    ant = ant or ant_symmetry()
    C4 = CyclicGroup(4)
    xy = xy_representation()
    trivial = C4.trivial_representation()
    state_rep = direct_sum([ant.state_rep] + [xy] * NUM_GOALS + [trivial], name="ant_multigoal_state")
    n = ant.state_rep.size
    state_groups = {**ANT_OBS_GROUPS, "goals": list(range(n, n + 2 * NUM_GOALS)), "step": [n + 2 * NUM_GOALS]}
    return Symmetry(
        C4,
        action_rep=ant.action_rep,
        state_rep=state_rep,
        obs_rep=direct_sum([ant.obs_rep, xy], name="ant_multigoal_obs"),
        skill_irreps=ant.skill_irreps,
        xy_rep=xy,
        obs_groups=MULTIGOAL_OBS_GROUPS,
        state_groups=state_groups,
    )


class AntMultiGoalsEnv(AntEnv):
    """The Ant with four successive goals; `info` adds "goal", "goal_index" and "success"."""

    def __init__(self, symmetry: Symmetry | None = None):
        self.goals = np.zeros((NUM_GOALS, 2))
        self.steps = 0
        super().__init__(symmetry=symmetry)

    def _obs_dim(self) -> int:
        return OBS_DIM + 2

    def _default_symmetry(self) -> Symmetry:
        return multigoal_symmetry(ant_symmetry(self.model))

    @property
    def goal(self) -> np.ndarray:
        return self.goals[goal_index(self.steps)]

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([super()._get_obs(), self.goal])

    def _task_step(self, info: dict) -> float:
        # the step just taken is scored against the goal that was current during it
        goal = self.goals[goal_index(self.steps)]
        reward = goal_reward(info["xy"], goal)
        info.update(goal=goal.copy(), goal_index=goal_index(self.steps), success=bool(reward))
        self.steps += 1
        return reward

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self.goals = sample_goals(self.xy, self.np_random)
        self.steps = 0
        info.update(goal=self.goal.copy(), goal_index=0)
        return self._get_obs(), info

    def get_state(self) -> np.ndarray:
        return np.concatenate([super().get_state(), self.goals.ravel(), [float(self.steps)]])

    def set_state(self, state: np.ndarray) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        task = 2 * NUM_GOALS + 1
        size = self.model.nq + self.model.nv + self.model.na + task
        if state.shape != (size,):
            raise ValueError(
                f"an AntMultiGoals state is a vector of size {size} (Ant state ⊕ {NUM_GOALS} goals ⊕ step), got shape {state.shape}"
            )
        self.goals = state[-task:-1].reshape(NUM_GOALS, 2).copy()
        self.steps = int(round(state[-1]))
        return super().set_state(state[:-task])


register(
    EnvSpec(
        name="ant-multigoal",
        id="gisd/AntMultiGoals-v0",
        entry_point="gisd.envs.ant_multigoals:AntMultiGoalsEnv",
        horizon=EPISODE_STEPS,
        coverage_region=AntMultiGoalsEnv.coverage_region,
    )
)
