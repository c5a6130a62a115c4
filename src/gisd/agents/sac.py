"""Soft actor-critic: twin critics with target copies, a tanh-Gaussian actor, automatic entropy tuning.

One implementation for both policies that learn by SAC: the skill policy (`SkillAgent`, inputs x = (s, z)
and the reward of φ) and the downstream high-level policy (`gisd.downstream.HighLevelSAC`, inputs x = (s,)
and semi-MDP rewards). The networks take the conditioning inputs as separate arguments:
`actor(*x) -> (μ, log σ)`, `critic(*x, a) -> Q`, `critic.td_loss(*x, a, y)`.

The twin critics are one network of two members (`gisd.nn.members`, built by `twin_critic`): Q is (2, B),
one batched pass computes both, and member e is bit for bit the critic it would be alone.

A step runs the twin critics, then the actor (against the just-updated critics, whose own weights take
no gradient there), then α, then the Polyak update of the target critics.
"""

from __future__ import annotations

import copy
from contextlib import contextmanager

import numpy as np
import torch
from torch.autograd.graph import increment_version

from gisd.agents import losses
from gisd.nn import tanh_gaussian_sample
from gisd.nn.members import members_of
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

    def _step(self, name: str, loss: torch.Tensor) -> None:
        opt = self.optimizers[name]
        opt.zero_grad(set_to_none=True)
        with no_autocast(loss.device.type):  # the backward pass follows the forward's dtypes, never autocast's
            loss.backward()
        opt.step()


class SoftActorCritic(Learner):
    """The SAC half of a learner. Subclasses add their optimisers with `sac_optimizers` and may train
    further policies beside the actor (`extra_actor_loss`)."""

    def __init__(self, actor, critic, *, discount: float, tau: float, alpha_init: float, target_entropy: float):
        super().__init__()
        if members_of(critic) != 2:
            raise ValueError(f"SAC needs twin critics, one network of 2 members (twin_critic); got {members_of(critic)}")
        self.actor, self.critic = actor, critic
        self.target = copy.deepcopy(critic)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.log_alpha = torch.nn.Parameter(torch.tensor(float(np.log(alpha_init))))
        self.discount, self.tau, self.target_entropy = discount, tau, target_entropy

    def sac_optimizers(self, lr: float, device: torch.device) -> dict[str, torch.optim.Optimizer]:
        return {
            "critic": make_adam(self.critic.parameters(), lr, device),
            "actor": make_adam(self.actor.parameters(), lr, device),
            "alpha": make_adam([self.log_alpha], lr, device),
        }

    def min_q(self, *x_and_a):
        return self.critic(*x_and_a).amin(0)

    def extra_actor_loss(self, x: tuple, alpha: torch.Tensor) -> torch.Tensor | float:
        """Losses of further policies trained beside the actor, inside the actor step (critics frozen)."""
        return 0.0

    def sac_update(self, x: tuple, action: torch.Tensor, reward: torch.Tensor, next_x: tuple,
                   done: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """One step of the critics, the actor, α and the targets on transitions (x, a, r, x′, d), d = 1 where
        x′ ends a stored path (no bootstrap); returns detached scalars for logging."""
        with torch.no_grad():
            alpha = self.log_alpha.exp()
            next_action, next_log_prob = tanh_gaussian_sample(*self.actor(*next_x))
            next_q = self.target(*next_x, next_action).amin(0)
            target = losses.bellman_target(reward, next_q, next_log_prob, alpha, self.discount, done)
        critic_loss = self.critic.td_loss(*x, action, target)  # the sum of the two members' losses
        self._step("critic", critic_loss)

        # the critics only pass gradients to the action: their own weights need none here
        with frozen(self.critic):
            new_action, log_prob = tanh_gaussian_sample(*self.actor(*x))
            actor_loss = losses.actor_loss(self.min_q(*x, new_action), log_prob, alpha) + self.extra_actor_loss(x, alpha)
            self._step("actor", actor_loss)

        alpha_loss = losses.alpha_loss(self.log_alpha, log_prob, self.target_entropy)
        self._step("alpha", alpha_loss)

        losses.polyak_update(self.target, self.critic, self.tau)
        return {"loss/critic": critic_loss.detach(), "loss/actor": actor_loss.detach(), "loss/alpha": alpha_loss.detach(),
                "alpha": alpha, "q": target.mean(), "entropy": -log_prob.mean().detach()}
