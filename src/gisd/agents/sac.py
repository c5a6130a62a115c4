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
from torch.optim.adam import adam

from gisd.agents import losses
from gisd.nn import TANH_CORRECTIONS, tanh_gaussian_sample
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


FUSED_LANES = 16
"""The widest vector of float32 numbers a CPU kernel steps at once (AVX-512: 16; AVX2: 8, which divides it)."""


class Adam(torch.optim.Adam):
    """Adam with the fused kernel where torch has one (CPU, CUDA): one pass over all parameters instead of
    a loop of small ops per tensor, ~10x faster on 2×1024 networks on CPU. The same update rule.

    The fused CPU kernel steps a tensor in vector instructions and its last few numbers one at a time, which
    round differently. A seed batch's tensor of S members and the same tensor of one run alone could take the
    two paths: 4 seeds' 2-number output biases make 8 numbers, a full AVX2 vector, where one run's 2 take the
    scalar path. So a parameter whose member (its slice along the first axis, `gisd.nn.members`) is not a whole
    number of vectors (`FUSED_LANES` numbers) is stepped by the same kernel member by member, each member as
    the tensor it is in a run alone: the output biases, λ and α, a few hundred numbers in all. Every member of
    the other parameters is a run of whole vectors, batched or alone. On a CPU a seed of a batch thus gets the
    update it gets alone, and a single run the update it got before. The state dict is torch's Adam's.

    (The fused kernel writes the parameters without bumping their version counters, which is how an
    equivariant layer knows its cached weights are stale: `gisd.nn.cache` hooks every optimiser's step to bump
    them.)"""

    by_member = True
    """Step the parameters whose members are not whole vectors member by member (False: every parameter in
    one fused call, a seed batch's faster path, each member its run alone up to rounding)."""

    def __init__(self, params, lr: float, device: torch.device):
        super().__init__(params, lr=lr, fused=torch.device(device).type in ("cpu", "cuda"))

    @staticmethod
    def whole_vectors(p: torch.Tensor) -> bool:
        """Whether every member of `p` is a whole number of `FUSED_LANES`-number vectors."""
        return p.dim() > 0 and p[0].numel() % FUSED_LANES == 0

    @staticmethod
    def members(t: torch.Tensor) -> list[torch.Tensor]:
        """Views of a tensor's members (its slices along the first axis; a scalar is one member)."""
        return [t.view(1)] if t.dim() == 0 else list(t.unbind(0))

    @torch.no_grad()
    def step(self, closure=None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            lists = ([], [], [], [], [], [])  # params, grads, exp_avgs, exp_avg_sqs, max_exp_avg_sqs, steps
            has_complex = self._init_group(group, *lists)
            by_member = [self.by_member and group["fused"] and not self.whole_vectors(p) for p in lists[0]]
            whole = [i for i, m in enumerate(by_member) if not m]
            rest = [i for i, m in enumerate(by_member) if m]
            self._adam(group, has_complex, *([t[i] for i in whole] if t else [] for t in lists))
            if rest:  # member by member: each member's slice of the parameter and of its state, with its own step
                sliced = [[m for i in rest for m in self.members(lists[k][i])] if lists[k] else [] for k in range(5)]
                counts = [len(self.members(lists[0][i])) for i in rest]
                own_steps = [lists[5][i].clone() for i, n in zip(rest, counts) for _ in range(n)]
                self._adam(group, has_complex, *sliced, own_steps)
                for i, first in zip(rest, np.cumsum([0, *counts[:-1]])):
                    lists[5][i].copy_(own_steps[first])  # every member counted the same step
        return loss

    def _adam(self, group, has_complex, params, grads, exp_avgs, exp_avg_sqs, max_exp_avg_sqs, steps) -> None:
        if not params:
            return
        beta1, beta2 = group["betas"]
        adam(
            params, grads, exp_avgs, exp_avg_sqs, max_exp_avg_sqs, steps,
            amsgrad=group["amsgrad"], has_complex=has_complex, beta1=beta1, beta2=beta2, lr=group["lr"],
            weight_decay=group["weight_decay"], eps=group["eps"], maximize=group["maximize"],
            foreach=group["foreach"], capturable=group["capturable"], differentiable=group["differentiable"],
            fused=group["fused"], grad_scale=getattr(self, "grad_scale", None),
            found_inf=getattr(self, "found_inf", None), decoupled_weight_decay=group["decoupled_weight_decay"],
        )  # fmt: skip


def make_adam(params, lr: float, device: torch.device) -> Adam:
    """The project's Adam (`Adam`: fused where torch has the kernel, seed-batch safe)."""
    return Adam(params, lr, device)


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
        # a seed-batched loss is one per seed; their sum gives each seed's disjoint parameters its own gradient
        loss = loss.sum() if loss.dim() else loss
        opt = self.optimizers[name]
        opt.zero_grad(set_to_none=True)
        with no_autocast(loss.device.type):  # the backward pass follows the forward's dtypes, never autocast's
            loss.backward()
        opt.step()


class SoftActorCritic(Learner):
    """The SAC half of a learner. Subclasses add their optimisers with `sac_optimizers` and may train
    further policies beside the actor (`extra_actor_loss`).

    :param seeds: None for one run; S for S independent runs trained in one batched step (`gisd.agents.seeds`):
        every network has S members (the critic 2S, seed s's twins at 2s and 2s + 1), inputs carry a leading seed
        axis (S, B, ·), α is (S,), and each seed's noise comes from its own generator in `generators`.
    """

    def __init__(
        self,
        actor,
        critic,
        *,
        discount: float,
        tau: float,
        alpha_init: float,
        target_entropy: float,
        tanh_correction: str = "metra",
        seeds: int | None = None,
    ):
        super().__init__()
        if tanh_correction not in TANH_CORRECTIONS:
            raise ValueError(f"unknown tanh_correction {tanh_correction!r}; valid: {', '.join(TANH_CORRECTIONS)}")
        self.tanh_correction = tanh_correction
        twins = 2 * (seeds or 1)
        if members_of(critic) != twins:
            raise ValueError(
                f"SAC needs twin critics, one network of {twins} members (twin_critic); got {members_of(critic)}"
            )
        self.actor, self.critic = actor, critic
        self.target = copy.deepcopy(critic)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.seeds = seeds
        self.generators: list[torch.Generator] | None = None
        shape = () if seeds is None else (seeds,)
        self.log_alpha = torch.nn.Parameter(torch.full(shape, float(np.log(alpha_init))))
        self.discount, self.tau, self.target_entropy = discount, tau, target_entropy

    # ---------------------------------------------------------------- the seed axis
    def per_seed(self, t: torch.Tensor) -> torch.Tensor:
        """A per-seed scalar (S,) as (S, 1), to broadcast over the batch; unchanged for one run."""
        return t if self.seeds is None else t.unsqueeze(-1)

    def twin_min(self, q: torch.Tensor) -> torch.Tensor:
        """min over each seed's twins: (2, B) -> (B,), or (2S, B) -> (S, B)."""
        return q.amin(0) if self.seeds is None else q.unflatten(0, (self.seeds, 2)).amin(1)

    def twin_sum(self, per_member: torch.Tensor) -> torch.Tensor:
        """The sum of each seed's twins' losses: (2,) -> (), or (2S,) -> (S,)."""
        return per_member.sum() if self.seeds is None else per_member.unflatten(0, (self.seeds, 2)).sum(1)

    def noise(self, mean: torch.Tensor) -> torch.Tensor | None:
        """ε for a reparameterised sample of the shape of `mean`: None (torch's global generator) unless
        `generators` are set, one per seed, whose draws are stacked over the seed axis."""
        if self.generators is None:
            return None
        if self.seeds is None:
            (g,) = self.generators
            return torch.randn(mean.shape, generator=g, device=mean.device, dtype=mean.dtype)
        return torch.stack(
            [torch.randn(mean.shape[1:], generator=g, device=mean.device, dtype=mean.dtype) for g in self.generators]
        )

    def sample(self, mean: torch.Tensor, log_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return tanh_gaussian_sample(mean, log_std, noise=self.noise(mean), correction=self.tanh_correction)

    def sac_optimizers(self, lr: float, device: torch.device) -> dict[str, torch.optim.Optimizer]:
        return {
            "critic": make_adam(self.critic.parameters(), lr, device),
            "actor": make_adam(self.actor.parameters(), lr, device),
            "alpha": make_adam([self.log_alpha], lr, device),
        }

    def min_q(self, *x_and_a):
        return self.twin_min(self.critic(*x_and_a))

    def extra_actor_loss(self, x: tuple, alpha: torch.Tensor) -> torch.Tensor | float:
        """Losses of further policies trained beside the actor, inside the actor step (critics frozen)."""
        return 0.0

    def sac_update(
        self, x: tuple, action: torch.Tensor, reward: torch.Tensor, next_x: tuple, done: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """One step of the critics, the actor, α and the targets on transitions (x, a, r, x′, d), d = 1 where
        x′ ends a stored path (no bootstrap); returns detached scalars for logging."""
        with torch.no_grad():
            alpha_now = self.log_alpha.exp()
            alpha = self.per_seed(alpha_now)
            next_action, next_log_prob = self.sample(*self.actor(*next_x))
            next_q = self.twin_min(self.target(*next_x, next_action))
            target = losses.bellman_target(reward, next_q, next_log_prob, alpha, self.discount, done)
        critic_loss = self.twin_sum(self.critic.td_loss(*x, action, target))  # each seed: the sum of its twins' losses
        self._step("critic", critic_loss)

        # the critics only pass gradients to the action: their own weights need none here
        with frozen(self.critic):
            new_action, log_prob = self.sample(*self.actor(*x))
            actor_loss = losses.actor_loss(self.min_q(*x, new_action), log_prob, alpha) + self.extra_actor_loss(
                x, alpha
            )
            self._step("actor", actor_loss)

        alpha_loss = losses.alpha_loss(self.per_seed(self.log_alpha), log_prob, self.target_entropy)
        self._step("alpha", alpha_loss)

        losses.polyak_update(self.target, self.critic, self.tau)
        return {
            "loss/critic": critic_loss.detach(),
            "loss/actor": actor_loss.detach(),
            "loss/alpha": alpha_loss.detach(),
            "alpha": alpha_now,
            "q": target.mean(-1),
            "entropy": -log_prob.mean(-1).detach(),
        }
