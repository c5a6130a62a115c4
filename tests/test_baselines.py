"""Reference coverages: what skills that learnt nothing reach, measured as trained skills are."""

import json

import gymnasium as gym
import numpy as np
import pytest

from gisd.cli import main
from gisd.envs import SPECS, EnvSpec
from gisd.envs.arena import arena_symmetry
from gisd.errors import UserError
from gisd.evaluation.baselines import follow_waypoints, reference_coverage, rollout, scripted_coverage


def test_on_the_arena_straight_lines_cover_more_than_random_actions():
    """The arena's problem, in numbers: open-loop skills that only push along z beat random actions by far."""
    refs = reference_coverage("arena", draws=3)
    assert set(refs) == {"random", "straight-line"}
    random, line = refs["random"], refs["straight-line"]
    assert 150 < random["mean"] < 300 and 300 < line["mean"] < 480  # 227 ± 18 and 388 ± 47 cells
    assert line["mean"] > 1.4 * random["mean"]
    for r in (random, line):
        assert r["skills"] == 48 and r["draws"] == 3 and r["free_cells"] == 832
        assert r["frac_mean"] * 1600 <= r["mean"]  # cells at the outer wall's face floor outside the region
        assert r["free_frac_mean"] * 832 <= r["mean"]  # and cells at a wall's lower face into the wall
        assert r["dead_ends_mean"] is None and r["dead_ends_total"] is None


def test_draws_are_reproducible_and_independent():
    a = reference_coverage("arena", skills=8, draws=2, seed=3)
    assert a == reference_coverage("arena", skills=8, draws=2, seed=3)
    assert a != reference_coverage("arena", skills=8, draws=2, seed=4)
    one = reference_coverage("arena", skills=8, draws=1)
    assert one["random"]["std"] == one["straight-line"]["frac_std"] == 0.0


def test_the_straight_line_reference_needs_a_2d_action_space_and_a_robot_gets_constant_actions():
    refs = reference_coverage("ant", skills=4, draws=1)
    assert set(refs) == {"random", "constant-action"}
    for r in refs.values():
        assert r["mean"] >= 1 and r["free_frac_mean"] is None and r["skills"] == 4


def test_constant_action_skills_hold_one_action_drawn_in_the_box(monkeypatch):
    """Each skill's action is one uniform draw in [low, high], the same at every step of its episode."""
    import gisd.evaluation.baselines as baselines

    seen = []
    real = baselines.rollout

    def recording(env, policy, n, seed):
        seen.append(np.stack([policy(np.zeros((n, 2)), t) for t in range(3)]))
        return real(env, policy, n, seed)

    monkeypatch.setattr(baselines, "rollout", recording)
    reference_coverage("ant", skills=64, draws=1)
    random, constant = seen
    assert constant.shape == (3, 64, 8) and np.array_equal(constant[0], constant[2])
    assert not np.array_equal(random[0], random[2])  # random actions are drawn afresh
    assert constant.min() >= -1 and constant.max() <= 1
    assert abs(constant[0].mean()) < 0.1 and constant[0].std() == pytest.approx(1 / np.sqrt(3), rel=0.1)


def test_scripted_skills_are_followed_to_their_last_waypoint():
    waypoints = [np.array([[0.5, 0.5], [3.5, 0.5], [3.5, -1.5]]), np.array([[-0.5, 0.5]])]
    xy = rollout("arena", follow_waypoints(waypoints), 2, seed=0)
    # one step onto the first waypoint, three along x, two down y: then it stays
    np.testing.assert_allclose(xy[0, [1, 4, 6]], [[0.5, 0.5], [3.5, 0.5], [3.5, -1.5]], atol=1e-12)
    np.testing.assert_allclose(xy[0, 6:], np.repeat([[3.5, -1.5]], xy.shape[1] - 6, axis=0), atol=1e-12)
    np.testing.assert_allclose(xy[1, 1:], np.repeat([[-0.5, 0.5]], xy.shape[1] - 1, axis=0), atol=1e-12)
    with pytest.raises(UserError, match="no scripted skill set"):
        scripted_coverage("arena")


class _Bare(gym.Env):
    """A point that declares nothing: no symmetry, hence no skill space."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,))
    action_space = gym.spaces.Box(-1.0, 1.0, (2,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {"xy": np.zeros(2)}

    def step(self, action):
        return np.zeros(2, dtype=np.float32), 0.0, False, False, {"xy": np.zeros(2)}


class _Hidden(_Bare):
    """A symmetric point that keeps its position to itself."""

    def __init__(self):
        self.symmetry = arena_symmetry()

    def reset(self, *, seed=None, options=None):
        return super().reset(seed=seed)[0], {}


@pytest.fixture(
    params=[(_Bare, "declares no symmetry, so no skill space"), (_Hidden, r"reports no \(x, y\)")],
    ids=["no skill space", "no xy"],
)
def undefined_env(request, monkeypatch):
    cls, reason = request.param
    gid = f"gisd-test/{cls.__name__}-v0"
    gym.register(id=gid, entry_point=cls, max_episode_steps=10, disable_env_checker=True)
    monkeypatch.setitem(SPECS, "undefined", EnvSpec("undefined", gid, cls, 10))
    yield "undefined", reason
    gym.registry.pop(gid)


def test_an_environment_without_skill_space_or_position_is_refused(undefined_env, capsys):
    name, reason = undefined_env
    with pytest.raises(UserError, match=reason):
        reference_coverage(name, skills=2, draws=1)
    assert main(["baseline", "--env", name, "--draws", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gisd baseline: error: undefined")


def test_command_prints_the_references_and_the_mazes_scripted_skills(capsys):
    assert main(["baseline", "--env", "arena", "--skills", "8", "--draws", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == "arena" and set(out["references"]) == {"random", "straight-line"}
    assert main(["baseline", "--env", "maze", "--draws", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    scripted = next(line for line in lines if line.strip().startswith("scripted:"))
    assert "of the 5,404 free cells" in scripted and "dead ends reached 32 of 32" in scripted
    with pytest.raises(SystemExit) as refused:  # argparse's own exit, with its one-line message
        main(["baseline", "--env", "arena", "--skills", "0"])
    assert refused.value.code == 2 and "expected a positive integer" in capsys.readouterr().err
