"""The Python API: gisd.train gives an ordinary run folder, gisd.load its frozen skills, which act as the run
acts and, under GISD, turn with the group."""

import numpy as np
import pytest

import gisd
from gisd.errors import UserError

TINY = dict(steps=1600, hidden=(16, 16), learning_starts=800, grad_steps=2, eval_every=1, eval_skills=4, threads=1)


@pytest.fixture(scope="module")
def gisd_run(tmp_path_factory):
    return gisd.train("arena-gisd", out=tmp_path_factory.mktemp("api") / "run", seed=3, **TINY)


def test_train_returns_the_run_and_load_acts_as_the_run_acts(gisd_run):
    assert gisd_run.env_steps == 1600 and (gisd_run.folder / "metrics.csv").exists()
    assert gisd_run.config.seed == 3 and gisd_run.metrics["epoch"] == 2
    skills = gisd.load(gisd_run.folder)
    assert skills.skill_dim == 2 and skills.group.order == 4 and skills.env_steps == 1600
    obs = np.random.default_rng(0).normal(size=(6, 2)) * 4
    z = skills.sample_skills(6, seed=1)
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1.0, rtol=1e-6)
    a = skills.act(obs, z)
    assert a.shape == (6, 2) and np.all(np.abs(a) <= 1)
    np.testing.assert_allclose(skills.act(obs[2], z[2]), a[2], atol=1e-6)  # one observation, one action
    np.testing.assert_array_equal(a, skills._agent.act(obs.astype(np.float32), z, deterministic=True))
    assert skills.encode(obs).shape == (6, 2)


def test_loaded_gisd_skills_turn_with_the_group(gisd_run):
    skills = gisd.load(gisd_run.folder)
    obs = np.random.default_rng(2).normal(size=(8, 2)) * 4
    z = skills.sample_skills(8, seed=3)
    a, phi = skills.act(obs, z), skills.encode(obs)
    for g in skills.group:
        gs, gz = skills.symmetry.act_obs(g, obs), skills.transform_skill(g, z)
        np.testing.assert_allclose(skills.act(gs, gz), skills.symmetry.act_action(g, a), atol=1e-5)
        np.testing.assert_allclose(skills.encode(gs), skills.transform_skill(g, phi), atol=1e-5)
    g = skills.group.elements[1]
    assert not np.allclose(skills.transform_skill(g, z), z)  # a quarter turn moves the skills


def test_bad_input_is_a_clear_error(gisd_run, tmp_path):
    with pytest.raises(UserError, match="not a run folder"):
        gisd.load(tmp_path)
    with pytest.raises(UserError, match="does not exist"):
        gisd.load(tmp_path / "nowhere")
    skills = gisd.load(gisd_run.folder)
    with pytest.raises(UserError, match=r"skills must be \(3, 2\)"):
        skills.act(np.zeros((3, 2)), np.zeros((3, 5)))
    with pytest.raises(UserError, match="observations of arena are"):
        skills.act(np.zeros((3, 7)), np.zeros((3, 2)))
    with pytest.raises(UserError, match="unknown config field"):
        gisd.train("arena-gisd", out=tmp_path / "x", no_such_field=1)
    with pytest.raises(UserError, match="unknown preset"):
        gisd.train("no-such-preset", out=tmp_path / "y")


def test_metra_skills_have_no_group_action(tmp_path):
    run = gisd.train("arena-metra", out=tmp_path / "m", **TINY)
    skills = gisd.load(run.folder)
    assert skills.skill_space is None
    with pytest.raises(UserError, match="no group action"):
        skills.transform_skill(skills.group.elements[1], skills.sample_skills(2))
