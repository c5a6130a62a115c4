"""Each candidate proved or refuted by simulation: its cyclic subgroup declared as a `Symmetry` and run through the
project's checker (one-step dynamics, observations, rewards, resets)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gisd.envs.checker import check_symmetry
from gisd.envs.discovery.observe import ObservationMap, fit_observation_map, pairs_of_observations
from gisd.envs.discovery.propose import Candidate
from gisd.envs.named_symmetry import state_groups
from gisd.envs.symmetry import Symmetry
from gisd.envs.symmetry_report import SymmetryReport
from gisd.groups import CyclicGroup, DihedralGroup, Representation

MAX_ELEMENT_ORDER = 48
PRECEDENCE = ("step state", "step reward", "step observation", "observation", "reset")


@dataclass
class Verdict:
    """What simulation says of one candidate."""

    candidate: Candidate
    obs: ObservationMap | None = None
    report: SymmetryReport | None = None
    reason: str | None = None  # why it could not be checked at all

    @property
    def proved(self) -> bool:
        return self.reason is None and self.report is not None and self.report.ok

    def worst(self) -> dict | None:
        """The largest error relative to its tolerance in the first failing check of `PRECEDENCE`: its size, which
        check and which part of the state."""
        if self.report is None:
            return None
        bad = self.report.failures
        if not bad:
            return None
        # where the dynamics fail names the joint; observations and resets only follow from it
        first = min(PRECEDENCE.index(e.check) for e in bad)
        e = max((e for e in bad if PRECEDENCE.index(e.check) == first), key=lambda e: e.max / max(e.tol, 1e-300))
        return {"error": e.max, "tol": e.tol, "check": e.check, "where": e.group, "element": e.element}


def order_of(matrices: list[np.ndarray]) -> int | None:
    """The least m with M^m = I for every M, or None beyond MAX_ELEMENT_ORDER."""
    powers = [np.eye(len(m)) for m in matrices]
    for k in range(1, MAX_ELEMENT_ORDER + 1):
        powers = [p @ m for p, m in zip(powers, matrices)]
        if all(np.abs(p - np.eye(len(p))).max() < 1e-9 for p in powers):
            return k
    return None


def sample_transitions(env, n: int, seed: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """States from random-action rollouts, taken at random gaps as the checker takes them (so that they reach
    the contacts and falls it will test), and one random action for each."""
    rng = np.random.default_rng(seed + 1)  # not the checker's own stream: the fit and the proof see other states
    env.action_space.seed(seed + 1)
    horizon = int(getattr(env.spec, "max_episode_steps", None) or 200)
    gap = max(1, horizon // 16)
    states, actions = [], []
    env.reset(seed=seed + 1)
    t = 0
    while len(states) < n:
        for _ in range(int(rng.integers(1, 2 * gap + 1))):
            terminated = env.step(env.action_space.sample())[2]
            t += 1
            if terminated or t >= horizon:
                env.reset()
                t = 0
        states.append(env.get_state())
        actions.append(np.asarray(env.action_space.sample(), dtype=np.float64))
    return states, actions


def _powers(matrix: np.ndarray):
    """g·obs = M^k obs for g = r^k (or s): a map of a cyclic group's elements that need not be a homomorphism."""
    return lambda g, obs: np.linalg.matrix_power(matrix, g.rotation + g.flip) @ np.asarray(obs, dtype=np.float64)


def prove(env, candidate: Candidate, transitions, *, samples: int, seed: int, tol: float, resets: int) -> Verdict:
    """Fit the observation map of `candidate`, then check its cyclic subgroup with `check_symmetry`."""
    parts = candidate.parts
    before, after = pairs_of_observations(env, *transitions, parts.state, parts.ctrl)
    obs = fit_observation_map(before, after, tol)
    verdict = Verdict(candidate, obs)
    order = order_of([parts.state, parts.ctrl])
    if order is None:
        verdict.reason = f"its map of the state has no order up to {MAX_ELEMENT_ORDER}"
        return verdict
    mirror = np.linalg.det(candidate.generator.plane) < 0
    group = DihedralGroup(1) if order == 2 and mirror else CyclicGroup(order)
    try:
        obs_rep = Representation.from_generators(group, [obs.matrix], name="observation")
    except ValueError:  # the fitted map is no representation: the checker still measures its errors
        obs_rep = None
    symmetry = Symmetry(
        group,
        action_rep=Representation.from_generators(group, [parts.ctrl], name="action"),
        state_rep=Representation.from_generators(group, [parts.state], name="state"),
        obs_rep=obs_rep,
        obs_transform=None if obs_rep is not None else _powers(obs.matrix),
        skill_irreps="trivial",
        state_groups=state_groups(env.model),
        # observations such as contact forces run to thousands: their error is measured relative to that scale
        obs_tol=tol * max(1.0, float(np.abs(before).max())),
    )
    env.symmetry = symmetry
    try:
        verdict.report = check_symmetry(env, samples=samples, seed=seed, tol=tol, reset_samples=resets)
    finally:
        env.symmetry = None
    return verdict
