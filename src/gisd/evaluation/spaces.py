"""The observation and action spaces of a registered environment, and whether a run can act in another one."""

from __future__ import annotations

import numpy as np

from gisd.envs import make, symmetry_of
from gisd.errors import UserError


def spaces_of(env_name: str):
    """(observation shape, action dimension, symmetry) of a registered environment, from one instance."""
    try:
        env = make(env_name)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        return env.observation_space.shape, int(np.prod(env.action_space.shape)), symmetry_of(env)
    finally:
        env.close()


def check_same_spaces(trained_on: str, env_name: str) -> None:
    """UserError when an agent trained on `trained_on` cannot act in `env_name` (other observation or action shapes)."""
    if env_name == trained_on:
        return
    (obs_a, act_a, _), (obs_b, act_b, _) = spaces_of(trained_on), spaces_of(env_name)
    if obs_a != obs_b or act_a != act_b:
        raise UserError(
            f"environment mismatch: the run was trained on {trained_on} (observation {obs_a}, {act_a} actions), "
            f"which {env_name} does not match (observation {obs_b}, {act_b} actions)"
        )
