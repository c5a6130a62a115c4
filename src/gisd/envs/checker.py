"""Check that an environment's declared symmetry holds, through the public API alone.

An environment is G-invariant when, for every g ∈ G,
    step(g·s, g·a) = g·step(s, a)          (the transition commutes with the action),
    obs(g·s) = g·obs(s)                     (the observation map commutes with it),
    r(g·s, g·a) = r(s, a)                   (the reward is invariant),
    s₀ ~ g·s₀                               (the initial-state distribution is invariant).
`check_symmetry` tests the first three one step at a time, from states reached by random rollouts (long
rollouts diverge chaotically, so comparing whole trajectories would test the integrator, not the
symmetry), and the last with two-sample Kolmogorov–Smirnov tests per state coordinate. It needs only
`reset`, `step`, `get_state`, `set_state` and the declared `Symmetry`, so it works on any environment
that declares one: Gymnasium or dm_env-style steps, vector, dict or pixel observations.

Transitions must be deterministic given the state: randomness belongs in the reset (or in the state).
The identity element's row of the step check tests exactly that.
"""

from __future__ import annotations

import inspect
import math

import numpy as np

from gisd.envs.symmetry import Symmetry, group_indices
from gisd.envs.symmetry_report import PER_INDEX_LIMIT, GroupError, SymmetryReport


def check_symmetry(
    env_or_name,
    samples: int = 64,
    seed: int = 0,
    tol: float = 1e-6,
    *,
    obs_tol: float | None = None,
    reset_samples: int = 1000,
    alpha: float = 1e-3,
) -> SymmetryReport:
    """Measure how well an environment's declared symmetry holds.

    :param env_or_name: an environment (Gymnasium or dm_env-style) that declares a `Symmetry`, or a
        short name / id for `gisd.envs.make`.
    :param samples: transitions (s, a) to test; s comes from random-action rollouts.
    :param seed: seeds the rollouts, the actions and the resets.
    :param tol: largest accepted error on states and rewards (and on observations, see `obs_tol`).
    :param obs_tol: largest accepted observation error; default `Symmetry.obs_tol`, else `tol`.
    :param reset_samples: resets for the invariance test of the initial-state distribution (0 skips it).
    :param alpha: false-alarm rate of the whole reset test (Bonferroni-corrected over coordinates and elements).
    """
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    owned = isinstance(env_or_name, str)
    if owned:
        from gisd.envs import make

        env = make(env_or_name)
    else:
        env = env_or_name
    try:
        return _check(env, samples, seed, tol, obs_tol, reset_samples, alpha)
    finally:
        if owned:
            env.close()


# ---------------------------------------------------------------------- the checks
def _check(env, samples, seed, tol, obs_tol, reset_samples, alpha) -> SymmetryReport:
    sim = _Sim(env, seed)
    sym = sim.symmetry
    obs_tol = obs_tol if obs_tol is not None else (sym.obs_tol if sym.obs_tol is not None else tol)
    elements = list(sym.group.elements)
    names = [repr(g) for g in elements]
    report = SymmetryReport(sim.name, sym.group.name, names, samples, reset_samples, seed)

    transitions = sim.random_transitions(samples)
    diffs = {k: {g: [] for g in names} for k in ("step state", "step observation", "step reward", "observation")}
    for s, a in transitions:
        obs = sim.set_state(s)
        next_obs, reward, terminated = sim.step(a)
        next_state = sim.get_state()
        for g, name in zip(elements, names):
            g_obs = sim.set_state(sym.act_state(g, s))
            g_next_obs, g_reward, g_terminated = sim.step(sym.act_action(g, a))
            diffs["observation"][name].append(_obs_diff(g_obs, sym.act_obs(g, obs)))
            diffs["step observation"][name].append(_obs_diff(g_next_obs, sym.act_obs(g, next_obs)))
            diffs["step state"][name].append(np.abs(sim.get_state() - sym.act_state(g, next_state)))
            diffs["step reward"][name].append(np.array([abs(g_reward - reward), float(g_terminated != terminated)]))

    state_size = len(transitions[0][0])
    state_groups = group_indices(sym.state_groups, state_size) or _default_groups("state", state_size)
    flat_obs, obs_layout = _flatten(obs)
    obs_groups = (
        group_indices(sym.obs_groups, flat_obs.size)
        or _layout_groups(obs_layout)
        or _default_groups("obs", flat_obs.size)
    )
    layout = {
        "step state": (state_groups, tol, None),
        "step observation": (obs_groups, obs_tol, sym.obs_mean_tol),
        "step reward": ({"reward": np.array([0]), "terminated": np.array([1])}, tol, None),
        "observation": (obs_groups, obs_tol, sym.obs_mean_tol),
    }
    for check, (groups, check_tol, mean_tol) in layout.items():
        for name in names:
            report.errors += _sample_errors(check, name, np.stack(diffs[check][name]), groups, check_tol, mean_tol)

    if reset_samples:
        report.errors += _reset_errors(sim, elements, reset_samples, alpha, state_groups)
    return report


def _sample_errors(
    check, element, diffs: np.ndarray, groups: dict, tol: float, mean_tol: float | None = None
) -> list[GroupError]:
    """Per group: the largest error in the group for each sample, then its max and median over samples."""
    diffs = np.where(np.isnan(diffs), np.inf, diffs)  # a NaN on either side is an infinite error
    out = []
    for group, idx in groups.items():
        block = diffs[:, idx]
        per_sample = block.max(axis=1)
        worst = int(idx[int(np.argmax(block[int(np.argmax(per_sample))]))])
        out.append(
            GroupError(
                check,
                element,
                group,
                tuple(int(i) for i in idx),
                float(per_sample.max()),
                float(np.median(per_sample)),
                float(block.mean()),
                worst,
                tol,
                mean_tol,
            )
        )
    return out


def _reset_errors(sim: "_Sim", elements, n: int, alpha: float, groups: dict) -> list[GroupError]:
    """Two-sample KS tests of s₀ against g·s₀ for every coordinate and non-identity g.

    The two samples come from disjoint halves of the resets, so that they are independent; the critical
    distance is the asymptotic one at level alpha / (number of tests).
    """
    if n < 40:
        raise ValueError(f"the reset test needs at least 40 resets (or 0 to skip it), got {n}")
    sym = sim.symmetry
    states = np.stack([sim.reset_state() for _ in range(n)])
    half = n // 2
    first, second = states[:half], states[half:]
    moved = [g for g in elements if g != sym.group.identity]
    tests = max(1, len(moved) * states.shape[1])
    m, k = len(first), len(second)
    critical = math.sqrt(-math.log(alpha / tests / 2) / 2) * math.sqrt((m + k) / (m * k))
    out = []
    for g in moved:
        d = _ks_distance(first, sym.act_state(g, second))
        for group, idx in groups.items():
            out.append(
                GroupError(
                    "reset",
                    repr(g),
                    group,
                    tuple(int(i) for i in idx),
                    float(d[idx].max()),
                    float(np.median(d[idx])),
                    float(d[idx].mean()),
                    int(idx[int(np.argmax(d[idx]))]),
                    critical,
                )
            )
    return out


def _ks_distance(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """sup_t |F_x(t) − F_y(t)| for each column of x (n, d) and y (m, d)."""
    out = np.empty(x.shape[1])
    for j in range(x.shape[1]):
        xs, ys = np.sort(x[:, j]), np.sort(y[:, j])
        grid = np.concatenate([xs, ys])
        fx = np.searchsorted(xs, grid, side="right") / len(xs)
        fy = np.searchsorted(ys, grid, side="right") / len(ys)
        out[j] = np.abs(fx - fy).max()
    return out


# ---------------------------------------------------------------------- index groups
def _default_groups(prefix: str, size: int) -> dict[str, np.ndarray]:
    if size <= PER_INDEX_LIMIT:
        return {f"{prefix}[{i}]": np.array([i]) for i in range(size)}
    return {prefix: np.arange(size)}


def _layout_groups(layout) -> dict[str, np.ndarray] | None:
    """For dict observations: one group per key."""
    if not layout:
        return None
    return {key: np.arange(start, stop) for key, (start, stop) in layout.items()}


def _obs_diff(a, b) -> np.ndarray:
    """|a − b| over the flattened observations (float32: images are large, and errors need no more)."""
    return np.abs(_flatten(a)[0] - _flatten(b)[0]).astype(np.float32)


def _flatten(obs) -> tuple[np.ndarray, dict | None]:
    """A flat float64 view of an observation; for dicts, also where each key's entries sit."""
    if isinstance(obs, dict):
        parts, layout, i = [], {}, 0
        for key, value in obs.items():
            v = np.asarray(value, dtype=np.float64).ravel()
            layout[str(key)] = (i, i + v.size)
            parts.append(v)
            i += v.size
        return np.concatenate(parts), layout
    return np.asarray(obs, dtype=np.float64).ravel(), None


class _Sim:
    """Reset, step and state access for Gymnasium envs and dm_env-style ones (steps returning a TimeStep)."""

    def __init__(self, env, seed: int):
        self.base = getattr(env, "unwrapped", env)
        sym = getattr(self.base, "symmetry", None)
        if not isinstance(sym, Symmetry):
            raise ValueError(
                f"{_name(env)} declares no symmetry (its unwrapped env has no `symmetry` attribute of type Symmetry)"
            )
        for method in ("get_state", "set_state", "reset", "step"):
            if not callable(getattr(self.base, method, None)):
                raise ValueError(f"{_name(env)} declares a symmetry but has no {method}() method")
        self.symmetry = sym
        self.name = _name(env)
        if hasattr(env, "action_space") and hasattr(env, "observation_space"):
            sym.validate(env)
        spec = getattr(env, "spec", None)
        self.horizon = int(getattr(spec, "max_episode_steps", None) or 200)
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self._first_reset = True
        space = getattr(self.base, "action_space", None)
        if space is not None:
            space.seed(seed)
            self._sample = space.sample
        else:
            bounds = self.base.action_spec()
            self._sample = lambda: self.rng.uniform(bounds.minimum, bounds.maximum, size=bounds.shape).astype(
                bounds.dtype
            )

    def reset(self):
        if self._first_reset and "seed" in inspect.signature(self.base.reset).parameters:
            out = self.base.reset(seed=self.seed)
        else:  # later resets continue the env's random stream; dm_env envs are seeded at construction
            out = self.base.reset()
        self._first_reset = False
        if hasattr(out, "observation"):
            return out.observation
        return out[0] if isinstance(out, tuple) else out

    def reset_state(self) -> np.ndarray:
        self.reset()
        return self.get_state()

    def step(self, action):
        out = self.base.step(action)
        if hasattr(out, "observation"):  # dm_env TimeStep
            terminated = bool(out.last() and out.discount is not None and np.all(np.asarray(out.discount) == 0))
            return out.observation, float(out.reward or 0.0), terminated
        obs, reward, terminated, truncated, _ = out
        return obs, float(reward), bool(terminated)

    def get_state(self) -> np.ndarray:
        return np.array(self.base.get_state(), dtype=np.float64)

    def set_state(self, state):
        return self.base.set_state(np.asarray(state, dtype=np.float64))

    def random_transitions(self, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """n pairs (s, a): s visited by a random-action rollout at random gaps, a a fresh random action."""
        out = []
        self.reset()
        t = 0
        mean_gap = max(1, self.horizon // 16)
        while len(out) < n:
            for _ in range(int(self.rng.integers(1, 2 * mean_gap + 1))):
                _, _, terminated = self.step(self._sample())
                t += 1
                if terminated or t >= self.horizon:
                    self.reset()
                    t = 0
            out.append((self.get_state(), np.asarray(self._sample())))
        return out


def _name(env) -> str:
    spec = getattr(env, "spec", None)
    if getattr(spec, "id", None):
        return spec.id
    return type(getattr(env, "unwrapped", env)).__name__
