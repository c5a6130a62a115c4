"""S seeds trained as one batched agent are S single-seed agents: the same updates, bit for bit, and each seed
exactly symmetric."""

import copy

import pytest
import torch

from gisd.agents.seeds import seed_state, stack_agents
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs import make, symmetry_of
from gisd.groups import FourierSpace
from gisd.training.config import preset
from gisd.training.trainer import build_agent

ENV = make("arena")
SYM = symmetry_of(ENV)
OBS = ENV.observation_space.shape[0]
VARIANTS = {"metra": ("arena-metra", {}), "equivariant": ("arena-gisd", {}), "partial": ("arena-gisd", {"policy": "partial"})}


def single(name: str, seed: int):
    base, changes = VARIANTS[name]
    cfg = preset(base).override(hidden=(32, 32), partial_free_hidden=(16, 16), **changes)
    torch.manual_seed(seed)
    return build_agent(cfg, ENV.observation_space.shape, 2, SYM, torch.device("cpu"))


def batches(S: int, steps: int, skill_dim: int, B: int = 64):
    g = torch.Generator().manual_seed(7)
    for _ in range(steps):
        yield {"obs": torch.randn(S, B, OBS, generator=g) * 5, "next_obs": torch.randn(S, B, OBS, generator=g) * 5,
               "action": torch.rand(S, B, 2, generator=g) * 2 - 1,
               "skill": torch.nn.functional.normalize(torch.randn(S, B, skill_dim, generator=g), dim=-1),
               "done": (torch.rand(S, B, generator=g) < 0.1).float()}


def trained(name: str, S: int = 3, steps: int = 2):
    """(the batched agent, the single agents) after the same `steps` updates, each seed with its own noise."""
    singles = [single(name, s) for s in range(S)]
    batched = stack_agents([copy.deepcopy(a) for a in singles])
    batched.generators = [torch.Generator().manual_seed(100 + s) for s in range(S)]
    for s, a in enumerate(singles):
        a.generators = [torch.Generator().manual_seed(100 + s)]
    metrics = []
    for batch in batches(S, steps, singles[0].skill_dim):
        mb = batched.update(batch)
        ms = [a.update({k: v[s] for k, v in batch.items()}) for s, a in enumerate(singles)]
        metrics.append((mb, ms))
    return batched, singles, metrics


@pytest.mark.parametrize("name", list(VARIANTS))
def test_a_batched_update_is_bitwise_the_seeds_single_updates(name):
    batched, singles, metrics = trained(name)
    for s, a in enumerate(singles):
        state, ref = seed_state(batched, a, s), a.training_state()
        assert state["modules"].keys() == ref["modules"].keys()
        for k, v in ref["modules"].items():
            assert torch.equal(state["modules"][k], v), k
        for opt, o in ref["optimizers"].items():
            assert o["state"], opt  # Adam has moments to compare
            for i, fields in o["state"].items():
                for f, v in fields.items():
                    assert torch.equal(state["optimizers"][opt]["state"][i][f], v), (opt, i, f)
    for mb, ms in metrics:
        for key in ms[0]:
            assert [float(mb[key][s]) for s in range(len(ms))] == [float(m[key]) for m in ms], key


def test_the_seeds_differ_so_the_comparison_is_not_of_one_network_copied():
    batched, singles, _ = trained("metra", S=2, steps=1)
    w = batched.critic.head.net[0].weight
    assert w.shape[0] == 4 and not torch.equal(w[0], w[2]) and not torch.equal(w[0], w[1])


@pytest.mark.parametrize("name", ["equivariant", "partial"])
def test_every_seed_of_a_batched_gisd_agent_stays_symmetric(name):
    batched, singles, _ = trained(name, S=2, steps=2)
    space = FourierSpace.from_spec(SYM.group, "rot1")
    (batch,) = batches(1, 1, 2, B=32)
    batch = {k: v[0] for k, v in batch.items()}
    for s in range(2):
        one = single(name, 50)  # another seed's networks, overwritten by seed s of the batched agent
        one.load_training_state(seed_state(batched, one, s))
        errs = agent_symmetry_errors(one, SYM, space.representation, batch)
        assert errs["phi"] < 1e-5 and errs["reward"] < 1e-5
        if name == "equivariant":
            assert errs["log_prob"] < 1e-4 and errs["critic"] < 1e-4


def test_stacking_refuses_what_it_cannot_batch():
    batched, singles, _ = trained("metra", S=2, steps=0)
    with pytest.raises(ValueError, match="single-seed"):
        stack_agents([batched])
    with pytest.raises(ValueError, match="seed index 2"):
        seed_state(batched, singles[0], 2)
    with pytest.raises(ValueError, match="at least one"):
        stack_agents([])
