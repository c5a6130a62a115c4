"""The naive baseline of `benchmarks/bench_training_loop.py` does METRA's mathematics, step for step as the
library's update: same networks, same batch and random draws, the same parameters after the step."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from naive_metra import NaiveMetra  # noqa: E402

from gisd.training.config import preset  # noqa: E402
from gisd.training.trainer import build_agent  # noqa: E402

torch.set_num_threads(1)


def metra_agent():
    torch.manual_seed(0)
    cfg = preset("ant-metra").override(hidden=(64, 64), lr=1e-3)
    return build_agent(cfg, (29,), 8, None, torch.device("cpu"))


def batch(seed):
    g = torch.Generator().manual_seed(seed)
    z = torch.nn.functional.normalize(torch.randn(32, 2, generator=g), dim=-1)
    return {"obs": torch.randn(32, 29, generator=g), "next_obs": torch.randn(32, 29, generator=g),
            "action": torch.rand(32, 8, generator=g) * 2 - 1, "skill": z}


@pytest.mark.parametrize("steps", [1, 3])
def test_naive_metra_takes_the_library_update_step(steps):
    agent = metra_agent()
    naive = NaiveMetra(agent, lr=1e-3)
    for i in range(steps):
        torch.manual_seed(100 + i)
        agent.update(batch(i))
        torch.manual_seed(100 + i)
        naive.update({k: v.numpy() for k, v in batch(i).items()})
    pairs = [(agent.phi, naive.phi), (agent.actor, naive.actor), (agent.critic1, naive.qf1), (agent.critic2, naive.qf2),
             (agent.target1, naive.target_qf1), (agent.target2, naive.target_qf2)]
    for ours, theirs in pairs:
        for (name, p), q in zip(ours.named_parameters(), theirs.parameters()):
            if ours is agent.phi and name.endswith(f"{len(ours.head) - 1}.bias"):
                continue  # φ's output bias cancels in φ(s′) − φ(s): its gradient is rounding noise, which Adam scales up
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=lambda m: f"{name}: {m}")
    torch.testing.assert_close(agent.log_dual_lam, naive.log_dual_lam)
    torch.testing.assert_close(agent.log_alpha, naive.log_alpha)
    # and the step did move them (the comparison is not between two untouched copies)
    assert not torch.allclose(agent.critic1.head.net[0].weight, metra_agent().critic1.head.net[0].weight)
