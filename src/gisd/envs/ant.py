"""MuJoCo Ant as METRA runs it (state-based, reward-free), with its exact C4 symmetry.

Model: Gymnasium's `ant.xml` (RK4, timestep 0.01), loaded with the `mujoco` bindings; frame_skip 5
(dt = 0.05 s), 200 steps per episode, no termination. The observation is METRA's 29-d vector
qpos[:15] ⊕ qvel[:14]: torso (x, y, z), torso quaternion (w, x, y, z), the 8 joint angles in qpos order
(hip_1, ankle_1, …, hip_4, ankle_4), the torso's linear velocity (world frame), its angular velocity
(body frame) and the 8 joint velocities. The full simulator state is the same 29 numbers (the motors
have no activation state).

The legs sit counter-clockwise, leg k pointing along (cos θ_k, sin θ_k) with θ_k = 45° + 90°(k-1).
A +90° turn of the world about z, followed by relabelling leg k as leg k+1, maps the robot onto itself:

    (x, y) → (-y, x),   z → z,   q → r q r⁻¹, i.e. (w, x, y, z) → (w, -y, x, z),
    hip_{k+1}' = hip_k,   ankle_{k+1}' = s_k s_{k+1} ankle_k   with s = (+, -, -, +),

because the ankle axes alternate between (-1, 1, 0) and (1, 1, 0): rotated by 90°, the axis of ankle k is
s_k s_{k+1} times the axis of ankle k+1 (their ranges [30°, 70°] and [-70°, -30°] follow the same signs).
Conjugating the quaternion (rather than left-multiplying it by the turn, whose fourth power is -1) keeps
the action linear and of order 4. Velocities transform like the coordinates they differentiate; the
free joint's angular velocity is in the body frame, whose (x, y) axes the conjugation also turns.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np

from gisd.envs.named_symmetry import NamedGenerator, NamedRepresentations, mirror, named_representations, turn
from gisd.envs.spec import EnvSpec, lazy_import, register
from gisd.envs.symmetry import Symmetry
from gisd.groups import CyclicGroup, DihedralGroup, Representation, signed_permutation_representation

mujoco = lazy_import("mujoco")  # loaded with the first model: importing gisd.envs stays light

FRAME_SKIP = 5
EPISODE_STEPS = 200
OBS_DIM = 29
RESET_QPOS_NOISE = 0.1  # qpos + U(-0.1, 0.1)
RESET_QVEL_NOISE = 0.1  # qvel + 0.1 · N(0, 1)
ANKLE_SIGNS = (1, -1, -1, 1)  # s_k: ankle k's axis is s_k R^(k-1) (-1, 1, 0), R the quarter turn about z

ANT_XML = os.path.join(os.path.dirname(gym.__file__), "envs", "mujoco", "assets", "ant.xml")

# Named slices of the 29-d observation (= the state), for the symmetry checker's reports.
ANT_OBS_GROUPS: dict[str, list[int]] = {
    "torso xy": [0, 1],
    "torso z": [2],
    "quaternion": [3, 4, 5, 6],
    "hips": [7, 9, 11, 13],
    "ankles": [8, 10, 12, 14],
    "linear velocity": [15, 16, 17],
    "angular velocity": [18, 19, 20],
    "hip velocities": [21, 23, 25, 27],
    "ankle velocities": [22, 24, 26, 28],
}


def load_ant_model() -> mujoco.MjModel:
    """A fresh MjModel of Gymnasium's ant.xml (callers may change it without affecting others)."""
    return mujoco.MjModel.from_xml_path(ANT_XML)


def ant_observation(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """METRA's observation qpos[:15] ⊕ qvel[:14]; leading batch axes are kept."""
    return np.concatenate([np.asarray(qpos)[..., :15], np.asarray(qvel)[..., :14]], axis=-1)


def ant_reset(
    model: mujoco.MjModel, rng: np.random.Generator, size: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Initial (qpos, qvel): qpos0 + U(-0.1, 0.1) and 0.1 · N(0, 1), with a leading axis of `size` if given.

    qpos0 is the model's rest pose (torso at height 0.75, all joints at 0), which is what METRA's
    `init_qpos` holds; the xml's custom "init_qpos" numeric is not used.

    Invariant under C4: the uniform cube and the isotropic Gaussian are invariant under every signed
    permutation, and qpos0 (torso at the origin, joints at zero) is a fixed point of the action.
    """
    shape = (model.nq,) if size is None else (size, model.nq)
    qpos = model.qpos0 + rng.uniform(-RESET_QPOS_NOISE, RESET_QPOS_NOISE, size=shape)
    qvel = RESET_QVEL_NOISE * rng.standard_normal(shape[:-1] + (model.nv,))
    return qpos, qvel


def quarter_turn() -> NamedGenerator:
    """The generator in names: the plane turns by 90°, leg k moves onto leg k+1, ankle k with sign s_k s_{k+1}.

    The torso's free joint turns with the plane; each motor follows its joint.
    """
    joints = {}
    for k in range(4):
        nxt = (k + 1) % 4
        joints[f"hip_{k + 1}"] = f"hip_{nxt + 1}"
        joints[f"ankle_{k + 1}"] = ("-" if ANKLE_SIGNS[k] * ANKLE_SIGNS[nxt] < 0 else "") + f"ankle_{nxt + 1}"
    return NamedGenerator(turn(90), joints=joints)


def mirror_x_axis() -> NamedGenerator:
    """The mirror y → -y in names: leg 1 ↔ leg 4 and leg 2 ↔ leg 3 (at ±45° and ±135°), each hip reversed (its
    vertical axis is a pseudovector, which the mirror reverses), each ankle kept (the mirror carries ankle k's
    axis onto its partner's). With the quarter turn it generates D4, which `gisd find-symmetry --env ant` proves.
    """
    joints = {}
    for k in range(1, 5):
        partner = 5 - k
        joints[f"hip_{k}"], joints[f"ankle_{k}"] = f"-hip_{partner}", f"ankle_{partner}"
    return NamedGenerator(mirror(0), joints=joints)


def ant_d4_symmetry(model: mujoco.MjModel | None = None) -> Symmetry:
    """The Ant's D4 symmetry: the C4 of `ant_symmetry` (the same r) and the mirror s = `mirror_x_axis()`."""
    d4 = DihedralGroup(4)
    gens = [quarter_turn(), mirror_x_axis()]
    reps = named_representations(model or load_ant_model(), d4, gens, name="ant_d4")
    return Symmetry(
        d4,
        action_rep=reps.action,
        state_rep=reps.state,
        obs_rep=reps.state,
        skill_irreps="rot1",  # D4's 2-D irrep: (x, y) itself
        xy_rep=Representation.from_generators(d4, [g.plane for g in gens], name="xy"),
        obs_groups=ANT_OBS_GROUPS,
        state_groups=ANT_OBS_GROUPS,
    )


def ant_representations(model: mujoco.MjModel | None = None) -> NamedRepresentations:
    """C4 on the state qpos ⊕ qvel (29-d, also the observation) and on the 8 actions, read off the model by name."""
    return named_representations(model or load_ant_model(), CyclicGroup(4), [quarter_turn()], name="ant")


def ant_state_representation(model: mujoco.MjModel | None = None) -> Representation:
    """C4 on the state qpos ⊕ qvel (29-d), which is also the observation."""
    return ant_representations(model).state


def ant_action_representation(model: mujoco.MjModel | None = None) -> Representation:
    """C4 on the 8 actions, in the actuator order of ant.xml (hip_4, ankle_4, hip_1, ankle_1, …)."""
    return ant_representations(model).action


def xy_representation() -> Representation:
    """The quarter turn of the plane, (x, y) → (-y, x): how torso and goal positions move."""
    return signed_permutation_representation(CyclicGroup(4), [([1, 0], [1, -1])], name="xy")


def ant_symmetry(model: mujoco.MjModel | None = None) -> Symmetry:
    """The C4 symmetry of the Ant: state and observation share one representation."""
    reps = ant_representations(model)
    state_rep = reps.state
    return Symmetry(
        CyclicGroup(4),
        action_rep=reps.action,
        state_rep=state_rep,
        obs_rep=state_rep,
        skill_irreps="rot1",
        xy_rep=xy_representation(),
        obs_groups=ANT_OBS_GROUPS,
        state_groups=ANT_OBS_GROUPS,
    )


def check_action(action, shape: tuple[int, ...]) -> np.ndarray:
    """The action as float64 of the given shape; ValueError for a wrong shape, NaN or infinity."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a)).tolist()
        raise ValueError(f"action contains NaN or infinite values at indices {bad}: {a.tolist()}")
    return a


class AntEnv(gym.Env):
    """Reward-free Ant for skill discovery; `info["xy"]` is the torso's (x, y).

    :param symmetry: the declared symmetry (default `ant_symmetry()`); validated against the spaces here.
    """

    metadata = {"render_modes": []}
    coverage_region = (-30.0, 30.0, -30.0, 30.0)  # GISD's coverage region: as far as downstream goals reach

    def __init__(self, symmetry: Symmetry | None = None):
        self.model = load_ant_model()
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * FRAME_SKIP
        low, high = self.model.actuator_ctrlrange.T
        self.action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(self._obs_dim(),), dtype=np.float64)
        self.symmetry = symmetry if symmetry is not None else self._default_symmetry()
        self.symmetry.validate(self)

    # ------------------------------------------------------------------ hooks for tasks built on the Ant
    def _obs_dim(self) -> int:
        return OBS_DIM

    def _default_symmetry(self) -> Symmetry:
        return ant_symmetry(self.model)

    def _get_obs(self) -> np.ndarray:
        return ant_observation(self.data.qpos, self.data.qvel)

    def _task_step(self, info: dict) -> float:
        """Advance the task by one step (after the physics) and return its reward; skill discovery has none."""
        return 0.0

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        qpos, qvel = ant_reset(self.model, self.np_random)
        mujoco.mj_resetData(self.model, self.data)
        self._set_physics(qpos, qvel)
        return self._get_obs(), {"xy": self.xy}

    def step(self, action):
        a = check_action(action, self.action_space.shape)
        self.data.ctrl[:] = np.clip(a, self.action_space.low, self.action_space.high)
        mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)
        info = {"xy": self.xy}
        reward = self._task_step(info)
        return self._get_obs(), reward, False, False, info

    # ------------------------------------------------------------------ SymmetricEnv
    @property
    def xy(self) -> np.ndarray:
        return self.data.qpos[:2].copy()

    def get_state(self) -> np.ndarray:
        """qpos ⊕ qvel (⊕ act, empty for the Ant's motors) as one float64 vector."""
        return np.concatenate([self.data.qpos, self.data.qvel, self.data.act]).astype(np.float64)

    def set_state(self, state: np.ndarray) -> np.ndarray:
        m = self.model
        state = np.asarray(state, dtype=np.float64)
        size = m.nq + m.nv + m.na
        if state.shape != (size,):
            raise ValueError(
                f"an Ant state is a vector of size {size} (qpos {m.nq} + qvel {m.nv} + act {m.na}), got shape {state.shape}"
            )
        self._set_physics(state[: m.nq], state[m.nq : m.nq + m.nv], state[m.nq + m.nv :])
        return self._get_obs()

    def _set_physics(self, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray | None = None) -> None:
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        if act is not None:
            self.data.act[:] = act
        # The constraint solver starts from the last step's accelerations; clearing them makes the next
        # step a function of the state alone, so that s and g·s are stepped alike.
        self.data.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, self.data)


class AntD4Env(AntEnv):
    """The same Ant declaring its whole symmetry group D4 (quarter turns and mirrors) instead of C4."""

    def _default_symmetry(self) -> Symmetry:
        return ant_d4_symmetry(self.model)


def _ant_spec(name: str, id: str, entry_point: str, **more) -> EnvSpec:
    """The Ant's spec under one declared group: the same presets, batches and coverage region."""
    return EnvSpec(
        name=name,
        id=id,
        entry_point=entry_point,
        horizon=EPISODE_STEPS,
        preset=dict(num_envs=8, grad_steps=50, steps=10_000_000, eval_every=10, checkpoint_every=10),
        metra=dict(normalize_obs="preset"),
        # METRA's code normalises Ant observations; GISD does the same with the orbit average of those statistics,
        # which keeps it exactly equivariant (docs/results/ant/README.md has the evidence and its limits)
        gisd=dict(policy="partial", irreps="rot1", normalize_obs="orbit"),
        vector="gisd.envs.vector:AntVectorEnv",
        vector_threads=True,
        coverage_region=AntEnv.coverage_region,
        **more,
    )


# The CPU-scale protocol (docs/results/ant/README.md, "The CPU-scale protocol"): METRA's networks at 2×512
# hidden units, GISD's equivariant ones at the same number of units, to 2M env steps
CPU_SCALE = dict(hidden=(512, 512), steps=2_000_000)
register(
    _ant_spec(
        "ant",
        "gisd/Ant-v0",
        "gisd.envs.ant:AntEnv",
        more_presets={
            "gisd-paper": dict(algo="gisd", policy="partial", irreps="rot1"),
            "cpu-metra": dict(algo="metra", normalize_obs="preset", **CPU_SCALE),
            "cpu-gisd": dict(algo="gisd", policy="partial", irreps="rot1", normalize_obs="orbit", **CPU_SCALE),
            "cpu-gisd-paper": dict(algo="gisd", policy="partial", irreps="rot1", **CPU_SCALE),
        },
        tasks=("ant-multigoal",),
    )
)
# The Ant under D4 (GISD's skills in D4's 2-D irrep rot1) under its own name, so that the C4 presets stay as they are
register(_ant_spec("ant-d4", "gisd/AntD4-v0", "gisd.envs.ant:AntD4Env"))
