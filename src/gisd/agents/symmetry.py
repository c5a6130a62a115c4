"""How far a skill agent is from its symmetry, on a batch: what the tests and the device check measure."""

from __future__ import annotations

import torch

from gisd.agents import losses
from gisd.nn import act, tanh_gaussian_log_prob


@torch.no_grad()
def agent_symmetry_errors(agent, symmetry, skill_rep, batch: dict) -> dict[str, float]:
    """Max over g ∈ G of |φ(g·s) − ρ(g)φ(s)| and |r(g·s, g·z, g·s′) − r(s, z, s′)|, and, relative to their
    scale (log-probabilities near the tanh bounds and trained Q-values are large), of
    |log π(g·a | g·s, g·z) − log π(a | s, z)| and |Q(g·s, g·z, g·a) − Q(s, z, a)|.

    :param skill_rep: the representation the skills (and φ's outputs) carry.
    :param batch: obs, next_obs, action, skill tensors on the agent's device.
    """
    obs, nxt, z = batch["obs"], batch["next_obs"], batch["skill"]
    a = batch["action"].clamp(-0.99, 0.99)
    errs = {"phi": 0.0, "reward": 0.0, "log_prob": 0.0, "critic": 0.0}
    r = losses.skill_reward(agent.phi(obs), agent.phi(nxt), z)
    correction = agent.tanh_correction
    lp = tanh_gaussian_log_prob(*agent.actor(obs, z), a, correction=correction)
    q = agent.critic(obs, z, a)
    scale_lp, scale_q = max(1.0, float(lp.abs().max())), max(1.0, float(q.abs().max()))
    for g in symmetry.group:
        gs, gn = act(symmetry.obs_rep, g, obs), act(symmetry.obs_rep, g, nxt)
        gz, ga = act(skill_rep, g, z), act(symmetry.action_rep, g, a)
        errs["phi"] = max(errs["phi"], float((agent.phi(gs) - act(skill_rep, g, agent.phi(obs))).abs().max()))
        errs["reward"] = max(
            errs["reward"], float((losses.skill_reward(agent.phi(gs), agent.phi(gn), gz) - r).abs().max())
        )
        errs["log_prob"] = max(
            errs["log_prob"],
            float((tanh_gaussian_log_prob(*agent.actor(gs, gz), ga, correction=correction) - lp).abs().max())
            / scale_lp,
        )
        errs["critic"] = max(errs["critic"], float((agent.critic(gs, gz, ga) - q).abs().max()) / scale_q)
    return errs
