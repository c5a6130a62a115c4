"""The skill-learning core shared by METRA and GISD.

Both learn an encoder φ under the temporal-distance constraint ‖φ(s′) − φ(s)‖ ≤ 1 (dual variable λ) and
a skill policy π(a | s, z) by SAC on the reward (φ(s′) − φ(s))ᵀ z. GISD differs only in what
`build_networks` gives it: an equivariant φ_F into the Fourier space of the frequency mask, skills that
transform by that space's representation, and an equivariant or partially equivariant SAC. With an
equivariant φ_F the reward is invariant under the joint action, r(g·s, g·z, g·s′) = r(s, z, s′).

One gradient step runs, in METRA's order: φ, then λ, then the twin critics, then the actor, then α, then
the target critics; the SAC reward is recomputed with the just-updated φ.
"""

from __future__ import annotations

import copy
from contextlib import contextmanager

import numpy as np
import torch
from torch.autograd.graph import increment_version

from gisd.agents import losses
from gisd.nn import tanh_gaussian_sample
from gisd.nn.precision import no_autocast


@contextmanager
def frozen(*modules):
    """Parameters that take no gradient inside the block (restored after)."""
    params = [p for m in modules for p in m.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


PRECISIONS = ("fp32", "bf16")


def make_adam(params, lr: float, device: torch.device) -> torch.optim.Adam:
    """Adam with the fused kernel where torch has one (CPU, CUDA): one pass over all parameters instead of
    a loop of small ops per tensor, ~10x faster on 2×1024 networks on CPU. The same update rule.

    The fused kernel writes the parameters without bumping their version counters, which is how an
    equivariant layer knows its cached weights are stale (`gisd.nn.AssembledModule`): a hook bumps them
    after every step."""
    fused = torch.device(device).type in ("cpu", "cuda")
    opt = torch.optim.Adam(params, lr=lr, fused=fused)
    if fused:
        opt.register_step_post_hook(_bump_versions)
    return opt


def _bump_versions(opt: torch.optim.Optimizer, args, kwargs) -> None:
    increment_version([p for group in opt.param_groups for p in group["params"]])


class NonFiniteError(RuntimeError):
    """A loss, reward or observation became NaN or infinite."""


class Learner(torch.nn.Module):
    """Networks with named optimisers (`self.optimizers`), saved and restored together in checkpoints."""

    optimizers: dict[str, torch.optim.Optimizer]

    def training_state(self) -> dict:
        return {"modules": self.state_dict(), "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()}}

    def load_training_state(self, state: dict) -> None:
        self.load_state_dict(state["modules"])
        for k, o in self.optimizers.items():
            # the saved hyperparameters come back; the kernel choice (fused, foreach) stays this machine's
            kernels = [{f: g[f] for f in ("fused", "foreach") if f in g} for g in o.param_groups]
            o.load_state_dict(state["optimizers"][k])
            for group, kernel in zip(o.param_groups, kernels):
                group.update(kernel)


class SkillAgent(Learner):
    def __init__(self, phi, actor, critic1, critic2, *, action_dim: int, skill_dim: int, lr: float, discount: float,
                 tau: float, alpha_init: float, target_entropy: float, dual_lam_init: float, dual_slack: float,
                 constraint: str, device: torch.device, precision: str = "fp32"):
        super().__init__()
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}; valid: {', '.join(PRECISIONS)}")
        self.precision = precision
        self.phi, self.actor, self.critic1, self.critic2 = phi, actor, critic1, critic2
        self.target1, self.target2 = copy.deepcopy(critic1), copy.deepcopy(critic2)
        for p in list(self.target1.parameters()) + list(self.target2.parameters()):
            p.requires_grad_(False)
        self.log_dual_lam = torch.nn.Parameter(torch.tensor(float(np.log(dual_lam_init))))
        self.log_alpha = torch.nn.Parameter(torch.tensor(float(np.log(alpha_init))))
        self.skill_dim, self.action_dim = skill_dim, action_dim
        self.discount, self.tau, self.target_entropy = discount, tau, target_entropy
        self.dual_slack, self.constraint = dual_slack, constraint
        self.to(device)
        self.device = device
        adam = lambda params: make_adam(params, lr, device)  # noqa: E731
        self.optimizers = {
            "phi": adam(self.phi.parameters()),
            "dual": adam([self.log_dual_lam]),
            "critic": adam(list(self.critic1.parameters()) + list(self.critic2.parameters())),
            "actor": adam(self.actor.parameters()),
            "alpha": adam([self.log_alpha]),
        }

    # ---------------------------------------------------------------- acting
    def sample_skills(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """z uniform on the unit sphere of R^D (zero mean, as the objective needs)."""
        z = rng.standard_normal((n, self.skill_dim))
        return (z / np.linalg.norm(z, axis=-1, keepdims=True)).astype(np.float32)

    @torch.inference_mode()
    def act(self, obs: np.ndarray, z: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """a = tanh(μ + σ ε), or tanh(μ) when deterministic (no log-probability: acting needs none)."""
        mean, log_std = self.actor(self._tensor(obs), self._tensor(z))
        u = mean if deterministic else mean + log_std.exp() * torch.randn_like(mean)
        return torch.tanh(u).cpu().numpy()

    @torch.no_grad()
    def encode(self, obs: np.ndarray) -> np.ndarray:
        return self.phi(self._tensor(obs)).cpu().numpy()

    def _tensor(self, x) -> torch.Tensor:
        t = torch.as_tensor(x, device=self.device)
        return t if t.dtype == torch.uint8 else t.float()

    # ---------------------------------------------------------------- learning
    def _step(self, name: str, loss: torch.Tensor) -> None:
        opt = self.optimizers[name]
        opt.zero_grad(set_to_none=True)
        with no_autocast(self.device.type):  # the backward pass follows the forward's dtypes, never autocast's
            loss.backward()
        opt.step()

    def autocast(self):
        """The update's precision: bf16 autocasts the hidden layers' matmuls of the actor and critics (φ
        stays float32; see `phi_pair` and `gisd.nn.precision`)."""
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16")

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One gradient step of every component; returns detached scalars for logging."""
        with self.autocast():
            return self._update(batch)

    def _update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        obs, next_obs, action, z = batch["obs"], batch["next_obs"], batch["action"], batch["skill"]

        # 1. φ: maximise E[r + λ·penalty]
        phi_s, phi_next = self.phi_pair(obs, next_obs)
        reward = losses.skill_reward(phi_s, phi_next, z)
        penalty = losses.constraint_penalty(phi_s, phi_next, self.dual_slack, self.constraint)
        dual_lam = self.log_dual_lam.exp()
        phi_loss = losses.phi_loss(reward, penalty, dual_lam)
        self._step("phi", phi_loss)

        # 2. λ
        dual_loss = losses.dual_loss(self.log_dual_lam, penalty)
        self._step("dual", dual_loss)

        # 3. twin critics on the reward of the updated φ
        with torch.no_grad():
            r = losses.skill_reward(*self.phi_pair(obs, next_obs), z)
            alpha = self.log_alpha.exp()
            next_mean, next_log_std = self.actor(next_obs, z)
            next_action, next_log_prob = tanh_gaussian_sample(next_mean, next_log_std)
            next_q = torch.min(self.target1(next_obs, z, next_action), self.target2(next_obs, z, next_action))
            target = losses.bellman_target(r, next_q, next_log_prob, alpha, self.discount)
        critic_loss = self.critic1.td_loss(obs, z, action, target) + self.critic2.td_loss(obs, z, action, target)
        self._step("critic", critic_loss)

        # 4. actor (the critics only pass gradients to the action: their own weights need none here)
        with frozen(self.critic1, self.critic2):
            mean, log_std = self.actor(obs, z)
            new_action, log_prob = tanh_gaussian_sample(mean, log_std)
            actor_loss = losses.actor_loss(self.min_q(obs, z, new_action), log_prob, alpha)
            for m, s in self.actor.extra_policies(obs, z):  # PE-SAC: the free actor against the free critics
                a_k, lp_k = tanh_gaussian_sample(m, s)
                q_k = torch.min(self.critic1.free_value(obs, z, a_k), self.critic2.free_value(obs, z, a_k))
                actor_loss = actor_loss + losses.actor_loss(q_k, lp_k, alpha)
            self._step("actor", actor_loss)

        # 5. α
        alpha_loss = losses.alpha_loss(self.log_alpha, log_prob, self.target_entropy)
        self._step("alpha", alpha_loss)

        # 6. target critics
        losses.polyak_update(self.target1, self.critic1, self.tau)
        losses.polyak_update(self.target2, self.critic2, self.tau)

        return {
            "loss/phi": phi_loss.detach(), "loss/dual": dual_loss.detach(), "loss/critic": critic_loss.detach(),
            "loss/actor": actor_loss.detach(), "loss/alpha": alpha_loss.detach(),
            "reward": r.mean(), "dual_lam": dual_lam.detach(), "alpha": alpha,
            "phi_step": ((phi_next - phi_s) ** 2).sum(-1).sqrt().mean().detach(), "entropy": -log_prob.mean().detach(),
        }

    def phi_pair(self, obs, next_obs):
        """φ(s), φ(s′) in one forward pass (one larger matmul), always in float32: their difference is the
        reward, and bf16 hidden activations would round away a step that is small against the state."""
        with no_autocast(self.device.type):
            both = self.phi(torch.cat([obs, next_obs]))
        return both[: len(obs)], both[len(obs):]

    def min_q(self, obs, z, a):
        return torch.min(self.critic1(obs, z, a), self.critic2(obs, z, a))



def check_finite(metrics: dict[str, float], step: int) -> None:
    bad = [k for k, v in metrics.items() if not np.isfinite(v)]
    if bad:
        raise NonFiniteError(f"non-finite {', '.join(bad)} at env step {step}")
