"""Downstream tasks: which skills each runs on, what the skill policy and the high level see, where the goals
lie, and goals restricted to one quadrant, which the group maps onto the others.

    envs = TaskEnvs(TASKS["ant-multigoal"], num_envs=8, quadrant=1)   # goals in x > 0, y > 0 only
    obs = envs.reset(episode_seeds(0, 8))
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from gisd.envs import make, symmetry_of
from gisd.envs.ant import OBS_DIM as ANT_OBS_DIM
from gisd.envs.symmetry import Symmetry
from gisd.errors import UserError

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

    def restrict_to_quadrant(self, env, quadrant: int) -> None:
        """Move the episode's goals into `quadrant`: every goal's offset from the previous one (from the start,
        for the first) gets the quadrant's signs. Each coordinate of these tasks' offsets is uniform on a
        symmetric interval, so |offset| with those signs is uniform on the quadrant's square."""
        origin = self.goal_origin(env)
        offsets = np.diff(np.vstack([origin, self.goals(env)]), axis=0)
        self.set_goals(env, origin + np.cumsum(np.abs(offsets) * QUADRANT_SIGNS[quadrant], axis=0))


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


class MazeGoalTask(Task):
    """MazeGoal (`gisd.envs.maze_goal`): the skill policy sees the position, the high level also the goal, one
    of the 32 dead ends. The maze is chiral, so a goal is moved into another quadrant by quarter turns (the
    maze's own symmetry), not by flipping signs: each quadrant holds 8 dead ends, the turns of one another's."""

    name, skill_env = "maze-goal", "maze"

    def skill_obs(self, obs):
        return obs[..., :2]

    def goals(self, env):
        return env.goal[None].copy()

    def set_goals(self, env, goals):
        env.set_goal(np.asarray(goals, dtype=np.float64)[0])

    def goal_origin(self, env):
        return np.zeros(2)

    def current_goal(self, env):
        return env.goal.copy()

    def with_goal(self, obs, goal):
        out = np.array(obs, copy=True)
        out[..., 2:] = goal
        return out

    def restrict_to_quadrant(self, env, quadrant: int) -> None:
        goal = env.goal
        turns = (quadrant - quadrant_of(goal)) % 4  # a quarter turn maps quadrant q to q + 1
        for _ in range(turns):
            goal = np.array([-goal[1], goal[0]])
        env.set_goal(goal)


TASKS: dict[str, Task] = {
    t.name: t for t in (AntMultiGoalTask(), QuadrupedGoalTask(), QuadrupedStateGoalTask(), MazeGoalTask())
}


def task_named(name: str) -> Task:
    if name not in TASKS:
        raise UserError(f"unknown downstream task {name!r}; valid: {', '.join(TASKS)}")
    return TASKS[name]


class GoalQuadrant(gym.Wrapper):
    """Goals restricted to one quadrant (`Task.restrict_to_quadrant`), so that the group (a quarter turn, a
    mirror for C2) maps the task of one quadrant onto the task of another. `quadrant=None` leaves the task as
    it is."""

    def __init__(self, env: gym.Env, task: Task, quadrant: int | None = None):
        super().__init__(env)
        self.task = task
        self.quadrant = quadrant

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.quadrant is None:
            return obs, info
        u, task = self.env.unwrapped, self.task
        task.restrict_to_quadrant(u, self.quadrant)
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


def quadrant_label(q: int) -> str:
    return "all" if not q else str(q)


def quadrant_orbit(symmetry: Symmetry | None, quadrant: int) -> list[int]:
    """The quadrants g·(quadrant) for g in G: where the task of `quadrant`, turned or mirrored, lands."""
    if symmetry is None or symmetry.xy_rep is None:
        return [quadrant]
    signs = np.asarray(QUADRANT_SIGNS[quadrant])
    return sorted({quadrant_of(symmetry.xy_rep.apply(g, signs)) for g in symmetry.group})


def act_on_task_obs(symmetry: Symmetry, g, obs):
    """g·s for a batch of task observations (numpy), by the task's declared action."""
    if isinstance(obs, dict):
        return stack_obs([symmetry.act_obs(g, take_obs(obs, i)) for i in range(len(obs["goal"]))])
    return symmetry.act_obs(g, obs)
