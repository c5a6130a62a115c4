"""A naive eager METRA loop: the baseline that `bench_training_loop.py` measures the library's loop against,
and an independent reference for the library's update.

It is written the way METRA's official code runs (and the way one would first write it): one environment,
one policy call per step (batch 1, numpy in and out), and every 32 steps one update on the same networks
as the library's (2×1024 MLPs) with plain eager PyTorch: a `torch.optim.Adam` per component with its
default per-tensor kernel, φ evaluated on s and s′ in two passes, the twin critics in separate passes,
the actor's loss back-propagated through the critics' weights (their gradients are computed and later
zeroed, as `loss.backward()` over the whole graph does), the target networks updated tensor by tensor.

The losses are written out here from METRA's equations, not taken from the library, so that a test
comparing the two compares two derivations of one update:
    r = (φ(s′) − φ(s))ᵀ z,   penalty = min(ε, 1 − ‖φ(s′) − φ(s)‖²)  (‖·‖² a mean over latent dims, or a sum),
    φ:  maximise E[r + λ·penalty] (λ fixed),          λ:  minimise log λ · E[penalty],
    Q:  ½ E[(Q_i(s, z, a) − y)²],  y = r + γ (1 − done) (min_i Q̄_i(s′, z, a′) − α log π(a′ | s′, z)),
    π:  minimise E[α log π(a | s, z) − min_i Q_i(s, z, a)],   α:  minimise −log α · E[log π + H̄],
    Q̄ ← (1 − τ) Q̄ + τ Q.
`done` marks the stored last step of a path (METRA's code stores it as terminal); a batch without a
"done" entry is read as one with no terminal steps.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch

from gisd.nn.members import unstack_members


def sample_tanh_normal(mean: torch.Tensor, log_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """a = tanh(u), u ~ N(μ, σ²) by reparameterisation, and log π(a) = Σ_i [log N(u_i; μ_i, σ_i²) − log(1 − a_i²)]
    (the change of variables of tanh) as METRA's garage computes it: 1 − a² clipped to [0, 1], plus 1e-6."""
    std = log_std.exp()
    u = mean + std * torch.randn_like(mean)
    log_normal = -0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    a = torch.tanh(u)
    log_jacobian = torch.log(torch.clip(1.0 - a.pow(2), 0.0, 1.0) + 1e-6)
    return a, (log_normal - log_jacobian).sum(-1)


def two_critics(twin) -> list:
    """The library's twin critic (one network of two members on a shared, fixed normaliser) as two networks."""
    return [type(twin)(copy.deepcopy(twin.trunk), head) for head in unstack_members(twin.head)]


class NaiveMetra:
    """METRA's update on copies of a SkillAgent's networks, written plainly."""

    def __init__(self, agent, lr: float = 1e-4):
        self.phi, self.actor = copy.deepcopy(agent.phi), copy.deepcopy(agent.actor)
        # the library computes its twin critics as one network of two members; here they are two networks
        self.qf1, self.qf2 = two_critics(agent.critic)
        self.target_qf1, self.target_qf2 = two_critics(agent.target)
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
            mean, log_std = self.actor(
                torch.as_tensor(obs[None], dtype=torch.float32, device=self.device),
                torch.as_tensor(z[None], device=self.device),
            )
            return torch.tanh(mean + log_std.exp() * torch.randn_like(mean))[0].cpu().numpy()

    def update(self, batch: dict) -> None:
        obs, next_obs, action, z = (
            torch.as_tensor(batch[k], dtype=torch.float32, device=self.device)
            for k in ("obs", "next_obs", "action", "skill")
        )
        if "done" in batch:
            done = torch.as_tensor(batch["done"], dtype=torch.float32, device=self.device).reshape(len(obs))
        else:
            done = torch.zeros(len(obs), device=self.device)

        # φ, then λ
        phi_s, phi_next = self.phi(obs), self.phi(next_obs)
        delta = phi_next - phi_s
        reward = (delta * z).sum(-1)
        sq_dist = (delta**2).mean(-1) if self.constraint == "mean" else (delta**2).sum(-1)
        penalty = torch.clamp(1.0 - sq_dist, max=self.slack)
        dual_lam = self.log_dual_lam.exp().detach()
        self.step("phi", -(reward + dual_lam * penalty).mean())
        self.step("dual", self.log_dual_lam * penalty.detach().mean())

        # the twin critics, on the reward of the updated φ
        with torch.no_grad():
            reward = ((self.phi(next_obs) - self.phi(obs)) * z).sum(-1)
            alpha = self.log_alpha.exp()
            next_action, next_log_prob = sample_tanh_normal(*self.actor(next_obs, z))
            next_q = torch.min(self.target_qf1(next_obs, z, next_action), self.target_qf2(next_obs, z, next_action))
            target = reward + self.discount * (1.0 - done) * (next_q - alpha * next_log_prob)
        qf_loss = (
            0.5 * ((self.qf1(obs, z, action) - target) ** 2).mean()
            + 0.5 * ((self.qf2(obs, z, action) - target) ** 2).mean()
        )
        self.step("qf", qf_loss)

        # the actor, then α
        new_action, log_prob = sample_tanh_normal(*self.actor(obs, z))
        q = torch.min(self.qf1(obs, z, new_action), self.qf2(obs, z, new_action))
        self.step("actor", (self.log_alpha.exp().detach() * log_prob - q).mean())
        self.step("alpha", -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean())

        with torch.no_grad():
            for target_net, net in ((self.target_qf1, self.qf1), (self.target_qf2, self.qf2)):
                for t, s in zip(target_net.parameters(), net.parameters()):
                    t.copy_((1 - self.tau) * t + self.tau * s)
