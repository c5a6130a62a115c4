"""The Quadruped's skill-discovery environments: one dynamics, seen in pixels or in its state.

Control: dm_control's control step is 4 physics steps (0.02 s); with METRA's action repeat 2 one env step
is 8 physics steps (0.04 s), 200 steps an episode (set by the registration), no termination, reward 0.
The 12 actions lie in [-1, 1] and map affinely onto each actuator's `ctrlrange` (as URLB/METRA's action
scaling does); out-of-range actions are clipped, NaN or infinite ones raise ValueError.
Every episode starts upright at the origin facing +x, the 16 leg joints offset by U(-0.1, 0.1) rad, at
the lowest height without contacts (dm_control's search in 1 cm steps); that distribution is invariant
under the mirror because the pose facing +x is its own mirror image and i.i.d. symmetric joint noise is
invariant under every signed permutation. (dm_control's tasks draw a uniformly random orientation, also
invariant, but mostly upside down or sideways; METRA starts facing +x.)

Observations: `QuadrupedEnv` returns the last 3 rendered 64×64 RGB frames, channel-first as (9, 64, 64)
uint8 (oldest frame first); s acts on them by flipping the width (last) axis. `QuadrupedStateEnv` has the
same dynamics and returns qpos ⊕ qvel (45 numbers), on which s is a signed permutation.
The goal tasks built on them are in `gisd.envs.quadruped.goal`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from gisd.envs.quadruped.mirror import (
    C2,
    SKILL_IRREPS,
    _concat,
    flip_pixels,
    quadruped_state_groups,
    sagittal_mirror,
    xy_representation,
)
from gisd.envs.quadruped.model import IMAGE_SIZE, build_model
from gisd.envs.quadruped.rendering import PIXEL_MEAN_TOL, PIXEL_TOL, MirrorCamera
from gisd.envs.spec import EnvSpec, lazy_import, register
from gisd.envs.symmetry import Symmetry
from gisd.groups import Representation, signed_permutation_representation

mujoco = lazy_import("mujoco")  # loaded with the first model: importing gisd.envs stays light

CONTROL_SUBSTEPS = 4  # dm_control's control timestep 0.02 s over the physics timestep 0.005 s
ACTION_REPEAT = 2
EPISODE_STEPS = 200
FRAME_STACK = 3
RESET_JOINT_NOISE = 0.1  # hinge joints + U(-0.1, 0.1) rad


class _QuadrupedBase(gym.Env):
    """Dynamics, reset and symmetry shared by the Quadruped environments; subclasses choose the observation."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / (0.005 * CONTROL_SUBSTEPS * ACTION_REPEAT)))}

    def __init__(self, floor: str = "radial", render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be one of {[None, *self.metadata['render_modes']]}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.model = build_model(floor)
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * CONTROL_SUBSTEPS * ACTION_REPEAT
        self.mirror = sagittal_mirror(self.model)
        self._ctrl_mid = self.model.actuator_ctrlrange.mean(axis=1)
        self._ctrl_half = np.diff(self.model.actuator_ctrlrange, axis=1)[:, 0] / 2
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.observation_space = self._observation_space()
        self._camera: MirrorCamera | None = None
        self.symmetry = self._default_symmetry()
        self.symmetry.validate(self)

    # ------------------------------------------------------------------ symmetry
    def _representations(self) -> tuple[Representation, Representation]:
        """s on actions and on the state qpos ⊕ qvel ⊕ act."""
        m = self.mirror
        action = signed_permutation_representation(C2, [m["ctrl"]], name="quadruped_action")
        state = signed_permutation_representation(C2, [_concat(m["qpos"], m["qvel"], m["act"])], name="quadruped_state")
        return action, state

    # ------------------------------------------------------------------ hooks
    def _observation_space(self) -> gym.Space:
        raise NotImplementedError

    def _default_symmetry(self) -> Symmetry:
        raise NotImplementedError

    def _observation(self):
        raise NotImplementedError

    def _reset_observation(self):
        return self._observation()

    def _task_reset(self) -> None:
        """Draw the task's own state (none for skill discovery)."""

    def _task_step(self, info: dict) -> float:
        return 0.0

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        qpos = self.model.qpos0.copy()
        qpos[7:] += self.np_random.uniform(-RESET_JOINT_NOISE, RESET_JOINT_NOISE, self.model.nq - 7)
        qpos[2] = self._lowest_free_height(qpos)
        self._set_physics(qpos, np.zeros(self.model.nv), np.zeros(self.model.na))
        self._task_reset()
        return self._reset_observation(), self._info()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(
                f"action contains NaN or infinite values at indices {np.flatnonzero(~np.isfinite(a)).tolist()}"
            )
        self.data.ctrl[:] = self._ctrl_mid + self._ctrl_half * np.clip(a, -1.0, 1.0)
        mujoco.mj_step(self.model, self.data, nstep=CONTROL_SUBSTEPS * ACTION_REPEAT)
        info = self._info()
        reward = self._task_step(info)
        return self._observation(), reward, False, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        return self._frame()

    def close(self):
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def _frame(self) -> np.ndarray:
        if self._camera is None:
            self._camera = MirrorCamera(self.model)
        return self._camera.render(self.data)

    def _info(self) -> dict:
        return {"xy": self.xy}

    def _lowest_free_height(self, qpos: np.ndarray) -> float:
        """dm_control's start: raise the torso in 1 cm steps from z = 0 until nothing touches."""
        for z in np.arange(0.0, 2.0, 0.01):
            self.data.qpos[:] = qpos
            self.data.qpos[2] = z
            mujoco.mj_forward(self.model, self.data)
            if self.data.ncon == 0:
                return float(z)
        raise RuntimeError("no contact-free height below 2 m for the initial pose")

    # ------------------------------------------------------------------ SymmetricEnv
    @property
    def xy(self) -> np.ndarray:
        return self.data.qpos[:2].copy()

    def get_state(self) -> np.ndarray:
        """qpos ⊕ qvel ⊕ act (23 + 22 + 12) as one float64 vector."""
        return np.concatenate([self.data.qpos, self.data.qvel, self.data.act]).astype(np.float64)

    def _physics_size(self) -> int:
        return self.model.nq + self.model.nv + self.model.na

    def set_state(self, state: np.ndarray):
        """Set qpos ⊕ qvel ⊕ act and return the observation there (a pixel stack is filled with that one frame)."""
        state = np.asarray(state, dtype=np.float64)
        m = self.model
        if state.shape != (self._physics_size(),):
            raise ValueError(
                f"a Quadruped state is a vector of size {self._physics_size()} "
                f"(qpos {m.nq} + qvel {m.nv} + act {m.na}), got shape {state.shape}"
            )
        self._set_physics(state[: m.nq], state[m.nq : m.nq + m.nv], state[m.nq + m.nv :])
        return self._reset_observation()

    def _set_physics(self, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        self.data.act[:] = act
        # The constraint solver starts from the last step's accelerations; clearing them makes the next
        # step a function of the state alone, so that s and g·s are stepped alike.
        self.data.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, self.data)


class QuadrupedStateEnv(_QuadrupedBase):
    """The Quadruped with the proprioceptive observation qpos ⊕ qvel (45-d): fast, for tests and state-based runs.

    :param floor: "radial" (symmetric) or "xy" (METRA's floor; only matters for `render`).
    :param render_mode: None or "rgb_array" (the 64×64 mirror-plane camera).
    """

    def _observation_space(self) -> gym.Space:
        return gym.spaces.Box(-np.inf, np.inf, shape=(self.model.nq + self.model.nv,), dtype=np.float64)

    def _default_symmetry(self) -> Symmetry:
        action, state = self._representations()
        obs = signed_permutation_representation(
            C2, [_concat(self.mirror["qpos"], self.mirror["qvel"])], name="quadruped_obs"
        )
        groups = quadruped_state_groups(self.model)
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_rep=obs,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=groups,
            obs_groups={k: v for k, v in groups.items() if k != "actuator state"},
        )

    def _observation(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel])


class QuadrupedEnv(_QuadrupedBase):
    """The pixel Quadruped of METRA's benchmark with a radial floor: observations (9, 64, 64) uint8.

    The observation stacks the frames rendered after the last 3 steps, oldest first, RGB within each;
    after `reset` and `set_state` all 3 are the current frame.

    :param floor: "radial" (mirror-symmetric, the default) or "xy" (METRA's floor, which breaks the mirror).
    :param render_mode: None or "rgb_array" (the newest frame, (64, 64, 3)).
    """

    _pixel_space = gym.spaces.Box(0, 255, shape=(3 * FRAME_STACK, IMAGE_SIZE, IMAGE_SIZE), dtype=np.uint8)

    def __init__(self, floor: str = "radial", render_mode: str | None = None):
        self._frames = np.zeros(self._pixel_space.shape, dtype=np.uint8)
        super().__init__(floor, render_mode)

    def _observation_space(self) -> gym.Space:
        return self._pixel_space

    def _default_symmetry(self) -> Symmetry:
        action, state = self._representations()
        return Symmetry(
            C2,
            action_rep=action,
            state_rep=state,
            obs_transform=flip_pixels,
            skill_irreps=SKILL_IRREPS,
            xy_rep=xy_representation(),
            state_groups=quadruped_state_groups(self.model),
            obs_tol=PIXEL_TOL,
            obs_mean_tol=PIXEL_MEAN_TOL,
        )

    def _pixels(self, fill: bool) -> np.ndarray:
        frame = self._frame().transpose(2, 0, 1)
        if fill:
            self._frames[:] = np.tile(frame, (FRAME_STACK, 1, 1))
        else:
            self._frames = np.concatenate([self._frames[3:], frame])
        return self._frames.copy()

    def _observation(self):
        return self._pixels(fill=False)

    def _reset_observation(self):
        return self._pixels(fill=True)


register(
    EnvSpec(
        name="quadruped",
        id="gisd/Quadruped-v0",
        entry_point="gisd.envs.quadruped:QuadrupedEnv",
        horizon=EPISODE_STEPS,
        preset=dict(num_envs=8, grad_steps=200, buffer_size=300_000, skill_dim=4, steps=6_000_000, eval_every=50),
        gisd=dict(policy="equivariant", irreps=SKILL_IRREPS),
        observation="pixels",
        frame_stack=FRAME_STACK,
        tasks=("quadruped-goal",),
    )
)
# The Quadruped on its 45 proprioceptive numbers: the pixel setting's skills (D = 4) and METRA's state-based update
# ratio, with networks a CPU trains in hours. One torch thread: 256-wide updates gain little from a second, and on
# cores shared with other runs two threads were 5-30x slower.
register(
    EnvSpec(
        name="quadruped-state",
        id="gisd/QuadrupedState-v0",
        entry_point="gisd.envs.quadruped:QuadrupedStateEnv",
        horizon=EPISODE_STEPS,
        preset=dict(
            num_envs=8,
            grad_steps=50,
            skill_dim=4,
            hidden=(256, 256),
            steps=2_000_000,
            eval_every=10,
            checkpoint_every=10,
            threads=1,
        ),
        gisd=dict(policy="equivariant", irreps=SKILL_IRREPS),
        tasks=("quadruped-state-goal",),
    )
)
