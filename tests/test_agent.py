"""GISD's statements about the learner: the reward is invariant under the joint action, φ_F is
equivariant, the actor equivariant and the critics invariant — also after training steps — and PE-SAC's
gate moves toward the unconstrained model where symmetry breaks and back where it holds."""

import numpy as np
import pytest
import torch

from gisd.agents.methods import build_agent
from gisd.agents.networks import orbit_averaged_statistics
from gisd.agents.pe_sac import PartialCritic
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs.ant import ant_d4_symmetry, ant_symmetry
from gisd.groups import CyclicGroup, FourierSpace, regular_representation
from gisd.nn import act
from gisd.training.config import preset

torch.set_num_threads(1)


SYMMETRIES = {"C4": ("ant-gisd", ant_symmetry), "D4": ("ant-d4-gisd", ant_d4_symmetry)}  # the Ant's two declarations


def small_agent(policy="equivariant", algo="gisd", hidden=(32, 32), group="C4", **over):
    torch.manual_seed(0)
    name, symmetry = SYMMETRIES[group]
    sym = symmetry()
    cfg = preset(name).override(algo=algo, policy=policy, hidden=hidden, partial_free_hidden=(16,), **over)
    return build_agent(cfg, (29,), 8, sym, torch.device("cpu")), sym


def random_batch(n, skill_dim, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(n, 29, generator=g),
        "next_obs": torch.randn(n, 29, generator=g),
        "action": torch.rand(n, 8, generator=g) * 2 - 1,
        "skill": torch.nn.functional.normalize(torch.randn(n, skill_dim, generator=g), dim=-1),
    }


def randomise(module, seed=1):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.3)


def symmetry_errors(agent, sym, batch):
    return agent_symmetry_errors(agent, sym, FourierSpace.from_spec(sym.group, "rot1").representation, batch)


@pytest.mark.parametrize("group", SYMMETRIES)
def test_gisd_reward_is_invariant_under_the_joint_action_with_random_networks(group):
    agent, sym = small_agent(group=group)
    randomise(agent.phi)
    errs = symmetry_errors(agent, sym, random_batch(64, 2))
    assert errs["phi"] < 1e-5 and errs["reward"] < 1e-5


def test_metra_reward_is_not_invariant():
    """The test can fail: METRA's unconstrained φ gives a reward that changes under the group."""
    agent, sym = small_agent(algo="metra", policy="plain", skill_dim=2)
    randomise(agent.phi)
    errs = symmetry_errors(agent, sym, random_batch(64, 2))
    assert errs["reward"] > 1e-2


@pytest.mark.parametrize("group", SYMMETRIES)
@pytest.mark.parametrize("policy", ["equivariant", "partial"])
def test_actor_and_critics_stay_symmetric_after_training_steps(policy, group):
    agent, sym = small_agent(policy=policy, group=group)
    for i in range(5):
        agent.update(random_batch(64, 2, seed=i))
    errs = symmetry_errors(agent, sym, random_batch(32, 2, seed=99))
    assert errs["phi"] < 1e-5 and errs["reward"] < 1e-5
    if policy == "equivariant":
        assert errs["log_prob"] < 1e-4 and errs["critic"] < 1e-4
    # target critics track the trained critics and stay invariant too
    batch = random_batch(16, 2, seed=7)
    space = FourierSpace.from_spec(sym.group, "rot1")
    for g in sym.group.generators:  # the quarter turn, and D4's mirror
        with torch.no_grad():
            q = agent.target(batch["obs"], batch["skill"], batch["action"])
            gq = agent.target(
                act(sym.obs_rep, g, batch["obs"]),
                act(space.representation, g, batch["skill"]),
                act(sym.action_rep, g, batch["action"]),
            )
        if policy == "equivariant":
            assert float((q - gq).abs().max()) < 1e-4


@pytest.mark.parametrize("group", SYMMETRIES)
def test_plain_policy_breaks_equivariance(group):
    agent, sym = small_agent(policy="plain", group=group)
    randomise(agent.actor)
    randomise(agent.critic)
    errs = symmetry_errors(agent, sym, random_batch(32, 2))
    assert errs["log_prob"] > 1e-2 and errs["critic"] > 1e-2
    assert errs["reward"] < 1e-5  # φ_F stays equivariant under GISD whatever the policy


def test_partial_gate_moves_both_ways():
    """Fit PE-SAC's critic to a target that is invariant inside an invariant region and not outside it:
    from an undecided start, the gate rises where symmetry breaks and falls where it holds."""
    torch.manual_seed(0)
    rep = regular_representation(CyclicGroup(4)) * 2  # 8-d inputs
    critic = PartialCritic(rep, hidden=(32, 32), free_hidden=(64, 64), gate_hidden=(32,))
    with torch.no_grad():
        critic.gate_net[-1].bias.fill_(0.0)  # λ ≈ 0.5 everywhere
    opt = torch.optim.Adam(critic.parameters(), lr=3e-3)
    x = torch.randn(1024, 8)
    broken = x.norm(dim=-1) > 2.8  # an invariant region: orbits do not cross its border
    target = x.abs().mean(-1) + torch.where(broken, 2.0 * x[:, 1], torch.zeros_like(x[:, 1]))
    for _ in range(800):
        opt.zero_grad()
        critic.td_loss(x, target).backward()
        opt.step()
    with torch.no_grad():
        lam = critic.gate(x)
    assert lam[broken].mean() > 0.6, float(lam[broken].mean())
    assert lam[~broken].mean() < 0.4, float(lam[~broken].mean())


def test_orbit_averaged_statistics_keep_equivariance():
    sym = ant_symmetry()
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=29), rng.uniform(0.5, 2.0, size=29)
    m, s = orbit_averaged_statistics(mean, std, sym.obs_rep)
    x = rng.normal(size=(10, 29))
    for g in sym.group:
        np.testing.assert_allclose((sym.obs_rep.apply(g, x) - m) / s, sym.obs_rep.apply(g, (x - m) / s), atol=1e-12)
    # the raw statistics do not
    g = sym.group.elements[1]
    assert np.abs((sym.obs_rep.apply(g, x) - mean) / std - sym.obs_rep.apply(g, (x - mean) / std)).max() > 1e-2


def test_skills_are_uniform_on_the_sphere():
    agent, _ = small_agent()
    z = agent.sample_skills(4000, np.random.default_rng(0))
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1.0, atol=1e-6)
    assert np.abs(z.mean(0)).max() < 0.05


def test_a_float64_copy_of_the_pe_sac_actor_still_acts():
    """Evaluations copy the actor to float64; PE-SAC's actor reads the (float32) critic's gate."""
    import copy

    agent, _ = small_agent(policy="partial")
    actor64 = copy.deepcopy(agent.actor).double()
    batch = random_batch(4, 2)
    mean, log_std = actor64(batch["obs"].double(), batch["skill"].double())
    assert mean.dtype == torch.float64 and torch.isfinite(mean).all()


def test_a_deep_copy_of_a_pe_sac_agent_follows_its_own_critics_gate():
    # a copy's actor mixing by the original's critic would act as the original's gate says, not its own
    import copy

    agent, _ = small_agent(policy="partial")
    randomise(agent.actor.head.free, seed=2)  # the free actor acts otherwise than the equivariant one
    twin = copy.deepcopy(agent)
    batch = random_batch(16, 2)
    before = agent.actor(batch["obs"], batch["skill"])[0]
    assert torch.equal(twin.actor(batch["obs"], batch["skill"])[0], before)
    with torch.no_grad():
        twin.critic.head.gate_net[-1].bias.fill_(4.0)  # the copy's gate opens: its actor follows the free one
    opened = twin.actor(batch["obs"], batch["skill"])[0]
    assert torch.equal(agent.actor(batch["obs"], batch["skill"])[0], before)
    assert (opened - before).abs().max() > 1e-3
