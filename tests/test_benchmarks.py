"""The naive baseline of `benchmarks/bench_training_loop.py` does METRA's mathematics, step for step as the
library's update: same networks, same batch and random draws, the same parameters after the step. The
naive loop writes METRA's losses out itself, so the comparison checks the library's update against a
second derivation of it."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import naive_metra  # noqa: E402
from gisd.agents.methods import build_agent  # noqa: E402
from gisd.agents.networks import split_twin  # noqa: E402
from gisd.training.config import preset  # noqa: E402
from naive_metra import NaiveMetra  # noqa: E402

torch.set_num_threads(1)


def metra_agent():
    torch.manual_seed(0)
    # τ well above METRA's 5e-3: one step then moves the targets by τ·lr ≈ 1e-4, far above the tolerance
    # below, so a missing or wrong target update shows
    cfg = preset("ant-metra").override(hidden=(64, 64), lr=1e-3, tau=0.1)
    return build_agent(cfg, (29,), 8, None, torch.device("cpu"))


def batch(seed, done=None):
    g = torch.Generator().manual_seed(seed)
    z = torch.nn.functional.normalize(torch.randn(32, 2, generator=g), dim=-1)
    out = {
        "obs": torch.randn(32, 29, generator=g),
        "next_obs": torch.randn(32, 29, generator=g),
        "action": torch.rand(32, 8, generator=g) * 2 - 1,
        "skill": z,
    }
    if done is not None:
        out["done"] = done
    return out


def every_third_step_terminal():
    return (torch.arange(32) % 3 == 0).float()


def pairs(agent, naive):
    (q1, q2), (t1, t2) = split_twin(agent.critic), split_twin(agent.target)
    return [
        (agent.phi, naive.phi),
        (agent.actor, naive.actor),
        (q1, naive.qf1),
        (q2, naive.qf2),
        (t1, naive.target_qf1),
        (t2, naive.target_qf2),
    ]


def assert_same_step(agent, naive):
    for ours, theirs in pairs(agent, naive):
        for (name, p), q in zip(ours.named_parameters(), theirs.parameters()):
            if ours is agent.phi and name.endswith(f"{len(ours.head) - 1}.bias"):
                continue  # φ's output bias cancels in φ(s′) − φ(s): its gradient is rounding noise, which Adam scales up
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=lambda m: f"{name}: {m}")
    torch.testing.assert_close(agent.log_dual_lam, naive.log_dual_lam)
    torch.testing.assert_close(agent.log_alpha, naive.log_alpha)


def run_both(agent, naive, steps, done=None):
    for i in range(steps):
        torch.manual_seed(100 + i)
        agent.update(batch(i, done))
        torch.manual_seed(100 + i)
        naive.update({k: v.numpy() for k, v in batch(i, done).items()})


@pytest.mark.parametrize("steps", [1, 3])
def test_naive_metra_takes_the_library_update_step(steps):
    agent = metra_agent()
    naive = NaiveMetra(agent, lr=1e-3)
    run_both(agent, naive, steps)
    assert_same_step(agent, naive)
    # and the step did move them (the comparison is not between two untouched copies)
    fresh = metra_agent()
    assert not torch.allclose(agent.critic.head.net[0].weight, fresh.critic.head.net[0].weight)
    moved = max(float((p - q).abs().max()) for p, q in zip(agent.target.parameters(), fresh.target.parameters()))
    assert moved > 1e-4  # ten times the tolerance: a target left in place would not pass


def test_naive_metra_writes_its_own_losses():
    """The reference shares the networks with the library, never its loss functions or its tanh-Gaussian."""
    text = Path(naive_metra.__file__).read_text()
    assert "gisd.agents" not in text and "losses." not in text and "tanh_gaussian" not in text


def naive_after_one_step(done=None, discount=None):
    naive = NaiveMetra(metra_agent(), lr=1e-3)
    if discount is not None:
        naive.discount = discount
    torch.manual_seed(100)
    naive.update({k: v.numpy() for k, v in batch(0, done).items()})
    return naive


def naive_parameters(naive):
    nets = (naive.phi, naive.actor, naive.qf1, naive.qf2, naive.target_qf1, naive.target_qf2)
    return [p.detach().clone() for net in nets for p in net.parameters()] + [
        naive.log_dual_lam.detach().clone(),
        naive.log_alpha.detach().clone(),
    ]


def test_a_batch_without_terminal_flags_bootstraps_everywhere():
    """y = r + γ (1 − done)(min Q̄ − α log π): no "done" entry is done = 0."""
    without = naive_parameters(naive_after_one_step())
    zeros = naive_parameters(naive_after_one_step(done=torch.zeros(32)))
    for a, b in zip(without, zeros):
        assert torch.equal(a, b)


def test_a_terminal_step_drops_the_bootstrap():
    """With done = 1 on every step the target is r alone: the same step as with γ = 0."""
    terminal = naive_parameters(naive_after_one_step(done=torch.ones(32)))
    no_discount = naive_parameters(naive_after_one_step(discount=0.0))
    bootstrapped = naive_parameters(naive_after_one_step())
    for a, b in zip(terminal, no_discount):
        assert torch.equal(a, b)
    assert any(not torch.equal(a, b) for a, b in zip(terminal, bootstrapped))


@pytest.mark.parametrize("steps", [1, 3])
def test_naive_metra_takes_the_library_update_step_with_terminal_steps(steps):
    """The stored last step of a path is terminal in both: y = r there."""
    agent = metra_agent()
    naive = NaiveMetra(agent, lr=1e-3)
    run_both(agent, naive, steps, every_third_step_terminal())
    assert_same_step(agent, naive)
