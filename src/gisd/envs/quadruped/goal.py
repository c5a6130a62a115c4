"""QuadrupedGoal, the Quadruped's downstream task: reach one goal drawn uniformly in [-7.5, 7.5]².

`QuadrupedGoalEnv` observes {"pixels": (9, 64, 64), "goal": (x, y)}, `QuadrupedStateGoalEnv` qpos ⊕ qvel ⊕ goal
(47 numbers); both earn reward 1 for every step that ends within 1.5 of the goal. s maps the goal to (x, -y)
like the torso's (x, y), which leaves the goal distribution and the reward invariant.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from gisd.envs.quadruped.environments import EPISODE_STEPS, FRAME_STACK, QuadrupedEnv, QuadrupedStateEnv
from gisd.envs.quadruped.mirror import C2, SKILL_IRREPS, _concat, flip_pixels, quadruped_state_groups, xy_representation
from gisd.envs.quadruped.rendering import PIXEL_MEAN_TOL, PIXEL_TOL
from gisd.envs.spec import EnvSpec, register
from gisd.envs.symmetry import Symmetry
from gisd.groups import GroupElement, Representation, signed_permutation_representation

GOAL_RANGE = 7.5
GOAL_RADIUS = 1.5


class _GoalTask:
    """QuadrupedGoal's task on either observation: one goal drawn uniformly in [-7.5, 7.5]² at reset, reward 1
    for every step that ends within 1.5 of it. The state appends the goal to qpos ⊕ qvel ⊕ act, and s maps the
    goal to (x, -y) like the torso's (x, y), which leaves the goal distribution and the reward invariant."""

    def __init__(self, floor: str = "radial", render_mode: str | None = None):
        self.goal = np.zeros(2)  # before the base class validates the symmetry against get_state()
        super().__init__(floor, render_mode)

    def _goal_state_symmetry(self) -> tuple[Representation, dict[str, list[int]]]:
        """s on the state qpos ⊕ qvel ⊕ act ⊕ goal, and the state's named parts."""
        m = self.mirror
        state = signed_permutation_representation(
            C2, [_concat(m["qpos"], m["qvel"], m["act"], ([0, 1], [1, -1]))], name="quadruped_goal_state"
        )
        n = self._physics_size()
        return state, quadruped_state_groups(self.model) | {"goal": [n, n + 1]}

    def _task_reset(self) -> None:
        self.goal = self.np_random.uniform(-GOAL_RANGE, GOAL_RANGE, 2)

    def _task_step(self, info: dict) -> float:
        return float(info["distance"] <= GOAL_RADIUS)

    def _info(self) -> dict:
        xy = self.xy
        return {"xy": xy, "goal": self.goal.copy(), "distance": float(np.linalg.norm(xy - self.goal))}

    def get_state(self) -> np.ndarray:
        """qpos ⊕ qvel ⊕ act ⊕ goal (x, y)."""
        return np.concatenate([super().get_state(), self.goal])

    def set_state(self, state: np.ndarray):
        state = np.asarray(state, dtype=np.float64)
        n = self._physics_size()
        if state.shape != (n + 2,):
            raise ValueError(
                f"a QuadrupedGoal state is a vector of size {n + 2} (physics {n} + goal 2), got shape {state.shape}"
            )
        self.goal = state[n:].copy()
        return super().set_state(state[:n])


class QuadrupedGoalEnv(_GoalTask, QuadrupedEnv):
    """QuadrupedGoal: reach one goal drawn uniformly in [-7.5, 7.5]²; reward 1 for every step within 1.5 of it.

    Observation {"pixels": (9, 64, 64) uint8, "goal": (x, y) float64}; s flips the pixels and maps the goal
    to (x, -y).
    """

    def _observation_space(self) -> gym.Space:
        goal = gym.spaces.Box(-GOAL_RANGE, GOAL_RANGE, shape=(2,), dtype=np.float64)
        return gym.spaces.Dict({"pixels": self._pixel_space, "goal": goal})

    def _default_symmetry(self) -> Symmetry:
        action, _ = self._representations()
        state, groups = self._goal_state_symmetry()
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_transform=self._act_on_obs,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=groups,
            obs_tol=PIXEL_TOL,
            obs_mean_tol=PIXEL_MEAN_TOL,
        )

    @staticmethod
    def _act_on_obs(g: GroupElement, obs: dict) -> dict:
        return {"pixels": flip_pixels(g, obs["pixels"]), "goal": xy_representation().apply(g, obs["goal"])}

    def _observation(self):
        return {"pixels": super()._observation(), "goal": self.goal.copy()}

    def _reset_observation(self):
        return {"pixels": super()._reset_observation(), "goal": self.goal.copy()}


class QuadrupedStateGoalEnv(_GoalTask, QuadrupedStateEnv):
    """QuadrupedGoal on state observations: qpos ⊕ qvel ⊕ goal (x, y), 47 numbers, on which s is a signed
    permutation (the goal's (x, y) mirrored like the torso's); dynamics, goals and reward as `QuadrupedGoalEnv`.

    :param floor: "radial" (symmetric) or "xy" (METRA's floor; only matters for `render`).
    :param render_mode: None or "rgb_array" (the 64×64 mirror-plane camera).
    """

    def _observation_space(self) -> gym.Space:
        return gym.spaces.Box(-np.inf, np.inf, shape=(self.model.nq + self.model.nv + 2,), dtype=np.float64)

    def _default_symmetry(self) -> Symmetry:
        action, _ = self._representations()
        state, groups = self._goal_state_symmetry()
        m, n = self.mirror, self.model.nq + self.model.nv
        obs = signed_permutation_representation(
            C2, [_concat(m["qpos"], m["qvel"], ([0, 1], [1, -1]))], name="quadruped_goal_obs"
        )
        obs_groups = {k: v for k, v in groups.items() if k not in ("actuator state", "goal")} | {"goal": [n, n + 1]}
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_rep=obs,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=groups,
            obs_groups=obs_groups,
        )

    def _observation(self) -> np.ndarray:
        return np.concatenate([super()._observation(), self.goal])


register(
    EnvSpec(
        name="quadruped-goal",
        id="gisd/QuadrupedGoal-v0",
        entry_point="gisd.envs.quadruped:QuadrupedGoalEnv",
        horizon=EPISODE_STEPS,
        observation="pixels",
        frame_stack=FRAME_STACK,
    )
)
register(
    EnvSpec(
        name="quadruped-state-goal",
        id="gisd/QuadrupedStateGoal-v0",
        entry_point="gisd.envs.quadruped:QuadrupedStateGoalEnv",
        horizon=EPISODE_STEPS,
    )
)
