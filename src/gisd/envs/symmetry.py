"""How an environment declares its symmetry: the public API that GISD and the checker read.

An environment is group-invariant when P(g·s′ | g·s, g·a) = P(s′ | s, a) and its initial-state
distribution is invariant. It declares that by carrying a `Symmetry` (as `env.unwrapped.symmetry`)
and by implementing the `SymmetricEnv` methods `get_state` / `set_state`, which expose the full
simulator state as one flat vector so that g·s can be set and checked.

Example, for a user's own environment whose observation is (x, y, vx, vy) and whose action is a 2-D
force, symmetric under quarter turns of the plane:

    from gisd.groups import CyclicGroup, signed_permutation_representation
    from gisd.envs.symmetry import Symmetry

    C4 = CyclicGroup(4)
    # one 90° turn: (x, y) → (-y, x); coordinate 0 moves to 1, coordinate 1 moves to 0 with a minus sign
    quarter = ([1, 0, 3, 2], [1, -1, 1, -1])
    obs_rep = signed_permutation_representation(C4, [quarter])
    act_rep = signed_permutation_representation(C4, [([1, 0], [1, -1])])
    symmetry = Symmetry(C4, obs_rep=obs_rep, action_rep=act_rep, state_rep=obs_rep, skill_irreps="rot1")
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from gisd.groups import FourierSpace, GroupElement, PlanarGroup, Representation


@dataclass
class Symmetry:
    """A group acting on an environment.

    :param group: the symmetry group G.
    :param action_rep: ρ_A, how actions transform.
    :param state_rep: how the flat simulator state from `get_state()` transforms (what the checker sets).
    :param obs_rep: ρ_S on vector observations; None for observations that are not vectors (pixels).
    :param obs_transform: g·obs for observations that `obs_rep` cannot express (an image flip);
        defaults to applying `obs_rep` to the last axis.
    :param skill_irreps: the default frequency mask for GISD skills on this environment (see `parse_irreps`).
    :param xy_rep: how the (x, y) position reported in `info["xy"]` transforms (for orbit plots).
    :param obs_groups: names for sets of indices of the flattened observation ("torso xy", "ankles", …),
        so that the symmetry checker reports errors by meaning rather than by index.
    :param state_groups: the same for the state vector from `get_state()`.
    :param obs_tol: the largest observation error the checker accepts, when observations cannot match to
        machine precision (rendered pixels); None uses the checker's tolerance.
    :param obs_mean_tol: the largest mean observation error per index group the checker accepts (None: not
        checked); rendered images differ in a few edge pixels, so their mean error is the sharper test.
    """

    group: PlanarGroup
    action_rep: Representation
    state_rep: Representation
    obs_rep: Representation | None = None
    obs_transform: Callable[[GroupElement, np.ndarray], np.ndarray] | None = None
    skill_irreps: str = "rot1"
    xy_rep: Representation | None = None
    obs_groups: dict[str, Sequence[int] | slice] | None = None
    state_groups: dict[str, Sequence[int] | slice] | None = None
    obs_tol: float | None = None
    obs_mean_tol: float | None = None

    def __post_init__(self):
        for name in ("action_rep", "state_rep", "obs_rep", "xy_rep"):
            rep = getattr(self, name)
            if rep is not None and rep.group != self.group:
                raise ValueError(
                    f"Symmetry.{name} is a representation of {rep.group.name}, but the symmetry's group is {self.group.name}"
                )
        if self.obs_rep is None and self.obs_transform is None:
            raise ValueError("Symmetry needs obs_rep (vector observations) or obs_transform (any other observation)")
        FourierSpace.from_spec(self.group, self.skill_irreps)  # fail at declaration on a bad mask

    @property
    def skill_space(self) -> FourierSpace:
        return FourierSpace.from_spec(self.group, self.skill_irreps)

    def act_obs(self, g: GroupElement, obs: np.ndarray) -> np.ndarray:
        if self.obs_transform is not None:
            return self.obs_transform(g, obs)
        return self.obs_rep.apply(g, obs)

    def act_action(self, g: GroupElement, action: np.ndarray) -> np.ndarray:
        return self.action_rep.apply(g, action)

    def act_state(self, g: GroupElement, state: np.ndarray) -> np.ndarray:
        return self.state_rep.apply(g, state)

    def validate(self, env) -> None:
        """Raise ValueError, naming both sizes, when a representation does not fit the env's spaces."""
        act_dim = int(np.prod(env.action_space.shape))
        if self.action_rep.size != act_dim:
            raise ValueError(
                f"action representation has size {self.action_rep.size} but the action space has size {act_dim}"
            )
        if self.obs_rep is not None:
            obs_dim = int(np.prod(env.observation_space.shape))
            if self.obs_rep.size != obs_dim:
                raise ValueError(
                    f"observation representation has size {self.obs_rep.size} but the observation space has size {obs_dim}"
                )
            _check_groups("obs_groups", self.obs_groups, obs_dim)
        state = env.unwrapped.get_state()
        if self.state_rep.size != state.shape[-1]:
            raise ValueError(
                f"state representation has size {self.state_rep.size} but get_state() returns a vector of size {state.shape[-1]}"
            )
        _check_groups("state_groups", self.state_groups, self.state_rep.size)


def group_indices(groups: dict[str, Sequence[int] | slice] | None, size: int) -> dict[str, np.ndarray] | None:
    """Named index groups (slices or index lists) as integer arrays into a vector of `size` entries."""
    if groups is None:
        return None
    return {
        name: np.arange(size)[idx] if isinstance(idx, slice) else np.asarray(idx, dtype=np.int64)
        for name, idx in groups.items()
    }


def _check_groups(what: str, groups, size: int) -> None:
    for name, idx in (group_indices(groups, size) or {}).items():
        if idx.size == 0 or idx.min() < 0 or idx.max() >= size:
            raise ValueError(f"Symmetry.{what}[{name!r}] = {idx.tolist()} does not index a vector of size {size}")


@runtime_checkable
class SymmetricEnv(Protocol):
    """What an environment implements, beside the Gymnasium API, to declare its symmetry."""

    symmetry: Symmetry

    def get_state(self) -> np.ndarray:
        """The full simulator state as a flat float64 vector (positions, velocities, actuator and task state)."""

    def set_state(self, state: np.ndarray) -> np.ndarray:
        """Set the simulator to `state` and return the observation there."""


def symmetry_of(env) -> Symmetry | None:
    """The symmetry an environment declares, or None."""
    return getattr(env.unwrapped, "symmetry", None)
