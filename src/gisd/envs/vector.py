"""N copies of an environment stepped as one batch: how the training loop collects skill episodes.

Skill-discovery episodes never terminate, so the N environments share one fixed horizon and reset
together; a step takes actions (N, A) and returns observations (N, ...) and info["xy"] (N, 2).

    venv = make_vector("ant", 8, seed=0)
    obs, info = venv.reset()
    for _ in range(venv.max_episode_steps):
        obs, info = venv.step(policy(obs))

Three back-ends sit behind that interface, chosen by the environment's spec (`EnvSpec.vector`):
    * the arena and the maze, natively batched in numpy (`gisd.envs.arena.point_mass_move` moves all N
      points at once),
    * the Ant, one MjData per environment stepped by a pool of threads (MuJoCo releases the GIL in
      mj_step); each MjData is stepped exactly as `AntEnv.step` steps its own, so the batch reproduces
      the single environment bit for bit,
    * any other environment, as a loop over N Gymnasium environments.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from concurrent.futures import ThreadPoolExecutor

import gymnasium as gym
import mujoco
import numpy as np

from gisd.envs import SPECS, spec_of, symmetry_of
from gisd.envs.ant import FRAME_SKIP, ant_observation, ant_reset
from gisd.envs.arena import check_point_state, initial_positions, point_mass_move
from gisd.envs.symmetry import Symmetry


def usable_cores() -> int:
    """The CPU cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


class VectorEnv(ABC):
    """N environments with one fixed horizon, reset and stepped together.

    :ivar num_envs: N.
    :ivar single_observation_space, single_action_space: the spaces of one environment.
    :ivar symmetry: the symmetry one environment declares (None if it declares none).
    :ivar max_episode_steps: the horizon; stepping past it without a reset raises RuntimeError.
    :ivar elapsed_steps: steps since the last reset (None before the first).
    """

    def __init__(self, template: gym.Env, num_envs: int, seed: int | None):
        self.num_envs = _check_num_envs(num_envs)
        self.single_observation_space = template.observation_space
        self.single_action_space = template.action_space
        self.symmetry: Symmetry | None = symmetry_of(template)
        horizon = template.spec.max_episode_steps if template.spec is not None else None
        if horizon is None:
            raise ValueError(f"{template} has no max_episode_steps; vector environments need a fixed horizon")
        self.max_episode_steps = int(horizon)
        self.elapsed_steps: int | None = None
        self._seed = seed

    # ---------------------------------------------------------------- the batch API
    def reset(self, seed: int | list[int] | None = None) -> tuple[np.ndarray, dict]:
        """Start a new episode in every environment; `seed` reseeds them (default: the construction seed, once).

        A list of S seeds splits the N environments into S blocks of N / S, block k starting as a batch of
        N / S reset with seed k would: the seeds of a run collect in one batch (`gisd.training.rollouts`).
        """
        if isinstance(seed, (list, tuple)):
            if not seed or self.num_envs % len(seed):
                raise ValueError(f"{len(seed)} block seeds do not split {self.num_envs} environments into equal blocks")
            obs, info = self._reset_blocks([int(s) for s in seed])
            self.elapsed_steps = 0
            return obs, info
        if seed is None:
            seed, self._seed = self._seed, None
        obs, info = self._reset(seed)
        self.elapsed_steps = 0
        return obs, info

    def _reset_blocks(self, seeds: list[int]) -> tuple[np.ndarray, dict]:
        raise NotImplementedError(f"{type(self).__name__} has no block-seeded reset")

    def step(self, actions) -> tuple[np.ndarray, dict]:
        """Step every environment; actions (N, A) are clipped to the action space, NaN or ±inf raise ValueError."""
        if self.elapsed_steps is None:
            raise RuntimeError("call reset() before step()")
        if self.elapsed_steps >= self.max_episode_steps:
            raise RuntimeError(f"the episode is over after {self.max_episode_steps} steps: call reset()")
        out = self._step(self._check_actions(actions))
        self.elapsed_steps += 1
        return out

    @abstractmethod
    def get_state(self) -> np.ndarray:
        """Every environment's full state, (N, state_dim) float64, as its `get_state()` gives it."""

    def set_state(self, states) -> np.ndarray:
        """Put environment i in states[i] and return the observations (N, ...); the episode clock is kept."""
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[0] != self.num_envs:
            raise ValueError(f"states must have shape ({self.num_envs}, state_dim), got {states.shape}")
        obs = self._set_state(states)
        if self.elapsed_steps is None:
            self.elapsed_steps = 0
        return obs

    def close(self) -> None:  # noqa: B027 (a default that releases nothing, not an abstract method)
        """Release threads and simulators."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---------------------------------------------------------------- what a back-end implements
    @abstractmethod
    def _reset(self, seed: int | None) -> tuple[np.ndarray, dict]: ...

    @abstractmethod
    def _step(self, actions: np.ndarray) -> tuple[np.ndarray, dict]: ...

    @abstractmethod
    def _set_state(self, states: np.ndarray) -> np.ndarray: ...

    def _check_actions(self, actions) -> np.ndarray:
        shape = (self.num_envs, *self.single_action_space.shape)
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            rows = np.flatnonzero(~np.isfinite(a).all(axis=tuple(range(1, a.ndim)))).tolist()
            raise ValueError(f"actions of environment(s) {rows} contain NaN or infinite values")
        return np.clip(a, self.single_action_space.low, self.single_action_space.high)


class ArenaVectorEnv(VectorEnv):
    """The arena or the maze batched in numpy: N points moved among the template's walls by one call to `point_mass_move`."""

    def __init__(self, template: gym.Env, num_envs: int, seed: int | None):
        super().__init__(template, num_envs, seed)
        self._walls, self._half_width = template.unwrapped.walls, template.unwrapped.half_width
        self._rng = np.random.default_rng(seed)
        self._xy = np.zeros((num_envs, 2))

    def _reset(self, seed):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._xy = initial_positions(self._rng, self.num_envs)
        return self._xy.copy(), {"xy": self._xy.copy()}

    def _reset_blocks(self, seeds):
        n = self.num_envs // len(seeds)
        self._xy = np.concatenate([initial_positions(np.random.default_rng(s), n) for s in seeds])
        return self._xy.copy(), {"xy": self._xy.copy()}

    def _step(self, actions):
        self._xy = point_mass_move(self._xy, actions, self._walls)
        return self._xy.copy(), {"xy": self._xy.copy()}

    def get_state(self) -> np.ndarray:
        return self._xy.copy()

    def _set_state(self, states):
        self._xy = check_point_state(states, (self.num_envs, 2), self._walls, self._half_width)
        return self._xy.copy()


class AntVectorEnv(VectorEnv):
    """N Ants, one MjData each, stepped FRAME_SKIP physics steps at a time by a pool of threads.

    :param threads: worker threads (default: the cores this process may use, at most N); the calling
        thread steps the first share itself.
    """

    def __init__(self, template: gym.Env, num_envs: int, seed: int | None, threads: int | None = None):
        super().__init__(template, num_envs, seed)
        self.model = template.unwrapped.model
        self._data = [mujoco.MjData(self.model) for _ in range(num_envs)]
        self._obs = np.zeros((num_envs, *self.single_observation_space.shape))
        self._xy = np.zeros((num_envs, 2))
        self._rng = np.random.default_rng(seed)
        threads = usable_cores() if threads is None else threads
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        threads = min(threads, num_envs)
        bounds = [num_envs * k // threads for k in range(threads + 1)]
        self._shares = [range(bounds[k], bounds[k + 1]) for k in range(threads)]
        self._pool = ThreadPoolExecutor(threads - 1, thread_name_prefix="ant") if threads > 1 else None

    def _advance(self, envs: range, actions: np.ndarray | None) -> None:
        """Step (with actions) or just observe the environments in `envs`, on a pool thread or the caller's."""
        for i in envs:
            d = self._data[i]
            if actions is not None:
                d.ctrl[:] = actions[i]
                mujoco.mj_step(self.model, d, nstep=FRAME_SKIP)
            self._obs[i] = ant_observation(d.qpos, d.qvel)
            self._xy[i] = d.qpos[:2]

    def _run(self, actions: np.ndarray | None) -> tuple[np.ndarray, dict]:
        if self._pool is None:
            self._advance(self._shares[0], actions)
        else:
            pending = [self._pool.submit(self._advance, share, actions) for share in self._shares[1:]]
            self._advance(self._shares[0], actions)
            for p in pending:
                p.result()
        return self._obs.copy(), {"xy": self._xy.copy()}

    def _set_physics(self, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray) -> None:
        """What `AntEnv.set_state` does, for every environment: the next step depends on the state alone."""
        for i, d in enumerate(self._data):
            d.qpos[:], d.qvel[:], d.act[:] = qpos[i], qvel[i], act[i]
            d.qacc_warmstart[:] = 0.0
            mujoco.mj_forward(self.model, d)

    def _reset(self, seed):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        return self._start(*ant_reset(self.model, self._rng, self.num_envs))

    def _reset_blocks(self, seeds):
        n = self.num_envs // len(seeds)
        blocks = [ant_reset(self.model, np.random.default_rng(s), n) for s in seeds]
        return self._start(np.concatenate([q for q, _ in blocks]), np.concatenate([v for _, v in blocks]))

    def _start(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, dict]:
        for d in self._data:
            mujoco.mj_resetData(self.model, d)
        self._set_physics(qpos, qvel, np.zeros((self.num_envs, self.model.na)))
        return self._run(None)

    def _step(self, actions):
        return self._run(actions)

    def get_state(self) -> np.ndarray:
        return np.stack([np.concatenate([d.qpos, d.qvel, d.act]) for d in self._data])

    def _set_state(self, states):
        m = self.model
        size = m.nq + m.nv + m.na
        if states.shape[1] != size:
            raise ValueError(
                f"an Ant state is a vector of size {size} (qpos {m.nq} + qvel {m.nv} + act {m.na}), got {states.shape[1]}"
            )
        self._set_physics(states[:, : m.nq], states[:, m.nq : m.nq + m.nv], states[:, m.nq + m.nv :])
        return self._run(None)[0]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


class GymLoopVectorEnv(VectorEnv):
    """Any registered environment: N Gymnasium environments stepped one after the other.

    Environment i is seeded with the i-th seed drawn from `SeedSequence(seed)`, so that two batches
    seeded differently never share an environment's stream.
    """

    def __init__(self, name: str, num_envs: int, seed: int | None):
        self.envs = [gym.make(name) for _ in range(_check_num_envs(num_envs))]
        super().__init__(self.envs[0], num_envs, seed)

    def _reset(self, seed):
        seeds = (
            [None] * self.num_envs
            if seed is None
            else np.random.SeedSequence(seed).generate_state(self.num_envs).tolist()
        )
        return self._gather([env.reset(seed=s) for env, s in zip(self.envs, seeds)])

    def _reset_blocks(self, seeds):
        n = self.num_envs // len(seeds)
        per_env = [e for s in seeds for e in np.random.SeedSequence(s).generate_state(n).tolist()]
        return self._gather([env.reset(seed=s) for env, s in zip(self.envs, per_env)])

    def _step(self, actions):
        results = []
        for i, (env, a) in enumerate(zip(self.envs, actions)):
            obs, _, terminated, _, info = env.step(a)
            if terminated:
                raise RuntimeError(f"environment {i} terminated; vector environments assume fixed-horizon episodes")
            results.append((obs, info))
        return self._gather(results)

    def get_state(self) -> np.ndarray:
        return np.stack([np.asarray(env.unwrapped.get_state(), dtype=np.float64) for env in self.envs])

    def _set_state(self, states):
        return np.stack([env.unwrapped.set_state(s) for env, s in zip(self.envs, states)])

    def close(self) -> None:
        for env in self.envs:
            env.close()

    @staticmethod
    def _gather(results) -> tuple[np.ndarray, dict]:
        obs = np.stack([o for o, _ in results])
        infos = [i for _, i in results]
        info = {"xy": np.stack([i["xy"] for i in infos])} if all("xy" in i for i in infos) else {}
        return obs, info


def _check_num_envs(num_envs) -> int:
    if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    return int(num_envs)


def make_vector(name: str, num_envs: int, seed: int | None = None, *, threads: int | None = None) -> VectorEnv:
    """A batch of `num_envs` copies of an environment (short name, spec id or a user's environment).

    An environment whose spec names a batched back-end (`EnvSpec.vector`: the arena, the maze, the Ant) gets
    it; any other is a loop over Gymnasium ones. Two batches built with the same seed produce the same episodes.

    :param threads: simulator threads of a back-end that steps in threads (the Ant's; default: the usable cores).
    """
    spec = spec_of(name)
    if threads is not None and not spec.vector_threads:
        threaded = ", ".join(s.name for s in SPECS.values() if s.vector_threads)
        raise ValueError(f"threads is an option of the batches stepped in threads only ({threaded}), not of {name!r}")
    backend = spec.vector_backend()
    if backend is None:
        return GymLoopVectorEnv(spec.id, num_envs, seed)
    # One environment built the ordinary way supplies the spaces, the symmetry and (Ant) the model.
    template = gym.make(spec.id)
    try:
        return backend(template, num_envs, seed, **({"threads": threads} if spec.vector_threads else {}))
    finally:
        template.close()
