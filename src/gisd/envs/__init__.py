"""Symmetric environments: each knows its group action, none knows anything of learning.

Short names (used by the CLI) map to Gymnasium ids registered under the `gisd/` namespace.
"""

from __future__ import annotations

import gymnasium as gym

from gisd.envs.symmetry import SymmetricEnv, Symmetry, symmetry_of

# short name -> (Gymnasium id, entry point, max episode steps)
ENVS: dict[str, tuple[str, str, int]] = {
    "ant": ("gisd/Ant-v0", "gisd.envs.ant:AntEnv", 200),
    "ant-multigoal": ("gisd/AntMultiGoals-v0", "gisd.envs.ant_multigoals:AntMultiGoalsEnv", 200),
    "quadruped": ("gisd/Quadruped-v0", "gisd.envs.quadruped:QuadrupedEnv", 200),
    "quadruped-state": ("gisd/QuadrupedState-v0", "gisd.envs.quadruped:QuadrupedStateEnv", 200),
    "quadruped-goal": ("gisd/QuadrupedGoal-v0", "gisd.envs.quadruped:QuadrupedGoalEnv", 200),
    "quadruped-state-goal": ("gisd/QuadrupedStateGoal-v0", "gisd.envs.quadruped:QuadrupedStateGoalEnv", 200),
    "arena": ("gisd/PlanarArena-v0", "gisd.envs.arena:PlanarArenaEnv", 100),
    "maze": ("gisd/BranchingMaze-v0", "gisd.envs.maze:BranchingMazeEnv", 200),
}

for _id, _entry, _steps in ENVS.values():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_entry, max_episode_steps=_steps, disable_env_checker=True)


def env_id(name: str) -> str:
    """The Gymnasium id for a short name (or an id), with a ValueError listing the valid names."""
    if name in ENVS:
        return ENVS[name][0]
    if any(name == i for i, _, _ in ENVS.values()):
        return name
    raise ValueError(f"unknown environment {name!r}; valid: {', '.join(ENVS)}")


def make(name: str, **kwargs) -> gym.Env:
    """gym.make for a short name or a gisd/ id."""
    return gym.make(env_id(name), **kwargs)


def declared(name: str, attribute: str, default=None):
    """An attribute an environment declares for evaluation (`coverage_region`, `walls`), or `default`."""
    env = make(name)
    try:
        return getattr(env.unwrapped, attribute, default)
    finally:
        env.close()


__all__ = ["ENVS", "SymmetricEnv", "Symmetry", "declared", "env_id", "make", "symmetry_of"]
