"""A naive eager METRA loop: the baseline that `bench_training_loop.py` measures the library's loop against.

It is written the way METRA's official code runs (and the way one would first write it): one environment,
one policy call per step (batch 1, numpy in and out), and every 32 steps one update on the same networks
as the library's (2×1024 MLPs) with plain eager PyTorch: a `torch.optim.Adam` per component with its
default per-tensor kernel, φ evaluated on s and s′ in two passes, the twin critics in separate passes,
the actor's loss back-propagated through the critics' weights (their gradients are computed and later
zeroed, as `loss.backward()` over the whole graph does), the target networks updated tensor by tensor.
The mathematics is METRA's, step for step as in `gisd.agents.skill_discovery.SkillAgent.update`.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from gisd.agents import losses
from gisd.nn import tanh_gaussian_sample


class NaiveMetra:
    """METRA's update on copies of a SkillAgent's networks, written plainly."""

    def __init__(self, agent, lr: float = 1e-4):
        self.phi, self.actor = copy.deepcopy(agent.phi), copy.deepcopy(agent.actor)
        self.qf1, self.qf2 = copy.deepcopy(agent.critic1), copy.deepcopy(agent.critic2)
        self.target_qf1, self.target_qf2 = copy.deepcopy(self.qf1), copy.deepcopy(self.qf2)
        self.log_dual_lam = torch.nn.Parameter(agent.log_dual_lam.detach().clone())
        self.log_alpha = torch.nn.Parameter(agent.log_alpha.detach().clone())
        self.discount, self.tau, self.slack = agent.discount, agent.tau, agent.dual_slack
        self.target_entropy, self.constraint = agent.target_entropy, agent.constraint
        self.device = agent.device
        self.opt = {
            "phi": torch.optim.Adam(self.phi.parameters(), lr=lr),
            "dual": torch.optim.Adam([self.log_dual_lam], lr=lr),
            "qf": torch.optim.Adam(list(self.qf1.parameters()) + list(self.qf2.parameters()), lr=lr),
            "actor": torch.optim.Adam(self.actor.parameters(), lr=lr),
            "alpha": torch.optim.Adam([self.log_alpha], lr=lr),
        }

    def step(self, name, loss):
        self.opt[name].zero_grad()
        loss.backward()
        self.opt[name].step()

    def act(self, obs: np.ndarray, z: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            mean, log_std = self.actor(torch.as_tensor(obs[None], dtype=torch.float32, device=self.device),
                                       torch.as_tensor(z[None], device=self.device))
            return torch.tanh(mean + log_std.exp() * torch.randn_like(mean))[0].cpu().numpy()

    def update(self, batch: dict) -> None:
        obs, next_obs, action, z = (torch.as_tensor(batch[k], dtype=torch.float32, device=self.device)
                                    for k in ("obs", "next_obs", "action", "skill"))
        phi_s, phi_next = self.phi(obs), self.phi(next_obs)
        penalty = losses.constraint_penalty(phi_s, phi_next, self.slack, self.constraint)
        phi_loss = losses.phi_loss(losses.skill_reward(phi_s, phi_next, z), penalty, self.log_dual_lam.exp())
        self.step("phi", phi_loss)
        self.step("dual", losses.dual_loss(self.log_dual_lam, penalty))

        with torch.no_grad():
            reward = losses.skill_reward(self.phi(obs), self.phi(next_obs), z)
            next_action, next_log_prob = tanh_gaussian_sample(*self.actor(next_obs, z))
            next_q = torch.min(self.target_qf1(next_obs, z, next_action), self.target_qf2(next_obs, z, next_action))
            target = losses.bellman_target(reward, next_q, next_log_prob, self.log_alpha.exp(), self.discount)
        qf_loss = 0.5 * ((self.qf1(obs, z, action) - target) ** 2).mean() + 0.5 * ((self.qf2(obs, z, action) - target) ** 2).mean()
        self.step("qf", qf_loss)

        new_action, log_prob = tanh_gaussian_sample(*self.actor(obs, z))
        q = torch.min(self.qf1(obs, z, new_action), self.qf2(obs, z, new_action))
        self.step("actor", losses.actor_loss(q, log_prob, self.log_alpha.exp()))
        self.step("alpha", losses.alpha_loss(self.log_alpha, log_prob, self.target_entropy))

        with torch.no_grad():
            for target_net, net in ((self.target_qf1, self.qf1), (self.target_qf2, self.qf2)):
                for t, s in zip(target_net.parameters(), net.parameters()):
                    t.copy_((1 - self.tau) * t + self.tau * s)
