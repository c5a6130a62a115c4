"""METRA's last two details, as its official code has them: the policy's output heads start at a tenth of
xavier-normal (`xavier_normal_ex`), and log π(a) takes the tanh correction log(clip(1 − tanh(u)², 0, 1) + 1e-6)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from gisd.agents.methods import build_agent
from gisd.agents.networks import EquivariantActor, NetworkStyle, PlainActor
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs.ant import ant_symmetry
from gisd.errors import UserError
from gisd.groups import FourierSpace
from gisd.nn.policy import tanh_gaussian_log_prob, tanh_gaussian_sample, tanh_log_det
from gisd.training.config import Config, preset

torch.set_num_threads(1)
SYM = ant_symmetry()
ROT1 = FourierSpace.from_spec(SYM.group, "rot1").representation


def ant_start_states(n=64) -> np.ndarray:
    import gisd.envs as envs

    env = envs.make("ant")
    obs = np.stack([env.reset(seed=i)[0] for i in range(n)]).astype(np.float32)
    env.close()
    return obs


def untrained_action_rms(name: str, **over) -> float:
    cfg = preset(name).override(**over)
    torch.manual_seed(0)
    agent = build_agent(cfg, (29,), 8, SYM, torch.device("cpu"))
    obs = ant_start_states()
    z = np.random.default_rng(0).standard_normal((len(obs), agent.skill_dim))
    z = (z / np.linalg.norm(z, axis=1, keepdims=True)).astype(np.float32)
    return float(np.sqrt((agent.act(obs, z, deterministic=True) ** 2).mean()))


# ---------------------------------------------------------------- the heads' scale
def test_the_default_head_scale_and_tanh_correction_are_metras():
    cfg = Config()
    assert cfg.policy_head_scale == 0.1 and cfg.tanh_correction == "metra"
    assert NetworkStyle().head_scale == 0.1


@pytest.mark.parametrize("equivariant", [False, True])
def test_both_heads_start_at_a_tenth_of_their_xavier_draw(equivariant):
    in_rep = SYM.obs_rep + ROT1

    def build(scale):
        torch.manual_seed(0)
        style = NetworkStyle(head_scale=scale)
        if equivariant:
            return EquivariantActor(in_rep, SYM.action_rep, (64, 64), style).net
        return PlainActor(in_rep.size, 8, (64, 64), style)

    small, plain = build(0.1), build(1.0)
    for name in ("mean_head", "log_std_head"):
        for p, q in zip(getattr(small, name).parameters(), getattr(plain, name).parameters()):
            torch.testing.assert_close(p, 0.1 * q)
    for p, q in zip(small.trunk.parameters(), plain.trunk.parameters()):
        torch.testing.assert_close(p, q)  # the trunk is untouched


@pytest.mark.parametrize("name", ["ant-metra", "ant-gisd-paper"])
def test_an_untrained_policy_acts_near_zero_on_ant_start_states(name):
    """METRA's scale: tanh(μ) ~ 0.02 rms, about a tenth of the plain xavier heads' ~0.17."""
    small, plain = untrained_action_rms(name), untrained_action_rms(name, policy_head_scale=1.0)
    assert small < 0.03 < 0.1 < plain
    assert small / plain == pytest.approx(0.1, rel=0.15)


def test_metra_and_gisd_start_with_the_same_action_scale():
    metra, gisd = untrained_action_rms("ant-metra"), untrained_action_rms("ant-gisd-paper")
    assert abs(gisd / metra - 1) < 0.25, (metra, gisd)


def test_a_small_head_keeps_the_gisd_agent_exactly_symmetric():
    torch.manual_seed(0)
    cfg = Config(env="ant", algo="gisd", irreps="rot1", hidden=(64, 64))
    agent = build_agent(cfg, (29,), 8, SYM, torch.device("cpu"))
    g = torch.Generator().manual_seed(0)
    obs = torch.as_tensor(ant_start_states(32))
    batch = {
        "obs": obs,
        "next_obs": obs + 0.01 * torch.randn(obs.shape, generator=g),
        "action": torch.rand(32, 8, generator=g) * 2 - 1,
        "skill": torch.nn.functional.normalize(torch.randn(32, 2, generator=g), dim=-1),
    }
    errs = agent_symmetry_errors(agent, SYM, ROT1, batch)
    assert max(errs.values()) < 1e-5, errs


# ---------------------------------------------------------------- the tanh correction
def test_metras_correction_is_the_clipped_log_with_its_epsilon():
    u = torch.tensor([0.0, 0.5, -2.0, 4.0, 20.0, -30.0])
    expected = torch.log((1 - torch.tanh(u) ** 2).clamp(0, 1) + 1e-6)
    torch.testing.assert_close(tanh_log_det(u, "metra"), expected)
    assert float(tanh_log_det(torch.tensor(20.0), "metra")) == pytest.approx(math.log(1e-6), abs=1e-6)


def test_the_two_corrections_agree_below_five_and_part_beyond():
    u = torch.linspace(-5, 5, 201)
    assert float((tanh_log_det(u, "metra") - tanh_log_det(u, "exact")).abs().max()) < 1e-2
    big = torch.tensor([8.0, 12.0, -15.0])
    exact = tanh_log_det(big, "exact")
    torch.testing.assert_close(exact, 2 * (math.log(2) - big.abs() - torch.nn.functional.softplus(-2 * big.abs())))
    assert bool((tanh_log_det(big, "metra") > exact + 1.0).all())  # METRA's caps at ~−13.8, the exact form goes on


def test_log_prob_subtracts_the_correction_from_the_gaussian():
    mean, log_std = torch.tensor([[0.3, 9.0]]), torch.tensor([[-0.5, 0.2]])
    noise = torch.tensor([[0.7, -0.4]])
    a, lp = tanh_gaussian_sample(mean, log_std, noise=noise)
    u = mean + log_std.exp() * noise
    gaussian = -0.5 * noise**2 - log_std - 0.5 * math.log(2 * math.pi)
    correction = torch.log((1 - torch.tanh(u) ** 2).clamp(0, 1) + 1e-6)
    torch.testing.assert_close(lp, (gaussian - correction).sum(-1))
    torch.testing.assert_close(a, torch.tanh(u))
    _, exact = tanh_gaussian_sample(mean, log_std, noise=noise, correction="exact")
    assert float(exact - lp) > 1.0  # the saturated dimension: a larger correction subtracted, a larger log π
    torch.testing.assert_close(
        tanh_gaussian_log_prob(mean[:, :1], log_std[:, :1], a[:, :1]), lp - (gaussian - correction)[:, 1]
    )


@pytest.mark.parametrize("correction", ["metra", "exact"])
def test_the_agent_samples_with_its_configs_correction(correction):
    torch.manual_seed(0)
    cfg = Config(env="ant", algo="metra", hidden=(32, 32), tanh_correction=correction)
    agent = build_agent(cfg, (29,), 8, SYM, torch.device("cpu"))
    assert agent.tanh_correction == correction
    mean, log_std = torch.full((4, 8), 10.0), torch.zeros(4, 8)
    torch.manual_seed(1)
    _, lp = agent.sample(mean, log_std)
    torch.manual_seed(1)
    _, expected = tanh_gaussian_sample(mean, log_std, correction=correction)
    torch.testing.assert_close(lp, expected)


# ---------------------------------------------------------------- older runs and bad input
def test_a_config_saved_before_the_two_fields_keeps_the_values_it_was_made_with():
    d = preset("arena-metra").to_dict()
    for name in ("policy_head_scale", "tanh_correction"):
        d.pop(name)
    old = Config.from_dict(json.loads(json.dumps(d)))
    assert (old.policy_head_scale, old.tanh_correction) == (1.0, "exact")
    d.pop("seed_identity")  # seed batches were bit-identical to their seeds alone before the field
    assert Config.from_dict(json.loads(json.dumps(d))).seed_identity is True
    assert preset("arena-metra").seed_identity is False


@pytest.mark.parametrize(
    "setting, message",
    [
        ("tanh_correction=clip", "unknown tanh_correction 'clip'; valid: metra, exact"),
        ("policy_head_scale=0", "policy_head_scale must be > 0"),
        ("hidden=126,126", "hidden width 126 is not a positive multiple of |G| = 4 (C4)"),
    ],
)
def test_the_cli_refuses_a_bad_setting_before_any_work(tmp_path, setting, message):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "gisd.cli", "train", "--preset", "arena-gisd", "--set", setting, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()


def test_config_validation_names_the_bad_field():
    with pytest.raises(UserError, match="policy_head_scale must be a finite number"):
        Config(policy_head_scale=float("nan")).validate()
