"""Symmetric environments: each knows its group action, none knows anything of learning.

Short names (used by the CLI) map to Gymnasium ids registered under the `gisd/` namespace. A user's own
environment is named `package.module:Class` (a Gymnasium environment class whose `max_episode_steps`
gives the horizon; it is registered as `gisd-user/package.module.Class-v0` on first use) or by any
registered Gymnasium id, `package.module:Env-v0` importing the module that registers it.
"""

from __future__ import annotations

import importlib
import os
import sys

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
    """The Gymnasium id for a short name, a gisd/ id, `module:Class`, `module:Env-v0` or a registered id;
    ValueError with the reason (the valid short names, a module that does not import, a class that is not
    an environment)."""
    if name in ENVS:
        return ENVS[name][0]
    if any(name == i for i, _, _ in ENVS.values()):
        return name
    if ":" in name:
        return _user_env(name)
    if name in gym.registry:
        return name
    raise ValueError(
        f"unknown environment {name!r}; valid: {', '.join(ENVS)}, a registered Gymnasium id, or "
        f"package.module:Class for an environment of one's own"
    )


def is_user_env(name: str) -> bool:
    return name not in ENVS and not any(name == i for i, _, _ in ENVS.values())


def _user_env(name: str) -> str:
    module, _, attr = name.partition(":")
    if not module or not attr:
        raise ValueError(f"--env {name!r}: expected package.module:Class")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if os.getcwd() in sys.path or exc.name != module.split(".")[0]:
            raise ValueError(f"--env {name!r}: cannot import {module} ({exc})") from None
        sys.path.insert(0, os.getcwd())  # as `python -m` would: a module in the current folder
        return _user_env(name)
    except Exception as exc:  # the user's module fails as it imports
        raise ValueError(f"--env {name!r}: importing {module} failed ({type(exc).__name__}: {exc})") from None
    if attr in gym.registry:  # module:Env-v0, an id the module registers
        return attr
    cls = getattr(mod, attr, None)
    if cls is None:
        raise ValueError(f"--env {name!r}: {module} has no {attr}")
    if not (isinstance(cls, type) and issubclass(cls, gym.Env)):
        raise ValueError(f"--env {name!r}: {attr} is not a Gymnasium environment class (a gymnasium.Env subclass)")
    steps = getattr(cls, "max_episode_steps", None)
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"--env {name!r}: {attr} declares no max_episode_steps (its fixed horizon, an int ≥ 1)")
    gid = f"gisd-user/{module}.{attr}-v0"
    if gid not in gym.registry:
        gym.register(id=gid, entry_point=cls, max_episode_steps=steps, disable_env_checker=True)
    return gid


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


__all__ = ["ENVS", "SymmetricEnv", "Symmetry", "declared", "env_id", "is_user_env", "make", "symmetry_of"]
