"""METRA as its official code builds it, and GISD on the same footing.

Each test pins one setting of the official code (REFERENCE.md §1) and fails if it is reverted: the policy's
tanh activations and initial log σ = 0, the zero biases, the std bounds, the terminal last step of a path in
the critic target, the official `ant_preset` numbers and fresh evaluation skills. Side by side on the same
Ant states, METRA's and GISD's networks start with the same action noise and the same output scales, and
PE-SAC starts as Equivariant SAC.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from torch import nn

from gisd.agents.methods import build_agent
from gisd.agents.networks import EquivariantActor, PlainActor, PlainCritic
from gisd.agents.pe_sac import PartialActor, PartialCritic
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs.ant import ant_symmetry
from gisd.envs.statistics import observation_statistics
from gisd.errors import UserError
from gisd.groups import FourierSpace
from gisd.nn import EquivariantLinear, act
from gisd.nn.policy import LOG_STD_BOUNDS
from gisd.training.buffer import EpisodeReplayBuffer
from gisd.training.config import Config, preset

torch.set_num_threads(1)
SYM = ant_symmetry()
ROT1 = FourierSpace.from_spec(SYM.group, "rot1").representation


def ant_states(n=256, seed=0) -> torch.Tensor:
    """Ant observations along random-action rollouts: the states the networks first see."""
    import gisd.envs as envs

    env = envs.make("ant")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = []
    for t in range(n):
        obs, *_ = env.step(rng.uniform(-1, 1, 8))
        out.append(obs)
        if t % 64 == 63:
            obs, _ = env.reset(seed=seed + t)
    env.close()
    return torch.as_tensor(np.array(out), dtype=torch.float32)


def agent_for(algo, policy="equivariant", hidden=(256, 256), seed=0, **over):
    torch.manual_seed(seed)
    kw = {"irreps": "rot1"} if algo == "gisd" else {}
    cfg = Config(env="ant", algo=algo, policy=policy, hidden=hidden, partial_free_hidden=(64, 64), **kw, **over)
    return build_agent(cfg, (29,), 8, SYM, torch.device("cpu"))


def linears(module):
    return [m for m in module.modules() if isinstance(m, (nn.Linear, EquivariantLinear))]


# ---------------------------------------------------------------- METRA's networks
def test_metras_policy_has_tanh_hidden_activations_and_phi_and_q_relu():
    agent = agent_for("metra", hidden=(32, 32))
    acts = lambda m: {type(x) for x in m.modules() if isinstance(x, (nn.Tanh, nn.ReLU))}  # noqa: E731
    assert acts(agent.actor) == {nn.Tanh}
    assert acts(agent.phi) == {nn.ReLU} and acts(agent.critic) == {nn.ReLU}


def test_gisd_uses_metras_nonlinearities():
    agent = agent_for("gisd", hidden=(32, 32))
    acts = lambda m: {type(x) for x in m.modules() if isinstance(x, (nn.Tanh, nn.ReLU))}  # noqa: E731
    assert acts(agent.actor) == {nn.Tanh}
    assert acts(agent.phi) == {nn.ReLU} and acts(agent.critic) == {nn.ReLU}


@pytest.mark.parametrize("algo", ["metra", "gisd"])
def test_every_bias_starts_at_zero(algo):
    agent = agent_for(algo, hidden=(32, 32))
    for net in (agent.phi, agent.actor, agent.critic):
        for layer in linears(net):
            b = layer.bias
            assert b is None or float(b.detach().abs().max()) == 0.0, layer


def test_metras_initialisation_is_xavier():
    """Hidden weights xavier-uniform (bounded by √(6/(n_in + n_out))), output weights xavier-normal."""
    torch.manual_seed(0)
    actor = PlainActor(40, 8, (1024, 1024))
    hidden = actor.trunk[2].weight
    bound = math.sqrt(6 / (1024 + 1024))
    hidden = hidden.detach()
    assert float(hidden.abs().max()) <= bound and float(hidden.abs().max()) > 0.99 * bound
    head = actor.mean_head.weight.detach() / 0.1  # xavier_normal_ex: xavier-normal times 0.1
    assert float(head.std()) == pytest.approx(math.sqrt(2 / (1024 + 8)), rel=0.05)
    assert float(head.abs().max()) > bound  # a normal draw, not bounded by the uniform's edge
    critic = PlainCritic(40, (1024, 1024))
    assert float(critic.net[2].weight.detach().std()) == pytest.approx(math.sqrt(2 / 2048), rel=0.02)
    assert float(critic.net[2].weight.detach().abs().max()) > math.sqrt(6 / 2048)


@pytest.mark.parametrize("cls", ["plain", "equivariant"])
def test_initial_log_std_is_zero_and_bounds_are_metras(cls):
    """log σ starts at 0 (init_std = 1) up to the heads' small weights, and σ stays in [1e-6, e²]."""
    torch.manual_seed(0)
    in_rep = SYM.obs_rep + ROT1
    actor = (
        PlainActor(in_rep.size, 8, (256, 256))
        if cls == "plain"
        else EquivariantActor(in_rep, SYM.action_rep, (256, 256))
    )
    x = torch.randn(512, in_rep.size)
    with torch.no_grad():
        _, log_std = actor(x)
    assert abs(float(log_std.mean())) < 0.1
    head = actor.log_std_head if cls == "plain" else actor.net.log_std_head
    with torch.no_grad():
        head.theta.mul_(1e4) if cls == "equivariant" else head.weight.mul_(1e4)
        if cls == "equivariant":
            head.clear_cache()
    with torch.no_grad():
        _, log_std = actor(x)
    assert float(log_std.min()) == pytest.approx(math.log(1e-6)) and float(log_std.max()) == pytest.approx(2.0)
    assert LOG_STD_BOUNDS == (math.log(1e-6), 2.0)


def test_the_last_step_of_a_path_is_terminal_in_the_target():
    buf = EpisodeReplayBuffer(4 * 5, 5, (3,), 2, 2, terminal_last_step=True)
    buf.add_episodes(
        np.random.rand(4, 6, 3).astype(np.float32), np.zeros((4, 5, 2), np.float32), np.ones((4, 2), np.float32)
    )
    rng = np.random.default_rng(0)
    for _ in range(5):
        e_t = buf.sample(64, rng)
        assert set(np.unique(e_t["done"])) == {0.0, 1.0}
    # a transition is terminal exactly when its next observation is the path's last
    rng = np.random.default_rng(1)
    b = buf.sample(500, rng)
    last = np.isclose(b["next_obs"][:, None], buf.obs[:, -1][None]).all(-1).any(-1)
    assert np.array_equal(b["done"] == 1, last)
    plain = EpisodeReplayBuffer(20, 5, (3,), 2, 2)
    plain.add_episodes(
        np.random.rand(4, 6, 3).astype(np.float32), np.zeros((4, 5, 2), np.float32), np.ones((4, 2), np.float32)
    )
    assert not plain.sample(200, np.random.default_rng(2))["done"].any()


def test_the_skill_agents_target_drops_the_bootstrap_on_terminal_steps():
    """With done = 1 the critics regress onto r alone: their loss does not depend on the target critics."""
    agent = agent_for("metra", hidden=(16, 16))
    g = torch.Generator().manual_seed(0)
    batch = {
        "obs": torch.randn(32, 29, generator=g),
        "next_obs": torch.randn(32, 29, generator=g),
        "action": torch.rand(32, 8, generator=g) * 2 - 1,
        "skill": nn.functional.normalize(torch.randn(32, 2, generator=g), dim=-1),
        "done": torch.ones(32),
    }
    seen = {}
    original = agent.critic.td_loss

    def spy(obs, z, a, target):
        seen["target"] = target.clone()
        return original(obs, z, a, target)

    agent.critic.td_loss = spy
    with torch.no_grad():
        for p in agent.target.parameters():
            p.add_(100.0)  # a huge bootstrap that must not reach the target
    agent.update(batch)
    with torch.no_grad():
        phi_s, phi_n = agent.phi_pair(batch["obs"], batch["next_obs"])
    # the target is the reward of the φ that was just updated, and nothing else
    torch.testing.assert_close(seen["target"], ((phi_n - phi_s) * batch["skill"]).sum(-1), rtol=1e-5, atol=1e-6)


def test_the_default_config_marks_terminal_last_steps_and_draws_fresh_skills():
    cfg = Config()
    assert cfg.terminal_last_step is True and cfg.eval_skill_draw == "fresh"
    assert (cfg.actor_activation, cfg.init, cfg.log_std, cfg.obs_stats) == ("tanh", "xavier", "clamp", "official")


def test_the_preset_statistics_are_metras_official_numbers():
    mean, std = observation_statistics("ant")
    assert mean.shape == std.shape == (29,)
    assert (
        mean[2] == pytest.approx(0.7022248)
        and mean[3] == pytest.approx(0.8454677)
        and mean[28] == pytest.approx(0.27756855)
    )
    assert (
        std[0] == pytest.approx(0.62473416)
        and std[21] == pytest.approx(4.502961)
        and std[28] == pytest.approx(4.3704395)
    )
    # the sums of REFERENCE.md's 29 numbers: any recomputed statistic differs from them
    assert float(mean.sum()) == pytest.approx(1.54301821, abs=1e-7)
    assert float(std.sum()) == pytest.approx(48.8449907, abs=1e-6)


def test_metras_preset_agent_normalises_with_the_official_numbers():
    agent = agent_for("metra", hidden=(16, 16), normalize_obs="preset")
    mean, std = observation_statistics("ant")
    for net in (agent.phi, agent.actor, agent.critic):
        norm = net.trunk.module
        assert norm.active
        np.testing.assert_allclose(norm.mean.numpy(), mean, rtol=1e-6)
        np.testing.assert_allclose(norm.std.numpy(), std, rtol=1e-6)


def test_evaluation_skills_are_drawn_fresh_at_every_evaluation(tmp_path):
    from gisd.training.trainer import Trainer

    cfg = preset("arena-gisd").override(steps=1600, progress=False)
    trainer = Trainer(cfg, tmp_path / "fresh")
    (r,) = trainer.records
    first = trainer.evaluation_skills(r)
    r.epoch = 5
    later = trainer.evaluation_skills(r)
    assert first.shape == later.shape == (48, 2)
    assert not np.allclose(first, later)
    np.testing.assert_array_equal(later, trainer.evaluation_skills(r))  # reproducible, so a resumed run draws the same
    trainer.close()
    fixed = Trainer(cfg.override(eval_skill_draw="fixed"), tmp_path / "fixed")
    (r,) = fixed.records
    a = fixed.evaluation_skills(r)
    r.epoch = 5
    np.testing.assert_array_equal(a, fixed.evaluation_skills(r))
    fixed.close()


# ---------------------------------------------------------------- side by side on the same Ant states
def output_scales(algo, policy, states, seeds=range(32)):
    rng = np.random.default_rng(0)
    z = torch.as_tensor(rng.standard_normal((len(states), 2)), dtype=torch.float32)
    z = z / z.norm(dim=-1, keepdim=True)
    log_std, phi, q = [], [], []
    for seed in seeds:
        agent = agent_for(algo, policy, hidden=(128, 128), seed=seed)  # xavier's scale does not depend on the width
        with torch.no_grad():
            mean, ls = agent.actor(states, z)
            log_std.append(float(ls.mean()))
            phi.append(float(agent.phi(states).pow(2).mean().sqrt()))
            q.append(float(agent.critic(states, z, torch.tanh(mean))[0].pow(2).mean().sqrt()))
    return np.mean(log_std), np.mean(phi), np.mean(q)


@pytest.mark.parametrize("policy", ["equivariant", "partial"])
def test_metra_and_gisd_start_with_the_same_noise_and_output_scales(policy):
    states = ant_states()
    m_ls, m_phi, m_q = output_scales("metra", "plain", states)
    g_ls, g_phi, g_q = output_scales("gisd", policy, states)
    assert abs(m_ls) < 0.1 and abs(g_ls - m_ls) < 0.1
    assert abs(g_phi / m_phi - 1) < 0.25, (g_phi, m_phi)
    assert abs(g_q / m_q - 1) < 0.25, (g_q, m_q)


def test_the_squashed_log_std_ablation_starts_with_less_noise():
    """The test can fail: the old tanh-squashed log σ starts near −1.5, four times less action noise."""
    states = ant_states(64)
    z = nn.functional.normalize(torch.randn(64, 2), dim=-1)
    agent = agent_for("gisd", log_std="squash")
    with torch.no_grad():
        assert float(agent.actor(states, z)[1].mean()) < -1.0


# ---------------------------------------------------------------- PE-SAC starts as Equivariant SAC
def test_pe_sac_starts_as_equivariant_sac():
    agent = agent_for("gisd", "partial", hidden=(64, 64))
    g = torch.Generator().manual_seed(3)
    obs, z = torch.randn(256, 29, generator=g) * 2, nn.functional.normalize(torch.randn(256, 2, generator=g), dim=-1)
    a = torch.rand(256, 8, generator=g) * 2 - 1
    actor, critic = agent.actor.head, agent.critic.head
    assert isinstance(actor, PartialActor) and isinstance(critic, PartialCritic)
    x = agent.actor.inputs(obs, z)
    with torch.no_grad():
        mean, log_std = actor(x)
        mean_eq, log_std_eq = actor.equivariant(x)
        assert float((torch.tanh(mean) - torch.tanh(mean_eq)).abs().max()) <= 1e-3
        assert float((log_std - log_std_eq).abs().max()) <= 1e-3
        xa = agent.critic.inputs(obs, z, a)
        q, q_inv = critic(xa), critic.invariant(xa)
        assert float((q - q_inv).abs().max()) <= 1e-3 * max(1.0, float(q_inv.abs().max()))
    # and so it is equivariant at initialisation: deterministic actions move with the group
    with torch.no_grad():
        base = torch.tanh(agent.actor(obs, z)[0])
        err = max(
            float(
                (
                    torch.tanh(agent.actor(act(SYM.obs_rep, g_, obs), act(ROT1, g_, z))[0])
                    - act(SYM.action_rep, g_, base)
                )
                .abs()
                .max()
            )
            for g_ in SYM.group
        )
    assert err <= 1e-3


# ---------------------------------------------------------------- exactness guards
def test_gisd_with_metras_preset_statistics_is_refused_naming_orbit():
    with pytest.raises(UserError, match="orbit"):
        Config(env="ant", algo="gisd", normalize_obs="preset").validate()
    Config(env="ant", algo="gisd", normalize_obs="orbit").validate()
    Config(env="ant", algo="metra", normalize_obs="preset").validate()


def test_the_cli_refuses_gisd_with_preset_normalisation_before_any_work(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gisd.cli",
            "train",
            "--preset",
            "ant-gisd",
            "--set",
            "normalize_obs=preset",
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "orbit" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    "field, value",
    [
        ("actor_activation", "gelu"),
        ("init", "kaiming"),
        ("log_std", "soft"),
        ("obs_stats", "mine"),
        ("eval_skill_draw", "sometimes"),
    ],
)
def test_an_unknown_value_of_a_new_field_lists_the_valid_ones(field, value):
    with pytest.raises(UserError, match=rf"unknown {field} '{value}'; valid: "):
        Config(**{field: value}).validate()


def test_a_run_made_before_the_official_networks_is_refused_on_resume(tmp_path):
    from gisd.training.trainer import Trainer

    cfg = preset("arena-metra").override(steps=1600, progress=False)
    old = cfg.to_dict()
    for name in ("actor_activation", "init", "log_std", "terminal_last_step", "obs_stats", "eval_skill_draw"):
        old.pop(name)
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "config.json").write_text(json.dumps(old))
    with (
        pytest.raises(UserError, match="predates METRA's official networks"),
        Trainer(cfg, tmp_path / "old", resume=True),
    ):
        pass


def test_an_orbit_normalised_gisd_agent_is_exactly_symmetric():
    agent = agent_for("gisd", "equivariant", hidden=(32, 32), normalize_obs="orbit")
    g = torch.Generator().manual_seed(0)
    batch = {
        "obs": torch.randn(64, 29, generator=g),
        "next_obs": torch.randn(64, 29, generator=g),
        "action": torch.rand(64, 8, generator=g) * 2 - 1,
        "skill": nn.functional.normalize(torch.randn(64, 2, generator=g), dim=-1),
    }
    errs = agent_symmetry_errors(agent, SYM, ROT1, batch)
    assert max(errs.values()) < 1e-5, errs


def test_repeated_set_flags_all_take_effect():
    """`--set a=1 --set b=2` sets both (a second flag used to replace the first, silently)."""
    import argparse

    from gisd.commands import train

    parser = argparse.ArgumentParser()
    train.register(parser.add_subparsers())
    args = parser.parse_args(
        ["train", "--preset", "ant-metra", "--set", "normalize_obs=none", "--set", "threads=1", "lr=3e-4"]
    )
    cfg, _ = train.resolve_config(args)
    assert (cfg.normalize_obs, cfg.threads, cfg.lr) == ("none", 1, 3e-4)
