"""The state-based Quadruped's flip claims: QuadrupedGoal on state observations is exactly mirror-symmetric, the
paper's Quadruped presets build on it, an equivariant high-level policy picks mirrored skills for mirrored goals
(invariant coordinates equal, flip coordinates opposite) while a plain one does not, and the downstream run sets
its returns beside a random-skill and a stand-still reference, with permutation tests of the quadrant transfer."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from gisd.agents.methods import build_agent
from gisd.cli import main
from gisd.downstream import Downstream, DownstreamConfig, HighLevelSAC, build_high_level
from gisd.downstream.figures import goal_pair_skills, invariant_start, plot_goal_pair_skills
from gisd.downstream.hierarchical import REFERENCES, TASKS, evaluate, orbit_test, returns_p_value
from gisd.envs import make
from gisd.envs.checker import check_symmetry
from gisd.envs.quadruped import C2, GOAL_RADIUS, GOAL_RANGE, SKILL_IRREPS
from gisd.groups import FourierSpace
from gisd.runs import checkpoint as ckpt
from gisd.training.config import preset

torch.set_num_threads(1)
s = C2.element(flip=1)
TASK = TASKS["quadruped-state-goal"]


# ------------------------------------------------------------------ the task and the presets
def test_quadruped_state_goal_is_exactly_mirror_symmetric_and_its_goal_mirrors_like_the_torso():
    env = make("quadruped-state-goal")
    u = env.unwrapped
    try:
        report = check_symmetry(u, samples=8, reset_samples=64, tol=1e-11)
        assert report.ok, report.format()
        assert report.max_error("observation", "s") == 0.0
        obs, info = env.reset(seed=3)
        assert obs.shape == (47,) and np.array_equal(obs[-2:], info["goal"]) and np.all(np.abs(obs[-2:]) <= GOAL_RANGE)
        np.testing.assert_array_equal(TASK.skill_obs(obs), obs[:45])
        state = u.get_state()
        mirrored = u.set_state(u.symmetry.act_state(s, state))
        np.testing.assert_array_equal(mirrored[-2:], obs[-2:] * [1, -1])
        np.testing.assert_array_equal(mirrored, u.symmetry.act_obs(s, obs))
        # the reward is a function of the distance alone, so it is invariant where it is 1 as well as where it is 0
        for offset, expected in ((GOAL_RADIUS - 0.3, 1.0), (GOAL_RADIUS + 0.5, 0.0)):
            near = state.copy()
            near[-2:] = u.data.qpos[:2] + [offset, 0.4]
            rewards = []
            for x in (near, u.symmetry.act_state(s, near)):
                u.set_state(x)
                rewards.append(env.step(np.zeros(12))[1])
            assert rewards == [expected, expected]
    finally:
        env.close()


@pytest.mark.parametrize("name", ["quadruped-state-metra", "quadruped-state-gisd"])
def test_the_quadruped_state_presets_build_the_papers_four_dimensional_skills(name):
    cfg = preset(name).override(device="cpu")
    cfg.validate()
    env = make(cfg.env)
    agent = build_agent(cfg, env.observation_space.shape, 12, env.unwrapped.symmetry, torch.device("cpu"))
    env.close()
    assert cfg.env == "quadruped-state" and agent.skill_dim == 4
    if cfg.algo == "gisd":
        assert cfg.irreps == SKILL_IRREPS == "trivial,flip,trivial,flip" and cfg.policy == "equivariant"


# ------------------------------------------------------------------ skills for mirrored goal pairs
def high_level(equivariant: bool, seed: int = 1) -> tuple[HighLevelSAC, FourierSpace]:
    env = make("quadruped-state-goal")
    obs_space, sym = env.observation_space, env.unwrapped.symmetry
    env.close()
    space = FourierSpace.from_spec(sym.group, SKILL_IRREPS)
    actor, critic = build_high_level(obs_space, sym, 4, space.representation if equivariant else None, (32, 32))
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in actor.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.3)
    agent = HighLevelSAC(
        actor,
        critic,
        skill_dim=4,
        lr=1e-3,
        discount=0.99,
        tau=0.005,
        alpha_init=0.1,
        target_entropy=-2.0,
        device=torch.device("cpu"),
    )
    return agent, space


def test_the_shared_start_is_left_fixed_by_the_mirror():
    env = make("quadruped-state-goal")
    env.reset(seed=5)
    sym = env.unwrapped.symmetry
    obs = invariant_start(env)
    np.testing.assert_array_equal(sym.act_obs(s, obs)[:-2], obs[:-2])
    np.testing.assert_array_equal(sym.act_state(s, env.unwrapped.get_state())[:-2], env.unwrapped.get_state()[:-2])
    env.close()


def test_an_equivariant_high_level_picks_mirrored_skills_for_mirrored_goals_and_a_plain_one_does_not(tmp_path):
    agent, space = high_level(equivariant=True)
    data = goal_pair_skills(lambda o: agent.act(o, deterministic=True), TASK, space, pairs=64)
    assert data["z"].shape == data["z_g"].shape == data["z_other"].shape == (64, 4)
    np.testing.assert_allclose(data["goals_g"], data["goals"] * [1, -1])
    inv = data["invariant"]
    assert inv.tolist() == [True, False, True, False]
    # invariant parts equal, flip parts opposite: |z_inv(g) − z_inv(s·g)| and |z_flip(g) + z_flip(s·g)| vanish
    np.testing.assert_allclose(data["z_g"][:, inv], data["z"][:, inv], atol=1e-5)
    np.testing.assert_allclose(data["z_g"][:, ~inv], -data["z"][:, ~inv], atol=1e-5)
    assert data["mirrored"]["invariant"] < 1e-5 and data["mirrored"]["equivariant"] < 1e-5
    assert data["unrelated"]["invariant"] > 0.05 and data["unrelated"]["equivariant"] > 0.05  # the reference is not 0
    plot_goal_pair_skills(data, space, tmp_path / "pairs.png", "mirrored goal pairs")
    assert (tmp_path / "pairs.png").is_file()

    plain, _ = high_level(equivariant=False)
    broken = goal_pair_skills(lambda o: plain.act(o, deterministic=True), TASK, space, pairs=64)
    assert broken["mirrored"]["invariant"] > 0.02 and broken["mirrored"]["equivariant"] > 0.02, broken["mirrored"]


# ------------------------------------------------------------------ references and the transfer test
@pytest.fixture(scope="module")
def skill_run(tmp_path_factory):
    """An untrained state-based Quadruped GISD run: a config and one checkpoint."""
    cfg = preset("quadruped-state-gisd").override(hidden=(16, 16), partial_free_hidden=(8, 8), device="cpu")
    env = gym.make("gisd/QuadrupedState-v0")
    agent = build_agent(cfg, env.observation_space.shape, 12, env.unwrapped.symmetry, torch.device("cpu"))
    env.close()
    run = tmp_path_factory.mktemp("skills") / "quadruped-state-run"
    run.mkdir()
    cfg.save(run / "config.json")
    ckpt.save_checkpoint(
        run / "ckpt_1.pt", {"agent": agent.training_state(), "epoch": 1, "env_steps": 0, "config": cfg.to_dict()}
    )
    return run


def test_the_references_run_on_the_same_episodes_and_random_skills_are_not_standing_still(skill_run, tmp_path):
    ds = Downstream(
        DownstreamConfig(
            run=str(skill_run),
            task="quadruped-state-goal",
            steps=200,
            k=50,
            num_envs=2,
            hidden=(16, 16),
            progress=False,
        ),
        tmp_path / "ds",
    )
    assert ds.equivariant and ds.agent.skill_dim == 4
    actions, skills = [], []
    step, act = ds.envs.step, ds.skills.act

    def recording_step(a):
        actions.append(np.array(a))
        return step(a)

    def recording_act(obs, z):
        skills.append(np.array(z))
        return act(obs, z)

    ds.envs.step, ds.skills.act = recording_step, recording_act
    goals = {}
    for ref in REFERENCES:
        actions.clear()
        skills.clear()
        evaluate(ds.agent, ds.skills, ds.envs, k=50, episodes=2, seed=7, reference=ref)
        goals[ref] = [e.unwrapped.goal.copy() for e in ds.envs.envs]
        if ref == "stand_still":
            assert not skills and all(
                np.array_equal(a, np.zeros((2, 12))) for a in actions
            )  # no skill policy, no action
        else:
            z = np.array(skills)  # (T, envs, D): unit skills, a new one every K = 50 steps
            np.testing.assert_allclose(np.linalg.norm(z, axis=-1), 1.0, atol=1e-6)
            assert all(np.array_equal(z[t], z[50 * (t // 50)]) for t in range(len(z)))
            assert not np.allclose(z[0], z[50]) and np.abs(np.array(actions)).max() > 0.1
    np.testing.assert_array_equal(goals["random_skill"], goals["stand_still"])  # the same episodes
    with pytest.raises(ValueError, match="unknown reference"):
        evaluate(ds.agent, ds.skills, ds.envs, k=50, episodes=2, seed=7, reference="walk")
    ds.close()


def test_the_orbit_test_is_a_permutation_test_of_the_returns():
    rng = np.random.default_rng(0)
    same = rng.poisson(20, 64).astype(float)
    returns = {"1": same, "4": same.copy(), "2": same + 30.0, "3": same + 30.0}
    test = orbit_test(returns, 1, [1, 4])
    assert test["images"] == [4] and test["p_value"] == 1.0 and test["return_images"] == test["return_trained"]
    assert orbit_test(returns, 1, [1, 2, 3, 4])["p_value"] < 1e-3  # images that did worse are told apart
    assert orbit_test(returns, 1, [1])["p_value"] is None  # no image: nothing to test
    assert returns_p_value(same[:1], same) is None
    p = returns_p_value(rng.normal(0, 1, 64), rng.normal(0, 1, 64))
    assert 0.0 < p <= 1.0


def test_downstream_on_quadruped_state_goal_writes_references_orbit_test_and_the_figures(skill_run, tmp_path, capsys):
    out = tmp_path / "ds"
    assert (
        main(
            [
                "downstream",
                str(skill_run),
                "--task",
                "quadruped-state-goal",
                "--out",
                str(out),
                "--goal-quadrant",
                "1",
                "--k",
                "100",
                "--steps",
                "400",
                "--fourier-figure",
                "--no-progress",
                "--set",
                "num_envs=2",
                "hidden=16,16",
                "learning_starts=2",
                "grad_steps=1",
                "batch_size=2",
                "eval_episodes=2",
                "transfer_episodes=2",
            ]
        )
        == 0
    )
    for name in ("transfer.json", "returns.png", "fourier_skills.png", "fourier_pairs.png", "fourier_pairs.json"):
        assert (out / name).is_file(), name
    transfer = json.loads((out / "transfer.json").read_text())
    assert transfer["orbit_of_trained_quadrant"] == [1, 4]  # the mirror maps quadrant 1 onto 4
    for q, v in transfer["quadrants"].items():
        assert set(REFERENCES) <= set(v) and all(0 <= v[r]["return"] <= 200 for r in REFERENCES), q
        assert 0 <= v["p_vs_random_skill"] <= 1
        assert ("p_vs_trained" in v) == (q not in ("all", "1"))
    assert transfer["orbit_test"]["images"] == [4] and 0 <= transfer["orbit_test"]["p_value"] <= 1
    pairs = json.loads((out / "fourier_pairs.json").read_text())
    assert pairs["pairs"] == 64 and pairs["mirrored"]["invariant"] < 1e-5 and pairs["mirrored"]["equivariant"] < 1e-5
    stdout = capsys.readouterr().out
    assert "references on the same episodes (1)" in stdout and "orbit images [4]" in stdout, stdout
