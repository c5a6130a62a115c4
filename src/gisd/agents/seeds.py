"""Many seeds of one configuration trained as one: every network's members are the seeds' networks.

    batched = stack_agents([build(seed) for seed in seeds])      # S single-seed agents -> one of S seeds
    batched.generators = [torch.Generator().manual_seed(s) for s in seeds]
    metrics = batched.update(batch)                              # batch tensors (S, B, ·); metrics (S,)
    seed_state(batched, template, s)                             # seed s's state as a single agent's

`SeedAgents` is the learner every skill run trains with: S seeds behind one interface whose inputs and
outputs carry a leading seed axis, one agent of S members for S > 1 and the seed's own agent for S = 1.

φ, the actor and the target critics of seed s are member s of their networks (`gisd.nn.members`), its twin
critics members 2s and 2s + 1 of the critic; λ and α are vectors over the seeds. One batched step computes
every seed's losses, sums them (the seeds' parameters are disjoint, so each gets exactly the gradient of
its own loss) and steps Adam, which is elementwise, once. Each seed's sampling noise comes from its own
generator. A member computes what its network alone computes, so a batched step is S single steps.
"""

from __future__ import annotations

import numpy as np
import torch

from gisd.agents.networks import MemberTrunks, SkillCritic
from gisd.agents.skill_discovery import SkillAgent
from gisd.nn.members import set_exact_members, stack_members


def stack_agents(agents: list[SkillAgent], exact: bool = False) -> SkillAgent:
    """One agent of len(agents) seeds whose seed s is agents[s] (networks, λ, α and optimiser state).

    :param exact: compute so that each seed's update is bit for bit its agent's alone (member by member where
        a batched kernel would sum or round otherwise, `gisd.nn.members`, `gisd.agents.sac.Adam`), 3-10 %
        slower; False (the default): one batched product per layer and one fused Adam call per parameter,
        each seed its agent alone up to rounding.
    """
    if not agents:
        raise ValueError("stack_agents needs at least one agent")
    first = agents[0]
    if any(isinstance(a.critic.trunk, MemberTrunks) for a in agents):
        raise ValueError("seed batching needs vector observations: pixel encoders are not batched over seeds")
    if any(a.seeds is not None for a in agents):
        raise ValueError("stack_agents takes single-seed agents")
    critic = SkillCritic(first.critic.trunk, stack_members([a.critic.head for a in agents]))
    critic.seeds = len(agents)
    opt = first.optimizers["phi"].param_groups[0]
    batched = SkillAgent(
        stack_members([a.phi for a in agents]),
        stack_members([a.actor for a in agents]),
        critic,
        action_dim=first.action_dim,
        skill_dim=first.skill_dim,
        lr=opt["lr"],
        discount=first.discount,
        tau=first.tau,
        alpha_init=1.0,
        target_entropy=first.target_entropy,
        tanh_correction=first.tanh_correction,
        dual_lam_init=1.0,
        dual_slack=first.dual_slack,
        constraint=first.constraint,
        device=first.device,
        variant=first.variant,
        precision=first.precision,
        seeds=len(agents),
    )
    batched.load_training_state(_stack_states([a.training_state() for a in agents], batched.training_state()))
    set_exact(batched, exact)
    return batched


def set_exact(agent: SkillAgent, exact: bool) -> SkillAgent:
    """The path of a batched agent's layers and optimisers: bit-identical to its seeds alone, or plain."""
    set_exact_members(agent, exact)  # φ, the actor, the critics and their targets
    for opt in agent.optimizers.values():
        opt.by_member = exact
    return agent


class SeedAgents:
    """The skill agents of S seeds as one learner: every input and output has a leading seed axis (S, ·).

    For S > 1 one agent of S members (`stack_agents`) computes all of them in each call; for S = 1 the seed's
    own agent does, unbatched, so a single run computes what any single agent computes (pixel encoders too,
    which are not batched over seeds). Seed s's noise comes from `generators[s]`.

    :ivar agent: the agent that computes (batched for S > 1). :ivar template: seed 0's single agent: the shapes
        and param groups of one seed's training state.
    """

    def __init__(self, agents: list[SkillAgent], generators: list[torch.Generator], exact: bool = False):
        self.seeds = len(agents)
        self.template = agents[0]
        self.agent = agents[0] if self.seeds == 1 else stack_agents(agents, exact=exact)
        self.agent.generators = list(generators)
        self.skill_dim = self.template.skill_dim

    def sample_skills(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.template.sample_skills(n, rng)

    def act(self, obs: np.ndarray, z: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions (S, N, A) for observations (S, N, ·) and skills (S, N, D)."""
        if self.seeds == 1:
            return self.agent.act(obs[0], z[0], deterministic=deterministic)[None]
        return self.agent.act(obs, z, deterministic=deterministic)

    def update(self, samples: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
        """One gradient step of every seed on its batch `samples[s]`; the logged scalars, each (S,)."""
        tensor = self.agent._tensor
        if self.seeds == 1:
            return {
                k: v.unsqueeze(0) for k, v in self.agent.update({k: tensor(v) for k, v in samples[0].items()}).items()
            }
        return self.agent.update({k: torch.stack([tensor(b[k]) for b in samples]) for k in samples[0]})

    def seed_state(self, s: int) -> dict:
        """Seed s's training state as a single agent's (`Learner.training_state`), as its checkpoint holds it."""
        return self.agent.training_state() if self.seeds == 1 else seed_state(self.agent, self.template, s)

    def load_seed_states(self, states: dict[int, dict]) -> None:
        """Seed s takes the single agent's training state states[s]; the seeds not in `states` keep theirs."""
        if self.seeds == 1:
            self.agent.load_training_state(states[0])
            return
        full = [states[s] if s in states else seed_state(self.agent, self.template, s) for s in range(self.seeds)]
        self.agent.load_training_state(_stack_states(full, self.agent.training_state()))

    def nonfinite_weights(self) -> dict[int, str]:
        """Per seed whose weights hold a NaN or infinite entry, the first such parameter or buffer."""
        ones, S = self.template.state_dict(), self.seeds
        out: dict[int, str] = {}
        for name, t in self.agent.state_dict().items():
            if not t.is_floating_point() or bool(torch.isfinite(t).all()):
                continue
            if S == 1 or t.shape == ones[name].shape:  # a tensor the seeds share
                bad = range(S)
            else:  # seed s's part: members s·k … (s + 1)·k − 1, or entry s of a per-seed scalar
                bad = (~torch.isfinite(t.reshape(S, -1)).all(1)).nonzero().flatten().tolist()
            for s in bad:
                out.setdefault(s, name)
        return out


def seed_state(batched: SkillAgent, template: SkillAgent, s: int) -> dict:
    """Seed s of a batched agent as the training state (`Learner.training_state`) of the single-seed `template`."""
    S = batched.seeds
    if S is None or not 0 <= s < S:
        raise ValueError(f"seed index {s} of an agent of {S} seeds")
    state, ones = batched.training_state(), template.training_state()
    out = {
        "modules": {k: _member(state["modules"][k], one, S, s) for k, one in ones["modules"].items()},
        "optimizers": {},
    }
    for name, opt in state["optimizers"].items():
        params = [p for g in template.optimizers[name].param_groups for p in g["params"]]
        per_param = {
            i: {f: v.clone() if f == "step" else _member(v, params[i], S, s) for f, v in fields.items()}
            for i, fields in opt["state"].items()
        }
        out["optimizers"][name] = {"state": per_param, "param_groups": ones["optimizers"][name]["param_groups"]}
    return out


# ---------------------------------------------------------------------------------------- state dicts
def _member(t: torch.Tensor, one: torch.Tensor, S: int, s: int) -> torch.Tensor:
    """Seed s's part of a batched tensor, shaped as `one`, the single agent's tensor."""
    if t.shape == one.shape:  # shared (a normaliser's statistics, an equivariant layer's index tables), or S = 1
        return t.clone()
    if one.dim() == 0:  # λ, α
        return t[s].clone()
    k = one.shape[0]  # the members a seed holds: 1, or 2 for the twin critics
    return t[s * k : (s + 1) * k].clone()


def _combine(ts: list[torch.Tensor], like: torch.Tensor) -> torch.Tensor:
    """The seeds' tensors as the batched one shaped as `like`: shared ones (equal shapes) once."""
    if ts[0].shape == like.shape:
        return ts[0].clone()
    return _stack_members(ts)


def _stack_states(states: list[dict], like: dict) -> dict:
    """The single agents' training states as the batched agent's (`like` gives its shapes and param groups)."""
    out = {
        "modules": {k: _combine([st["modules"][k] for st in states], t) for k, t in like["modules"].items()},
        "optimizers": {},
    }
    for name, opt in like["optimizers"].items():
        per_param = {}
        for i, first in states[0]["optimizers"][name]["state"].items():
            fields = [st["optimizers"][name]["state"][i] for st in states]
            per_param[i] = {
                f: v.clone() if f == "step" else _stack_members([fs[f] for fs in fields]) for f, v in first.items()
            }
        out["optimizers"][name] = {"state": per_param, "param_groups": opt["param_groups"]}
    return out


def _stack_members(ts: list[torch.Tensor]) -> torch.Tensor:
    return torch.stack(ts) if ts[0].dim() == 0 else torch.cat(ts)
