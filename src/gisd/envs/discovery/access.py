"""What the search needs of an environment: its MuJoCo model and data, and the state qpos ⊕ qvel ⊕ act through
`get_state` / `set_state`. Gymnasium's own MuJoCo environments have the model but no `get_state`;
`MujocoStateAccess` gives them one (the written declarations mix it in), `StateAccess` wraps an instance.
"""

from __future__ import annotations

import numpy as np

from gisd.envs.spec import lazy_import

mujoco = lazy_import("mujoco")


def mujoco_get_state(env) -> np.ndarray:
    d = env.unwrapped.data
    return np.concatenate([d.qpos, d.qvel, d.act]).astype(np.float64)


def mujoco_set_state(env, state: np.ndarray):
    """Set qpos ⊕ qvel ⊕ act, with the solver's warm start cleared, the controls zeroed (a state carries none, and
    observations of actuator forces read them) and the contact forces computed, so that both the next step and
    the observation are functions of the state alone; returns the observation."""
    base = env.unwrapped
    m, d = base.model, base.data
    state = np.asarray(state, dtype=np.float64)
    if state.shape != (m.nq + m.nv + m.na,):
        raise ValueError(f"a state is a vector of size {m.nq + m.nv + m.na} (qpos ⊕ qvel ⊕ act), got {state.shape}")
    d.qpos[:], d.qvel[:], d.act[:] = state[: m.nq], state[m.nq : m.nq + m.nv], state[m.nq + m.nv :]
    d.qacc_warmstart[:] = 0.0
    d.ctrl[:] = 0.0
    mujoco.mj_forward(m, d)
    mujoco.mj_rnePostConstraint(m, d)  # cfrc_ext, which Gymnasium's steps compute and some observations read
    return base._get_obs()


class MujocoStateAccess:
    """Mix in before a Gymnasium `MujocoEnv` subclass to give it the state access a `Symmetry` needs."""

    def get_state(self) -> np.ndarray:
        """qpos ⊕ qvel ⊕ act as one float64 vector."""
        return mujoco_get_state(self)

    def set_state(self, state: np.ndarray):
        """Set qpos ⊕ qvel ⊕ act and return the observation there."""
        return mujoco_set_state(self, state)


class StateAccess:
    """An environment seen by the checker: its own reset and step, and state access where it has none."""

    def __init__(self, env):
        self.env = env
        self.base = env.unwrapped
        self.unwrapped = self
        self.spec = env.spec
        self.action_space, self.observation_space = env.action_space, env.observation_space
        self.symmetry = None
        self.native = callable(getattr(self.base, "get_state", None)) and callable(
            getattr(self.base, "set_state", None)
        )

    @property
    def model(self):
        return self.base.model

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.base.reset(seed=seed, options=options)

    def step(self, action):
        return self.base.step(action)

    def get_state(self) -> np.ndarray:
        return np.asarray(self.base.get_state(), dtype=np.float64) if self.native else mujoco_get_state(self.base)

    def set_state(self, state: np.ndarray):
        return self.base.set_state(state) if self.native else mujoco_set_state(self.base, state)


def access(env) -> StateAccess:
    """`env` as the search reads it; ValueError naming what is missing (a MuJoCo model, state access, a state
    laid out as qpos ⊕ qvel ⊕ act, one action per actuator)."""
    base = env.unwrapped
    name = getattr(env.spec, "id", None) or type(base).__name__
    if not isinstance(getattr(base, "model", None), mujoco.MjModel) or not isinstance(
        getattr(base, "data", None), mujoco.MjData
    ):
        raise ValueError(
            f"{name} has no MuJoCo model: find-symmetry needs env.unwrapped.model (mujoco.MjModel) and .data (mujoco.MjData)"
        )
    out = StateAccess(env)
    if not out.native and not callable(getattr(base, "_get_obs", None)):
        raise ValueError(
            f"{name} has no get_state()/set_state(): find-symmetry needs both (the state as qpos ⊕ qvel ⊕ act), "
            "or a Gymnasium MujocoEnv whose _get_obs() gives the observation"
        )
    env.reset(seed=0)
    m, d = base.model, base.data
    state = out.get_state()
    expected = np.concatenate([d.qpos, d.qvel, d.act])
    if state.shape != expected.shape or not np.array_equal(state, expected):
        raise ValueError(
            f"{name}: get_state() returns {state.size} numbers that are not qpos ⊕ qvel ⊕ act "
            f"({m.nq} + {m.nv} + {m.na}); find-symmetry maps only the simulator's own state"
        )
    if env.action_space.shape != (m.nu,):
        raise ValueError(f"{name}: the action space {env.action_space.shape} is not one number per actuator ({m.nu})")
    return out
