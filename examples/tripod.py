"""Tripod: a planar three-legged robot with an exact C3 symmetry, as an example `gisd` environment.

The robot
---------
A triangular body moves on an infinite plane. It never turns, and its three legs point out of it
along the directions

    u_k = (cos(2πk/3), sin(2πk/3)),    k = 0, 1, 2.

Leg k has a swing angle θ_k in [-π/3, π/3], measured from u_k, so the leg points along R(θ_k) u_k,
where R(θ) is the rotation by θ. An action has two numbers per leg, each in [-1, 1]:

    action[k]      swings leg k:  θ_k ← clip(θ_k + 0.2 · action[k], -π/3, π/3)
    action[3 + k]  pushes with leg k (after the swing): a push f_k > 0 extends the leg, which moves
                   the body by -0.1 · f_k · R(θ_k) u_k; a push f_k < 0 pulls the body toward the foot.

The three pushes add up. Their directions span the plane, so the body can move in every direction:
at least 0.15 units a step in any direction with the legs straight, 0.2 along a leg, and up to 0.3
with all three legs swung parallel. The transition is deterministic and needs nothing but numpy.

State and observation
---------------------
The body position p = (x, y) is stored and observed through its projections onto the three leg
directions, q_k = p · u_k (so q_0 + q_1 + q_2 = 0 and p = (2/3) Σ_k q_k u_k). The state from
`get_state()` is the float64 vector

    [q_0, q_1, q_2, θ_0, θ_1, θ_2]

and the observation is the same vector as float32. `info["xy"]` reports the true position (x, y).
Episodes last 100 steps (`max_episode_steps`) and never terminate; the reward is always 0, since
skill discovery brings its own. A reset puts the body at the origin plus isotropic Gaussian noise
(standard deviation 0.05) and draws the leg angles i.i.d. uniformly from [-π/6, π/6].

The symmetry
------------
Turning the world by 120° about the origin maps the robot onto itself with its legs relabelled:
the leg that pointed along u_k now points along u_{k+1}. So the generator r of C3 acts by

    q_k → q_{k+1},   θ_k → θ_{k+1},   swing and push of leg k → those of leg k+1,
    (x, y) → R(2π/3) (x, y),

a cyclic permutation (no signs) of each block of three on the state, the observation and the action;
only the position in `info["xy"]` transforms by a 2-D rotation matrix (the rot1 irrep of C3), which
`Symmetry.xy_rep` accepts. The body projections carry exactly the rot1 irrep, so GISD's skills use
`skill_irreps="rot1"`. The push directions are evaluated so that a step commutes with the group
action bit for bit, and the reset distribution is invariant. The mirror y → -y would also be a
symmetry of this robot (it is not chiral); only the rotations are declared.

Using it
--------
With `examples/` on the Python path, check the declaration and train GISD skills on it:

    PYTHONPATH=examples python -c "import tripod; from gisd.envs.checker import check_symmetry; print(check_symmetry(tripod.TripodEnv()).format())"
    PYTHONPATH=examples gisd train --env tripod:TripodEnv --algo gisd

Importing the module also registers the Gymnasium id `gisd-examples/Tripod-v0` (100 steps a
episode), for `gymnasium.make("gisd-examples/Tripod-v0")`. Coverage is measured on the square
`coverage_region = (-20, 20, -20, 20)`; a straight walk along a leg reaches its edge in 100 steps.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np

from gisd.envs.symmetry import Symmetry
from gisd.groups import (
    CyclicGroup,
    Representation,
    direct_sum,
    signed_permutation_representation,
)

NUM_LEGS = 3
EPISODE_STEPS = 100
"""The fixed horizon; episodes never terminate."""
SWING = 0.2
"""Radians a leg swings per step at full action."""
MAX_ANGLE = np.pi / 3
"""The swing range of every leg: θ_k ∈ [-MAX_ANGLE, MAX_ANGLE]."""
STRIDE = 0.1
"""How far one leg's full push moves the body in one step."""
START_NOISE = 0.05
"""Standard deviation of the isotropic Gaussian start position (rotation-invariant)."""
START_ANGLE = np.pi / 6
"""Initial leg angles are i.i.d. uniform in [-START_ANGLE, START_ANGLE]."""
HALF_WIDTH = 20.0
"""Half the side of the square on which coverage is measured."""

LEG_ANGLES = 2 * np.pi * np.arange(NUM_LEGS) / NUM_LEGS
LEG_DIRECTIONS = np.stack([np.cos(LEG_ANGLES), np.sin(LEG_ANGLES)], axis=1)
"""u_k, one row per leg."""
_OFFSETS = 2 * np.pi * np.arange(NUM_LEGS) / NUM_LEGS
"""2πm/3: the angle between leg j+m and leg j, for m = 0, 1, 2."""

C3 = CyclicGroup(NUM_LEGS)


def tripod_symmetry() -> Symmetry:
    """C3 acting by relabelling the legs (k → k+1) and turning the plane by 120°."""
    # generator r: coordinate k of each block of three moves to k+1 (mod 3), signs unchanged
    legs = signed_permutation_representation(C3, [([1, 2, 0], [1, 1, 1])], name="legs")
    two_blocks = direct_sum([legs, legs], name="2×legs")
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    turn = Representation.from_generators(C3, [np.array([[c, -s], [s, c]])], name="turn_120")
    blocks = {"body projections": [0, 1, 2], "leg angles": [3, 4, 5]}
    return Symmetry(
        C3,
        action_rep=two_blocks,
        state_rep=two_blocks,
        obs_rep=two_blocks,
        skill_irreps="rot1",
        xy_rep=turn,
        obs_groups=blocks,
        state_groups=blocks,
    )


def projections_to_xy(q: np.ndarray) -> np.ndarray:
    """The position p = (2/3) Σ_k q_k u_k from its projections q (..., 3) onto the leg directions."""
    return (2.0 / 3.0) * np.asarray(q, dtype=np.float64) @ LEG_DIRECTIONS


def xy_to_projections(xy: np.ndarray) -> np.ndarray:
    """The projections q_k = p · u_k of positions (..., 2)."""
    return np.asarray(xy, dtype=np.float64) @ LEG_DIRECTIONS.T


def tripod_step(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    """One deterministic step of the state [q_0, q_1, q_2, θ_0, θ_1, θ_2] under a (6,) action.

    Body projection j moves by -STRIDE Σ_m f_{j+m} cos(θ_{j+m} + 2πm/3), the component along u_j of
    the pushes (R(θ_k) u_k · u_j = cos(θ_k + 2π(k-j)/3)). Summing over m, the offset from leg j, rather
    than over the leg index makes every coordinate the same floating-point expression of the legs
    relative to it, so relabelling the legs permutes the result exactly.
    """
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    q, theta = state[:NUM_LEGS], state[NUM_LEGS:]
    theta = np.clip(theta + SWING * a[:NUM_LEGS], -MAX_ANGLE, MAX_ANGLE)
    push = a[NUM_LEGS:]
    j = np.arange(NUM_LEGS)
    dq = np.zeros(NUM_LEGS)
    for m in range(NUM_LEGS):
        k = (j + m) % NUM_LEGS
        dq = dq + push[k] * np.cos(theta[k] + _OFFSETS[m])
    return np.concatenate([q - STRIDE * dq, theta])


class TripodEnv(gym.Env):
    """A three-legged planar robot; C3 turns the world by 120° and relabels the legs (see the module docstring).

    Observation (6,) float32: the body's projections onto the three leg directions, then the three leg
    angles. Action (6,) in [-1, 1]: three swings, then three pushes. `info["xy"]` is the position.
    """

    metadata: ClassVar[dict] = {"render_modes": []}
    max_episode_steps = EPISODE_STEPS
    """The horizon, for code that takes the class itself (`--env tripod:TripodEnv`)."""
    coverage_region = (-HALF_WIDTH, HALF_WIDTH, -HALF_WIDTH, HALF_WIDTH)
    """(xmin, xmax, ymin, ymax) of the square on which state coverage is counted."""

    def __init__(self):
        inf = np.full(NUM_LEGS, np.inf, dtype=np.float32)
        angle = np.full(NUM_LEGS, MAX_ANGLE, dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            np.concatenate([-inf, -angle]), np.concatenate([inf, angle]), dtype=np.float32
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2 * NUM_LEGS,), dtype=np.float32)
        self._state = np.zeros(2 * NUM_LEGS)
        self.symmetry = tripod_symmetry()
        self.symmetry.validate(self)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        xy = self.np_random.normal(scale=START_NOISE, size=2)
        theta = self.np_random.uniform(-START_ANGLE, START_ANGLE, size=NUM_LEGS)
        self._state = np.concatenate([xy_to_projections(xy), theta])
        return self._obs(), self._info()

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2 * NUM_LEGS,):
            raise ValueError(f"tripod action must have shape ({2 * NUM_LEGS},), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"tripod action contains NaN or infinite values: {action.tolist()}")
        self._state = tripod_step(self._state, action)
        return self._obs(), 0.0, False, False, self._info()

    # ------------------------------------------------------------------ state access for the symmetry checker
    def get_state(self) -> np.ndarray:
        """[q_0, q_1, q_2, θ_0, θ_1, θ_2] as float64."""
        return self._state.copy()

    def set_state(self, state: np.ndarray) -> np.ndarray:
        """Set the state and return the observation there.

        Only the part of q with q_0 + q_1 + q_2 = 0 is a position: the mean of q is removed (summed in
        sorted order, so that relabelling the legs permutes the result exactly). Leg angles are clipped
        to their range [-π/3, π/3].
        """
        s = np.array(state, dtype=np.float64)
        if s.shape != (2 * NUM_LEGS,):
            raise ValueError(f"tripod state must have shape ({2 * NUM_LEGS},), got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"tripod state must be finite, got {s.tolist()}")
        q = s[:NUM_LEGS]
        q = q - np.sort(q).sum() / NUM_LEGS
        theta = np.clip(s[NUM_LEGS:], -MAX_ANGLE, MAX_ANGLE)
        self._state = np.concatenate([q, theta])
        return self._obs()

    @property
    def xy(self) -> np.ndarray:
        """The body position (x, y)."""
        return projections_to_xy(self._state[:NUM_LEGS])

    def _obs(self) -> np.ndarray:
        return self._state.astype(np.float32)

    def _info(self) -> dict:
        return {"xy": self.xy}


if "gisd-examples/Tripod-v0" not in gym.registry:
    gym.register("gisd-examples/Tripod-v0", entry_point=TripodEnv, max_episode_steps=EPISODE_STEPS)
