"""The example three-legged robot in examples/tripod.py: its declared C3 symmetry holds exactly, a wrong
declaration is caught, and the robot can walk far enough to make its coverage region meaningful."""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import tripod
from gisd.envs.checker import check_symmetry
from gisd.envs.symmetry import Symmetry
from gisd.groups import direct_sum, signed_permutation_representation
from tripod import TripodEnv


def random_states(env, rng, n):
    """States reached by random-action rollouts of random length from random resets."""
    out = []
    for _ in range(n):
        env.reset(seed=int(rng.integers(1 << 30)))
        for _ in range(int(rng.integers(0, 60))):
            env.step(rng.uniform(-1, 1, size=6))
        out.append(env.get_state())
    return out


def step_from(env, state, action):
    env.set_state(state)
    obs, reward, terminated, truncated, info = env.step(action)
    return env.get_state(), obs, info["xy"], reward, terminated, truncated


def max_equivariance_error(env, symmetry, states, actions):
    """max over g, s, a of |step(g·s, g·a) − g·step(s, a)| on state, observation and xy, and |obs(g·s) − g·obs(s)|."""
    err = 0.0
    for s, a in zip(states, actions):
        obs = env.set_state(s)
        next_s, next_obs, xy, *_ = step_from(env, s, a)
        for g in symmetry.group.elements:
            g_obs = env.set_state(symmetry.act_state(g, s))
            err = max(err, np.abs(g_obs.astype(np.float64) - symmetry.act_obs(g, obs)).max())
            g_next_s, g_next_obs, g_xy, *_ = step_from(env, symmetry.act_state(g, s), symmetry.act_action(g, a))
            err = max(err, np.abs(g_next_s - symmetry.act_state(g, next_s)).max())
            err = max(err, np.abs(g_next_obs.astype(np.float64) - symmetry.act_obs(g, next_obs)).max())
            err = max(err, np.abs(g_xy - symmetry.xy_rep.apply(g, xy)).max())
    return err


@pytest.fixture
def env():
    e = TripodEnv()
    yield e
    e.close()


def test_spaces_and_api(env):
    assert env.observation_space.shape == (6,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (6,) and env.action_space.dtype == np.float32
    assert TripodEnv.max_episode_steps == 100
    assert TripodEnv.coverage_region == (-20.0, 20.0, -20.0, 20.0)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (6,) and info["xy"].shape == (2,)
    assert np.linalg.norm(info["xy"]) < 0.5
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert (reward, terminated, truncated) == (0.0, False, False)
    assert np.allclose(tripod.xy_to_projections(info["xy"]), obs[:3], atol=1e-6)
    sym = env.symmetry
    assert sym.group.name == "C3" and sym.skill_irreps == "rot1"
    assert sym.action_rep.is_permutation and sym.state_rep.is_permutation and sym.obs_rep.is_permutation

    registered = gym.make("gisd-examples/Tripod-v0")
    try:
        assert registered.spec.max_episode_steps == 100
        registered.reset(seed=0)
        for _ in range(100):
            _, _, terminated, truncated, _ = registered.step(registered.action_space.sample())
            assert not terminated
        assert truncated
    finally:
        registered.close()


def test_check_symmetry_passes(env):
    report = check_symmetry(env, samples=32, reset_samples=400)
    assert report.ok, report.format()
    assert report.max_error("step state") < 1e-12
    assert report.max_error("observation") == 0.0


def test_step_commutes_with_every_element(env):
    rng = np.random.default_rng(1)
    states = random_states(env, rng, 8)
    # include states with legs at their joint limits, where the swing clips
    states.append(np.array([3.0, -1.0, -2.0, tripod.MAX_ANGLE, -tripod.MAX_ANGLE, 0.5]))
    actions = [rng.uniform(-1, 1, size=6).astype(np.float32) for _ in states]
    assert max_equivariance_error(env, env.symmetry, states, actions) < 1e-9


def test_wrong_leg_cycle_is_caught(env):
    sym = env.symmetry
    G = sym.group
    backwards = signed_permutation_representation(G, [([2, 0, 1], [1, 1, 1])], name="legs_backwards")
    wrong = Symmetry(
        G,
        action_rep=direct_sum([backwards, backwards]),
        state_rep=sym.state_rep,
        obs_rep=sym.obs_rep,
        skill_irreps="rot1",
        xy_rep=sym.xy_rep,
    )
    rng = np.random.default_rng(2)
    states = random_states(env, rng, 4)
    actions = [rng.uniform(-1, 1, size=6) for _ in states]
    assert max_equivariance_error(env, sym, states, actions) < 1e-9
    assert max_equivariance_error(env, wrong, states, actions) > 1e-3

    env.symmetry = wrong
    report = check_symmetry(env, samples=16, reset_samples=0)
    assert not report.ok
    assert set(report.failing_elements) == {"r", "r^2"}


def test_walks_far_in_every_direction(env):
    L = TripodEnv.coverage_region[1]
    for angle in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        d = np.array([np.cos(angle), np.sin(angle)])
        # legs straight, pushes f_k ∝ -(u_k · d): the body moves along d
        push = -(tripod.LEG_DIRECTIONS @ d)
        push /= np.abs(push).max()
        env.reset(seed=0)
        env.set_state(np.zeros(6))
        for _ in range(TripodEnv.max_episode_steps):
            _, _, _, _, info = env.step(np.concatenate([np.zeros(3), push]).astype(np.float32))
        assert info["xy"] @ d >= L / 2, (angle, info["xy"])
    # from a random reset too: swing every leg to its limit, then push along the (turned) leg 0
    env.reset(seed=3)
    for _ in range(TripodEnv.max_episode_steps):
        _, _, _, _, info = env.step(np.array([1, 1, 1, -1, 1, 1], dtype=np.float32))
    assert np.linalg.norm(info["xy"]) >= L / 2
