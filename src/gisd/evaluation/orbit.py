"""Skill orbit consistency: do skills generalise along the orbits of the symmetry group?

GISD's claim is that a skill learnt from s₀ is also learnt, transformed, from every g·s₀: with an
equivariant policy, π(g·a | g·s, g·z) = π(a | s, z), and the environment's invariance carry the whole
rollout along, so the rollout of (g·s₀, g·z) is g applied to the rollout of (s₀, z). This module
measures how far a trained policy is from that, step by step:

    e_g(t) = ‖ s_t(g·s₀, g·z) − ρ_S(g) s_t(s₀, z) ‖,       t = 0 … H,

with the state coordinates scaled by their spread over the reference rollouts (so the error is in
units of typical variation, comparable across coordinates and environments), and the same for the
(x, y) position in the environment's length unit (a coverage cell).

Chaos limits the horizon: MuJoCo rollouts amplify differences of 1e-16 to order one within a couple of
hundred steps, so any two trajectories eventually disagree, symmetric policy or not. Beside the orbit
rollouts runs a reference from s₀ + δ (|δ_i| = `perturbation`) with the same skill: its error, the
`sensitivity`, is the environment's own amplification of a tiny difference. The orbit error says
something about the policy only while the sensitivity stays small; `chaos_horizon` is the last step at
which it stays below `chaos_tol`, and the summary numbers are read there (or at H, if earlier).

The policy is evaluated in float64 (a copy of the actor), so that an exactly equivariant policy shows
errors at the level of float64 rounding rather than float32 rounding, which chaos would amplify sooner.

For METRA, whose skills carry no representation, g·z is defined with the representation GISD would use
on that environment (the Fourier space of its default frequency mask) when its dimension equals METRA's
skill dimension; otherwise the comparison is undefined (`UndefinedOrbitError`).
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from gisd.agents.methods import method_of, skill_space
from gisd.envs.vector import make_vector
from gisd.errors import UserError
from gisd.evaluation.spaces import check_same_spaces, spaces_of
from gisd.nn import tanh_gaussian_sample


class UndefinedOrbitError(UserError):
    """The environment declares no symmetry, or the skills carry no representation g·z could use."""


def orbit_skill_representation(cfg, symmetry, skill_dim: int):
    """How g acts on the agent's skills: GISD's Fourier space, or for METRA the one GISD would use there."""
    if symmetry is None:
        raise UndefinedOrbitError(f"{cfg.env} declares no symmetry: skill orbits are undefined")
    space = skill_space(cfg, symmetry)
    if space is not None:  # GISD's own
        return space.representation
    rep = symmetry.skill_space.representation
    if rep.size != skill_dim:
        raise UndefinedOrbitError(
            f"METRA's skills have dimension {skill_dim}, GISD's skill space on {cfg.env} "
            f"({symmetry.skill_irreps}) has dimension {rep.size}: g·z is undefined"
        )
    return rep


class _Float64Policy:
    """The agent's deterministic action tanh(μ(s, z)), computed by a float64 copy of its actor."""

    def __init__(self, agent):
        self.actor = copy.deepcopy(agent.actor).to("cpu").double().eval()

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, z: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(obs)
        o = o if o.dtype == torch.uint8 else o.double()
        mean, log_std = self.actor(o, torch.as_tensor(z, dtype=torch.float64))
        return tanh_gaussian_sample(mean, log_std, deterministic=True)[0].numpy()


def orbit_consistency(
    agent,
    cfg,
    env_name: str | None = None,
    *,
    skills=8,
    horizon: int | None = None,
    seed: int = 0,
    perturbation: float = 1e-10,
    chaos_tol: float = 1e-3,
) -> dict:
    """Roll out (g·s₀, g·z) for every g ∈ G and compare with g applied to the rollout of (s₀, z).

    :param agent: a SkillAgent (its actor is copied to float64; the agent itself is untouched).
    :param cfg: the run's Config (algo, env, frequency mask).
    :param env_name: environment to roll out in (default cfg.env; it must have the same spaces).
    :param skills: the number of skills z (uniform on the sphere, seeded by `seed`) or an array (n, D).
    :param horizon: steps compared (default: the whole episode).
    :param seed: seeds the start states s₀ (and the skills when drawn here).
    :param perturbation: size of the start-state perturbation of the chaos reference.
    :param chaos_tol: the scaled state error up to which the chaos reference counts as agreeing.
    :returns: a JSON-ready dict: per-step curves (mean and max over skills and g ≠ e) of the scaled state
        error and the (x, y) error, per group element, the sensitivity curves, the horizon used,
        `chaos_horizon`, `summary_step` and the summary errors there (`orbit_error`: mean scaled state
        error; `orbit_error_max`: its largest value over skills, g and steps up to summary_step;
        `orbit_error_xy`: mean (x, y) error).
    """
    env_name = env_name or cfg.env
    check_same_spaces(cfg.env, env_name)
    symmetry = spaces_of(env_name)[2]
    skill_rep = orbit_skill_representation(cfg, symmetry, agent.skill_dim)
    rng = np.random.default_rng(seed)
    z = agent.sample_skills(int(skills), rng) if np.isscalar(skills) else np.asarray(skills, dtype=np.float64)
    if z.ndim != 2 or z.shape[1] != agent.skill_dim or len(z) < 1:
        raise ValueError(f"skills must be a positive count or an array (n, {agent.skill_dim}), got shape {z.shape}")
    z = z.astype(np.float64)
    n, elements = len(z), list(symmetry.group.elements)
    S, X, T = _orbit_rollouts(agent, env_name, symmetry, skill_rep, z, horizon, seed, perturbation, rng)
    H = S.shape[0] - 1
    out = {
        "defined": True,
        "env": env_name,
        "algo": cfg.algo,
        "policy": method_of(cfg).variant,
        "group": symmetry.group.name,
        "elements": [repr(g) for g in elements],
        "skills": n,
        "horizon": H,
        "episode_steps": T,
        "seed": seed,
        "perturbation": perturbation,
        "chaos_tol": chaos_tol,
        "skill_representation": skill_rep.name,
        "precision": "float64",
        "steps": list(range(H + 1)),
    }
    others, sens_state = _state_curves(S, symmetry, elements, out)
    if X is not None:
        _xy_curves(X, symmetry, elements, out)
    above = np.flatnonzero(sens_state.max(axis=-1) >= chaos_tol)
    out["chaos_horizon"] = int(above[0] - 1) if above.size else H
    t = max(min(H, out["chaos_horizon"]), 0)
    out["summary_step"] = t
    out["orbit_error"] = float(others[t].mean())
    out["orbit_error_max"] = float(others[: t + 1].max())
    out["orbit_error_xy"] = out["xy_error_mean"][t] if X is not None else None
    return out


def _orbit_rollouts(agent, env_name, symmetry, skill_rep, z, horizon, seed, perturbation, rng):
    """States (t, block, skill, state) and positions (t, block, skill, 2) or None, and the episode length, of
    the rollouts from (g·s₀, g·z) for every g (blocks 0..|G|-1) and of the chaos reference (the last block)."""
    n, elements = len(z), list(symmetry.group.elements)
    blocks = len(elements) + 1  # the orbit, then the chaos reference
    env = make_vector(env_name, n * blocks, seed=seed)
    try:
        T = env.max_episode_steps
        H = T if horizon is None else int(horizon)
        if not 1 <= H <= T:
            raise UserError(f"horizon must be between 1 and the episode length {T} of {env_name}, got {H}")
        _, info = env.reset(seed=seed)
        s0 = env.get_state()[:n]
        delta = perturbation * rng.choice([-1.0, 1.0], size=s0.shape)
        starts = np.concatenate([symmetry.act_state(g, s0) for g in elements] + [s0 + delta])
        zs = np.concatenate([skill_rep.apply(g, z) for g in elements] + [z])
        obs = env.set_state(starts)
        policy = _Float64Policy(agent)
        has_xy = symmetry.xy_rep is not None and "xy" in info
        states, xys = [env.get_state()], []
        for _ in range(H):
            obs, info = env.step(policy(obs, zs))
            states.append(env.get_state())
            if has_xy:
                xys.append(np.asarray(info["xy"], dtype=np.float64))
    finally:
        env.close()
    S = np.stack(states).reshape(H + 1, blocks, n, -1)
    X = np.stack(xys).reshape(H, blocks, n, 2) if has_xy else None
    return S, X, T


def _state_curves(S: np.ndarray, symmetry, elements: list, out: dict) -> tuple[np.ndarray, np.ndarray]:
    """The scaled state error curves into `out`; returns the errors of g ≠ e (t, |G|-1, skill) and the chaos
    reference's (t, skill)."""
    ref = S[:, 0]  # elements[0] is the identity
    scale = ref.reshape(-1, ref.shape[-1]).std(axis=0)
    scale = np.where(scale > 1e-6, scale, 1.0)  # coordinates that (almost) never move are compared unscaled

    def state_error(block: np.ndarray, predicted: np.ndarray) -> np.ndarray:  # (t, skill): RMS over coordinates
        return np.sqrt((((block - predicted) / scale) ** 2).mean(axis=-1))

    state_err = np.stack([state_error(S[:, b], symmetry.act_state(g, ref)) for b, g in enumerate(elements)], axis=1)
    sens_state = state_error(S[:, -1], ref)
    others = state_err[:, 1:]  # g ≠ e: (t, |G|-1, skill)
    out["state_error_mean"] = others.mean(axis=(1, 2)).tolist()
    out["state_error_max"] = others.max(axis=(1, 2)).tolist()
    out["state_error_by_element"] = {
        repr(g): state_err[:, b].mean(axis=-1).tolist() for b, g in enumerate(elements) if b
    }
    out["sensitivity_state_mean"] = sens_state.mean(axis=-1).tolist()
    out["sensitivity_state_max"] = sens_state.max(axis=-1).tolist()
    return others, sens_state


def _xy_curves(X: np.ndarray, symmetry, elements: list, out: dict) -> None:
    # positions are reported by steps only, so the (x, y) curves start at t = 1 (null at t = 0)
    xy_err = np.stack(
        [np.linalg.norm(X[:, b] - symmetry.xy_rep.apply(g, X[:, 0]), axis=-1) for b, g in enumerate(elements)],
        axis=1,
    )[:, 1:]
    xy_sens = np.linalg.norm(X[:, -1] - X[:, 0], axis=-1)
    out["xy_error_mean"] = [None] + xy_err.mean(axis=(1, 2)).tolist()
    out["xy_error_max"] = [None] + xy_err.max(axis=(1, 2)).tolist()
    out["sensitivity_xy_mean"] = [None] + xy_sens.mean(axis=-1).tolist()
