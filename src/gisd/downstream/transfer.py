"""How well a trained high level does: its returns beside two references on the same episodes, per goal
quadrant, and the transfer of a policy trained on one quadrant to the quadrants the group maps it onto.

A policy trained on goals in one quadrant acts on the turned quadrant by z → g·z, with no data from there
(`evaluate_transfer`, with a permutation test of the returns on the trained quadrant's images against its
own). The references are a random unit skill every K steps and standing still.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from gisd.downstream.policy import HighLevelSAC
from gisd.downstream.semi_mdp import SkillRun, rollout, unit_skill
from gisd.downstream.tasks import TaskEnvs, episode_seeds, quadrant_label, quadrant_orbit
from gisd.evaluation.statistics import permutation_p_value
from gisd.runs import streams

REFERENCES = ("random_skill", "stand_still")
"""What the high-level policy's returns are compared with, on the same episodes. `random_skill`: a unit skill
drawn uniformly on the sphere every K steps, run by the skill policy (skills without a high level to choose
them). `stand_still`: the zero high-level action; a unit skill has no zero (z = 0 lies off the sphere the
skills were trained on), so the skill policy is not run and the robot gets zero actions throughout."""


class StandStill:
    """The skill policy's stand-in for the `stand_still` reference: zero actions, whatever the skill."""

    def __init__(self, skill_dim: int, action_dim: int):
        self.skill_dim, self.action_dim = skill_dim, action_dim

    def act(self, obs, z: np.ndarray) -> np.ndarray:
        return np.zeros((len(z), self.action_dim), np.float32)


def evaluate(
    policy: HighLevelSAC,
    skills: SkillRun,
    envs: TaskEnvs,
    *,
    k: int,
    episodes: int,
    seed: int,
    reference: str | None = None,
) -> np.ndarray:
    """Returns of `episodes` episodes on the envs' current goals: of the deterministic high-level policy, or of
    one of the REFERENCES in its place. The episodes (start states and goals) are fixed by `seed`, so the
    policy and its references are evaluated on the same ones."""
    if reference not in (None, *REFERENCES):
        raise ValueError(f"unknown reference {reference!r}; valid: {', '.join(REFERENCES)}")
    n, D = envs.num_envs, skills.skill_dim
    low = StandStill(D, int(np.prod(envs.action_space.shape))) if reference == "stand_still" else skills
    rng = np.random.default_rng(seed)

    def choose(obs):
        if reference is None:
            return policy.act(obs, deterministic=True)
        # a standard normal a makes a / ‖a‖ uniform on the unit sphere; stand-still's a = 0 gives z = 0
        a = (
            rng.standard_normal((n, D)).astype(np.float32)
            if reference == "random_skill"
            else np.zeros((n, D), np.float32)
        )
        return a, unit_skill(torch.from_numpy(a)).numpy()

    returns = []
    for b in range(math.ceil(episodes / n)):
        obs = envs.reset(episode_seeds(streams.episode_batch(seed, b), n))
        returns.extend(rollout(envs, low, choose, k, obs).returns.tolist())
    return np.asarray(returns[:episodes])


def return_summary(r: np.ndarray) -> dict:
    """{"return": mean, "stderr": standard error of the mean} of episode returns."""
    return {"return": float(r.mean()), "stderr": float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else 0.0}


def returns_p_value(a: np.ndarray, b: np.ndarray, seed: int = 0) -> float | None:
    """Two-sided permutation p-value of the difference of mean returns (None with fewer than 2 episodes each)."""
    if min(len(a), len(b)) < 2:
        return None
    return permutation_p_value(a, b, seed=seed)


def orbit_test(returns: dict[str, np.ndarray], trained_quadrant: int, orbit: list[int]) -> dict:
    """Do the returns on the trained quadrant's images g·q differ from those on q? A permutation test of the
    pooled image quadrants' returns against the trained quadrant's (same seeds, so the episodes differ only
    by the group action on their goals; the test treats them as independent samples, which is conservative).
    Under Theorem 2 an equivariant π^h has the same return distribution on every quadrant of the orbit."""
    trained = returns[quadrant_label(trained_quadrant)]
    images = [q for q in orbit if q != trained_quadrant]
    pooled = np.concatenate([returns[quadrant_label(q)] for q in images]) if images else np.zeros(0)
    return {
        "trained": trained_quadrant,
        "images": images,
        "return_trained": float(trained.mean()),
        "return_images": float(pooled.mean()) if images else None,
        "p_value": returns_p_value(pooled, trained),
    }


def evaluate_transfer(
    policy: HighLevelSAC,
    skills: SkillRun,
    envs: TaskEnvs,
    *,
    k: int,
    episodes: int = 64,
    seed: int = 0,
    trained_quadrant: int = 0,
    equivariant: bool = False,
) -> dict:
    """Per-quadrant returns of the deterministic high-level policy, and on unrestricted goals, each beside the
    REFERENCES' returns on the same episodes and the permutation p-value of the policy against random skills.

    For an equivariant π^h, acting on quadrant g·q is acting on quadrant q with the skill turned,
    π^h(g·s) = g·π^h(s): its returns on the orbit of the training quadrant measure how far the
    semi-MDP really is invariant (Theorem 2; PE-SAC skills and contacts break it a little); `orbit_test`
    asks whether they differ from the trained quadrant's, and every other quadrant carries its own
    p-value against the trained one. A plain policy has no such map, and the quadrants it never saw test
    plain generalisation.
    """
    saved = envs.quadrant
    out = {
        "method": skills.config.algo,
        "high_level": "equivariant" if equivariant else "plain",
        "k": k,
        "trained_on": quadrant_label(trained_quadrant),
        "episodes": episodes,
        "references": list(REFERENCES),
        "quadrants": {},
    }
    returns = {}
    try:
        for q in (0, 1, 2, 3, 4):
            envs.quadrant = q or None
            label = quadrant_label(q)
            r = returns[label] = evaluate(policy, skills, envs, k=k, episodes=episodes, seed=seed)
            refs = {
                name: evaluate(policy, skills, envs, k=k, episodes=episodes, seed=seed, reference=name)
                for name in REFERENCES
            }
            out["quadrants"][label] = {
                **return_summary(r),
                **{name: return_summary(v) for name, v in refs.items()},
                "p_vs_random_skill": returns_p_value(r, refs["random_skill"]),
            }
    finally:
        envs.quadrant = saved
    if trained_quadrant:
        orbit = out["orbit_of_trained_quadrant"] = quadrant_orbit(envs.symmetry, trained_quadrant)
        for q in (1, 2, 3, 4):
            if q != trained_quadrant:
                out["quadrants"][str(q)]["p_vs_trained"] = returns_p_value(
                    returns[str(q)], returns[str(trained_quadrant)]
                )
        out["orbit_test"] = orbit_test(returns, trained_quadrant, orbit)
    return out
