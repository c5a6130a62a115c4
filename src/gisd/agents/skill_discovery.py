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

import numpy as np
import torch

from gisd.agents import losses
from gisd.agents.sac import SoftActorCritic, make_adam
from gisd.nn.precision import no_autocast

PRECISIONS = ("fp32", "bf16")


class NonFiniteError(RuntimeError):
    """A loss, reward or observation became NaN or infinite."""


class SkillAgent(SoftActorCritic):
    def __init__(
        self,
        phi,
        actor,
        critic,
        *,
        action_dim: int,
        skill_dim: int,
        lr: float,
        dual_lam_init: float,
        dual_slack: float,
        constraint: str,
        device: torch.device,
        variant,
        precision: str = "fp32",
        **sac,
    ):
        """:param sac: the SAC learner's own settings (`SoftActorCritic`: discount, tau, alpha_init,
        target_entropy, tanh_correction, seeds)."""
        super().__init__(actor, critic, **sac)
        self.variant = variant  # the SAC variant (`gisd.agents.methods.SacVariant`) the networks were built by
        actor.attach(critic)  # the actor may follow the critic it trains with (PE-SAC's gate)
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}; valid: {', '.join(PRECISIONS)}")
        self.precision = precision
        self.phi = phi
        self.log_dual_lam = torch.nn.Parameter(
            torch.full(() if self.seeds is None else (self.seeds,), float(np.log(dual_lam_init)))
        )
        self.skill_dim, self.action_dim = skill_dim, action_dim
        self.dual_slack, self.constraint = dual_slack, constraint
        self.to(device)
        self.device = device
        self.optimizers = {
            "phi": make_adam(self.phi.parameters(), lr, device),
            "dual": make_adam([self.log_dual_lam], lr, device),
            **self.sac_optimizers(lr, device),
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
        if deterministic:
            return torch.tanh(mean).cpu().numpy()
        noise = self.noise(mean)
        u = mean + log_std.exp() * (torch.randn_like(mean) if noise is None else noise)
        return torch.tanh(u).cpu().numpy()

    @torch.no_grad()
    def encode(self, obs: np.ndarray) -> np.ndarray:
        return self.phi(self._tensor(obs)).cpu().numpy()

    def _tensor(self, x) -> torch.Tensor:
        t = torch.as_tensor(x, device=self.device)
        return t if t.dtype == torch.uint8 else t.float()

    # ---------------------------------------------------------------- learning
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
        phi_loss = losses.phi_loss(reward, penalty, self.per_seed(dual_lam))
        self._step("phi", phi_loss)

        # 2. λ
        dual_loss = losses.dual_loss(self.log_dual_lam, penalty)
        self._step("dual", dual_loss)

        # 3–6. SAC (twin critics, actor, α, targets) on the reward of the updated φ
        with torch.no_grad():
            r = losses.skill_reward(*self.phi_pair(obs, next_obs), z)
        sac = self.sac_update((obs, z), action, r, (next_obs, z), batch.get("done"))
        sac.pop("q")
        return {
            "loss/phi": phi_loss.detach(),
            "loss/dual": dual_loss.detach(),
            **sac,
            "reward": r.mean(-1),
            "dual_lam": dual_lam.detach(),
            "phi_step": ((phi_next - phi_s) ** 2).sum(-1).sqrt().mean(-1).detach(),
        }

    def extra_actor_loss(self, x, alpha):
        """What the SAC variant trains beside the actor (PE-SAC: its free actor): the variant's to say."""
        return self.variant.extra_actor_loss(self, x, alpha)

    def phi_pair(self, obs, next_obs):
        """φ(s), φ(s′) in one forward pass (one larger matmul), always in float32: their difference is the
        reward, and bf16 hidden activations would round away a step that is small against the state."""
        with no_autocast(self.device.type):  # (the batch axis is -2: (B, ·), or (S, B, ·) for seed-batched runs)
            both = self.phi(torch.cat([obs, next_obs], dim=-2))
        n = obs.shape[-2]
        return both[..., :n, :], both[..., n:, :]


def check_finite(metrics: dict[str, float], step: int) -> None:
    bad = [k for k, v in metrics.items() if not np.isfinite(v)]
    if bad:
        raise NonFiniteError(f"non-finite {', '.join(bad)} at env step {step}")
