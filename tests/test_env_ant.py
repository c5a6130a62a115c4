"""The Ant as METRA runs it, its C4 symmetry derived from ant.xml, and the AntMultiGoals task."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gisd.envs import make
from gisd.envs.ant import (
    ANKLE_SIGNS,
    EPISODE_STEPS,
    FRAME_SKIP,
    AntEnv,
    ant_action_representation,
    ant_observation,
    ant_reset,
    ant_state_representation,
    ant_symmetry,
    load_ant_model,
)
from gisd.envs.ant_multigoals import (
    GOAL_RANGE,
    NUM_GOALS,
    STEPS_PER_GOAL,
    SUCCESS_RADIUS,
    AntMultiGoalsEnv,
    goal_index,
    sample_goals,
)
from gisd.envs.symmetry import Symmetry
from gisd.groups import CyclicGroup, Representation, signed_permutation_representation

C4 = CyclicGroup(4)
R = C4.generators[0]


def rollout_states(env, n, seed=0, gap=7):
    """States visited by a random-action rollout, every `gap` steps."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    out = []
    for _ in range(n):
        for _ in range(gap):
            env.step(rng.uniform(-1, 1, 8))
        out.append(env.get_state())
    return out


# ---------------------------------------------------------------- the model and the METRA setup
def test_the_model_is_gymnasiums_ant_as_metra_runs_it():
    env = make("ant")
    base = env.unwrapped
    assert base.model.opt.timestep == 0.01 and FRAME_SKIP == 5 and base.dt == pytest.approx(0.05)
    assert env.spec.max_episode_steps == EPISODE_STEPS == 200
    assert (
        base.action_space.shape == (8,) and np.all(base.action_space.low == -1) and np.all(base.action_space.high == 1)
    )
    assert base.observation_space.shape == (29,) and base.observation_space.dtype == np.float64
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(obs, np.concatenate([base.data.qpos[:15], base.data.qvel[:14]]))
    np.testing.assert_array_equal(info["xy"], base.data.qpos[:2])
    for t in range(EPISODE_STEPS):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward == 0.0 and not terminated  # reward-free, never terminates
        assert truncated == (t == EPISODE_STEPS - 1)
    np.testing.assert_array_equal(info["xy"], obs[:2])


def test_ant_observation_is_batched():
    qpos, qvel = np.random.default_rng(0).normal(size=(3, 5, 15)), np.random.default_rng(1).normal(size=(3, 5, 14))
    obs = ant_observation(qpos, qvel)
    assert obs.shape == (3, 5, 29)
    np.testing.assert_array_equal(obs[1, 2], np.concatenate([qpos[1, 2], qvel[1, 2]]))


def test_state_round_trips_through_set_state():
    env = AntEnv()
    s = rollout_states(env, 1)[0]
    obs = env.set_state(s)
    np.testing.assert_array_equal(env.get_state(), s)
    np.testing.assert_array_equal(obs, ant_observation(s[:15], s[15:]))
    with pytest.raises(ValueError, match="size 29"):
        env.set_state(s[:-1])


@pytest.mark.parametrize("name", ["ant", "ant-multigoal"])
def test_gymnasium_env_checker_passes(name):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(make(name).unwrapped, skip_render_check=True)
    # MuJoCo observations are unbounded, which the checker always remarks on
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert others == []


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_action_raises_instead_of_corrupting_the_simulation(bad):
    env = AntEnv()
    env.reset(seed=0)
    before = env.get_state()
    action = np.zeros(8)
    action[3] = bad
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step(action)
    np.testing.assert_array_equal(env.get_state(), before)


def test_out_of_bounds_actions_are_clipped():
    env = AntEnv()
    s = rollout_states(env, 1)[0]
    action = np.array([3.0, -2.0, 0.5, 1.5, -7.0, 0.0, 1.0, -1.0])
    env.set_state(s)
    clipped_next = env.step(np.clip(action, -1, 1))[0]
    env.set_state(s)
    np.testing.assert_array_equal(env.step(action)[0], clipped_next)


# ---------------------------------------------------------------- the C4 action, from the xml
def test_generator_matches_the_reference_table():
    """(x, y) → (-y, x); (w, x, y, z) → (w, -y, x, z); hip_{k+1}' = hip_k; ankle_{k+1}' = s_k s_{k+1} ankle_k."""
    perm, signs = ant_state_representation().signed_permutation(R)
    g = np.zeros((29, 29))
    g[perm, np.arange(29)] = signs
    rng = np.random.default_rng(0)
    s = rng.normal(size=29)
    gs = g @ s
    qpos, qvel, gqpos, gqvel = s[:15], s[15:], gs[:15], gs[15:]
    np.testing.assert_array_equal(gqpos[:3], [-qpos[1], qpos[0], qpos[2]])
    np.testing.assert_array_equal(gqpos[3:7], [qpos[3], -qpos[5], qpos[4], qpos[6]])
    np.testing.assert_array_equal(gqvel[:6], [-qvel[1], qvel[0], qvel[2], -qvel[4], qvel[3], qvel[5]])
    s_ = ANKLE_SIGNS
    assert s_ == (1, -1, -1, 1)
    for k in range(4):  # joints in qpos order hip_1, ankle_1, …, hip_4, ankle_4 (qvel likewise)
        nxt = (k + 1) % 4
        for joints, moved in ((qpos[7:], gqpos[7:]), (qvel[6:], gqvel[6:])):
            assert moved[2 * nxt] == joints[2 * k]
            assert moved[2 * nxt + 1] == s_[k] * s_[nxt] * joints[2 * k + 1]
    # actuators of ant.xml: hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3
    a_perm, a_signs = ant_action_representation().signed_permutation(R)
    np.testing.assert_array_equal(a_perm, [2, 3, 4, 5, 6, 7, 0, 1])
    np.testing.assert_array_equal(a_signs, [1, 1, 1, -1, 1, 1, 1, -1])


def test_ankle_signs_and_leg_order_follow_from_the_model_geometry():
    """A 90° turn about z maps leg k's hip anchor, hip axis and ankle axis onto leg k+1's, the ankle up to s_k s_{k+1}."""
    model = load_ant_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # at qpos0 the torso frame is the world frame (up to a shift in z)
    turn = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    torso = data.xpos[model.body("torso").id]
    actuated = [model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu)]
    assert actuated == ["hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3"]
    for k in range(1, 5):
        nxt = k % 4 + 1
        for joint in ("hip", "ankle"):
            a, b = model.joint(f"{joint}_{k}").id, model.joint(f"{joint}_{nxt}").id
            np.testing.assert_allclose(turn @ (data.xanchor[a] - torso), data.xanchor[b] - torso, atol=1e-12)
            sign = ANKLE_SIGNS[k - 1] * ANKLE_SIGNS[nxt - 1] if joint == "ankle" else 1
            np.testing.assert_allclose(turn @ data.xaxis[a], sign * data.xaxis[b], atol=1e-12)
            # the joint ranges move with the sign: ankle 1's [30°, 70°] becomes ankle 2's [-70°, -30°]
            np.testing.assert_allclose(np.sort(sign * model.jnt_range[a]), model.jnt_range[b])
            assert (
                model.actuator_gear[actuated.index(f"{joint}_{k}"), 0]
                == model.actuator_gear[actuated.index(f"{joint}_{nxt}"), 0]
            )


def test_one_step_is_equivariant_to_machine_precision():
    env = AntEnv()
    sym = env.symmetry
    rng = np.random.default_rng(1)
    worst = 0.0
    for s in rollout_states(env, 25):
        a = rng.uniform(-1, 1, 8)
        env.set_state(s)
        obs = env.step(a)[0]
        for g in C4:
            env.set_state(sym.act_state(g, s))
            g_obs = env.step(sym.act_action(g, a))[0]
            worst = max(worst, np.abs(g_obs - sym.act_obs(g, obs)).max())
    assert worst <= 1e-9


def test_quaternion_conjugation_has_order_four_but_left_multiplication_order_eight():
    conj = signed_permutation_representation(C4, [([0, 2, 1, 3], [1, 1, -1, 1])])  # (w, x, y, z) → (w, -y, x, z)
    q = np.array([0.9, 0.1, -0.3, 0.2])
    np.testing.assert_array_equal(conj.apply(R, q), [0.9, 0.3, 0.1, 0.2])
    c = np.sqrt(0.5)  # r = (c, 0, 0, c), the 90° turn about z; r ⊗ q as a matrix on (w, x, y, z)
    left = np.array([[c, 0, 0, -c], [0, c, -c, 0], [0, c, c, 0], [c, 0, 0, c]])
    np.testing.assert_allclose(np.linalg.matrix_power(left, 4), -np.eye(4), atol=1e-15)
    with pytest.raises(ValueError, match="not a homomorphism"):
        Representation.from_generators(C4, [left])


def test_reset_distribution_is_invariant():
    """qpos0 is fixed by the action and the noise (uniform cube, isotropic Gaussian) is invariant: compare moments."""
    model = load_ant_model()
    sym = ant_symmetry(model)
    rest = np.concatenate([model.qpos0, np.zeros(model.nv)])
    for g in C4:
        np.testing.assert_array_equal(sym.act_state(g, rest), rest)
    qpos, qvel = ant_reset(model, np.random.default_rng(0), size=20000)
    s0 = np.concatenate([qpos, qvel], axis=1)
    assert np.abs(s0[:, 3] - 1).max() <= 0.1  # the quaternion is perturbed before MuJoCo normalises it
    mean, second = s0.mean(0), (s0**2).mean(0)
    for g in C4:
        gs0 = sym.act_state(g, s0)
        # sampling error of the mean of U(-0.1, 0.1) / N(0, 0.01) over 20,000 draws is < 1e-3
        np.testing.assert_allclose(gs0.mean(0), mean, atol=4e-3)
        np.testing.assert_allclose((gs0**2).mean(0), second, atol=4e-3, rtol=0.05)
    env = AntEnv()
    starts = np.stack([env.reset(seed=i)[0] for i in range(200)])
    assert np.all(np.abs(starts[:, :15] - model.qpos0) <= 0.1)


# ---------------------------------------------------------------- declaration errors
def test_a_representation_of_the_wrong_size_raises_at_declaration_naming_both_sizes():
    good = ant_symmetry()
    seven = signed_permutation_representation(C4, [([1, 2, 3, 0, 4, 5, 6], [1] * 7)])
    with pytest.raises(ValueError, match=r"action representation has size 7 but the action space has size 8"):
        AntEnv(symmetry=Symmetry(C4, action_rep=seven, state_rep=good.state_rep, obs_rep=good.obs_rep))
    short_obs = signed_permutation_representation(C4, [(list(range(28)), [1] * 28)])
    with pytest.raises(
        ValueError, match=r"observation representation has size 28 but the observation space has size 29"
    ):
        AntEnv(symmetry=Symmetry(C4, action_rep=good.action_rep, state_rep=good.state_rep, obs_rep=short_obs))
    with pytest.raises(
        ValueError, match=r"observation representation has size 29 but the observation space has size 31"
    ):
        AntMultiGoalsEnv(symmetry=good)


# ---------------------------------------------------------------- AntMultiGoals
def multigoal_at(xy, goals, steps=0):
    """An AntMultiGoals env set to a resting Ant at `xy` with the given goals and step count."""
    env = AntMultiGoalsEnv()
    env.reset(seed=0)
    model = env.model
    qpos = model.qpos0.copy()
    qpos[:2] = xy
    state = np.concatenate([qpos, np.zeros(model.nv), np.asarray(goals, float).ravel(), [steps]])
    env.set_state(state)
    return env


def test_goals_are_a_random_walk_with_square_steps():
    class Fixed:  # hands out the given draws
        def uniform(self, low, high, size):
            assert (low, high, size) == (-GOAL_RANGE, GOAL_RANGE, (NUM_GOALS, 2))
            return np.array([[7.5, -7.5], [1.0, 2.0], [-3.0, 0.5], [0.0, -1.0]])

    goals = sample_goals(np.array([10.0, 20.0]), Fixed())
    np.testing.assert_allclose(goals, [[17.5, 12.5], [18.5, 14.5], [15.5, 15.0], [15.5, 14.0]])
    env = AntMultiGoalsEnv()
    firsts, steps = [], []
    for i in range(300):
        obs, info = env.reset(seed=i)
        start = obs[:2]
        np.testing.assert_array_equal(obs[29:], env.goals[0])
        firsts.append(env.goals[0] - start)
        steps.append(np.diff(env.goals, axis=0))
    firsts, steps = np.array(firsts), np.concatenate(steps)
    assert np.abs(firsts).max() <= GOAL_RANGE and np.abs(steps).max() <= GOAL_RANGE
    assert np.abs(firsts).max() > 7.0 and np.abs(steps).max() > 7.0  # the whole square is used


def test_each_step_within_the_radius_earns_one():
    near = multigoal_at([0.0, 0.0], [[SUCCESS_RADIUS - 0.5, 0.0]] + [[100.0, 100.0]] * 3)
    far = multigoal_at([0.0, 0.0], [[0.0, SUCCESS_RADIUS + 0.5]] + [[0.0, 0.0]] * 3)
    for env, expected in ((near, 1.0), (far, 0.0)):
        obs, reward, terminated, truncated, info = env.step(np.zeros(8))
        assert reward == expected and info["success"] == bool(expected) and info["goal_index"] == 0
        assert not terminated


def test_goals_change_every_fifty_steps():
    goals = [[0.0, 0.0], [50.0, 0.0], [0.0, 50.0], [-50.0, 0.0]]
    assert [goal_index(t) for t in (0, 49, 50, 99, 100, 150, 199, 250)] == [0, 0, 1, 1, 2, 3, 3, 3]
    env = multigoal_at([0.0, 0.0], goals, steps=STEPS_PER_GOAL - 1)
    obs, reward, _, _, info = env.step(np.zeros(8))
    # the 50th step is scored against goal 0 (reached), and the next observation shows goal 1
    assert reward == 1.0 and info["goal_index"] == 0
    np.testing.assert_array_equal(obs[29:], goals[1])
    assert env.step(np.zeros(8))[1] == 0.0
    state = env.get_state()
    assert state[-1] == STEPS_PER_GOAL + 1
    np.testing.assert_array_equal(state[29:37], np.ravel(goals))
    env = multigoal_at([0.0, 0.0], goals, steps=4 * STEPS_PER_GOAL - 1)
    obs = env.step(np.zeros(8))[0]
    np.testing.assert_array_equal(obs[29:], goals[3])  # the last goal stays current


def test_a_whole_multigoal_episode():
    env = make("ant-multigoal")
    obs, info = env.reset(seed=3)
    assert obs.shape == (31,)
    seen = [info["goal_index"]]
    for _ in range(EPISODE_STEPS):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward in (0.0, 1.0)
        seen.append(info["goal_index"])
    assert truncated and not terminated
    assert [seen.count(i) for i in range(NUM_GOALS)] == [51, 50, 50, 50]
