"""Symmetric environments: each knows its group action, none knows anything of learning.

Every environment is one module that ends by registering its `EnvSpec` (`gisd.envs.spec`): the short name
the CLI uses, the Gymnasium id under the `gisd/` namespace, the horizon, the presets, the batched back-end
and what evaluation reads. This package imports the built-in modules (`BUILTIN`), so that their specs are
in `SPECS` and their ids in Gymnasium's registry. A user's own environment is named `package.module:Class`
(a Gymnasium environment class whose `max_episode_steps` gives the horizon; it is registered as
`gisd-user/package.module.Class-v0` on first use) or by any registered Gymnasium id, `package.module:Env-v0`
importing the module that registers it.
"""

from __future__ import annotations

import importlib

import gymnasium as gym

from gisd.envs.spec import DECLARED, SPECS, EnvSpec, env_id, is_user_env, register, spec_of
from gisd.envs.symmetry import SymmetricEnv, Symmetry, symmetry_of

BUILTIN = ("ant", "ant_multigoals", "quadruped", "arena", "maze", "maze_variants", "maze_goal")
"""The modules of gisd.envs that register environments, in the order their short names are listed."""
for _module in BUILTIN:
    importlib.import_module(f"gisd.envs.{_module}")


def make(name: str, **kwargs) -> gym.Env:
    """gym.make for a short name, a spec's id or a user's environment (see `env_id`)."""
    return gym.make(env_id(name), **kwargs)


def declared(name: str, attribute: str, default=None):
    """What an environment declares for evaluation (one of `DECLARED`: `coverage_region`, `walls`, `dead_ends`,
    `scripted_waypoints`), read from its spec, or `default` where it declares nothing."""
    if attribute not in DECLARED:
        raise ValueError(f"{attribute!r} is not declared by environments; valid: {', '.join(DECLARED)}")
    value = getattr(spec_of(name), attribute)
    return default if value is None else value


__all__ = [
    "DECLARED",
    "SPECS",
    "EnvSpec",
    "SymmetricEnv",
    "Symmetry",
    "declared",
    "env_id",
    "is_user_env",
    "make",
    "register",
    "spec_of",
    "symmetry_of",
]
