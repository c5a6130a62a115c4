"""The pixel Quadruped is C2-invariant: its dynamics, its camera and its floor all commute with the mirror."""

import os
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gisd.envs as envs
from gisd.envs.checker import check_symmetry
from gisd.envs.quadruped import (
    C2,
    EPISODE_STEPS,
    GOAL_RADIUS,
    GOAL_RANGE,
    MIRROR_XY,
    PIXEL_TOL,
    QuadrupedEnv,
    QuadrupedGoalEnv,
    QuadrupedStateEnv,
    _partner,
    flip_pixels,
)
from gisd.groups import signed_permutation_representation

s = C2.element(flip=1)


@pytest.fixture(scope="module")
def state_env():
    env = QuadrupedStateEnv()
    yield env
    env.close()


@pytest.fixture(scope="module")
def pixel_env():
    env = QuadrupedEnv()
    yield env
    env.close()


def visited_states(env, n: int, gap: int = 8, seed: int = 0) -> list[np.ndarray]:
    """States of a random-action rollout, `gap` steps apart."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for _ in range(n):
        for _ in range(gap):
            env.step(env.action_space.sample())
        out.append(env.get_state())
    return out


def pixel_errors(env, state_rep=None, n: int = 8) -> tuple[float, float]:
    """(max, mean) over states of |obs(g·s) − flip(obs(s))| in 0..255 units, g the mirror."""
    state_rep = state_rep or env.symmetry.state_rep
    maxes, means = [], []
    for state in visited_states(env, n):
        flipped = flip_pixels(s, env.set_state(state)).astype(np.int64)
        mirrored = env.set_state(state_rep.apply(s, state)).astype(np.int64)
        err = np.abs(mirrored - flipped)
        maxes.append(err.max())
        means.append(err.mean())
    return float(max(maxes)), float(np.mean(means))


def without_leg_relabelling(env):
    """The world mirror on the torso's free joint alone: legs, yaw signs and actuators left as they are."""
    m, mirror = env.model, env.mirror
    signs = np.ones(m.nq + m.nv + m.na)
    signs[:7] = mirror["qpos"][1][:7]
    signs[m.nq : m.nq + 6] = mirror["qvel"][1][:6]
    return signed_permutation_representation(C2, [(list(range(signs.size)), signs.tolist())], name="torso only")


# ------------------------------------------------------------------------------------------ the mirror map
def test_the_mirror_swaps_left_and_right_legs_and_negates_only_the_yaws(state_env):
    m, mirror = state_env.model, state_env.mirror
    perm, signs = mirror["qpos"]
    assert signs[:7].tolist() == [1, -1, 1, 1, -1, 1, -1]  # (x, y, z), quaternion (w, x, y, z) → (w, -x, y, -z)
    for j in range(1, m.njnt):
        name = m.joint(j).name
        adr = m.jnt_qposadr[j]
        assert perm[adr] == m.jnt_qposadr[m.joint(_partner(name)).id]
        assert signs[adr] == (-1 if name.startswith("yaw") else 1), name
    perm, signs = mirror["ctrl"]
    for a in range(m.nu):
        name = m.actuator(a).name
        assert perm[a] == m.actuator(_partner(name)).id
        assert signs[a] == (-1 if name.startswith("yaw") else 1), name
    assert np.array_equal(mirror["act"][0], mirror["ctrl"][0]) and np.array_equal(mirror["act"][1], mirror["ctrl"][1])


def test_the_mirrored_configuration_puts_every_body_at_its_partners_mirror_image(state_env):
    m = state_env.model
    data = mujoco.MjData(m)
    q = m.qpos0 + np.random.default_rng(3).uniform(-0.5, 0.5, m.nq)
    q[3:7] /= np.linalg.norm(q[3:7])
    positions = []
    for config in (q, state_env.symmetry.state_rep.apply(s, np.concatenate([q, np.zeros(m.nv + m.na)]))[: m.nq]):
        data.qpos[:] = config
        mujoco.mj_kinematics(m, data)
        positions.append(data.xpos.copy())
    for b in range(1, m.nbody):
        partner = m.body(_partner(m.body(b).name)).id
        np.testing.assert_allclose(
            positions[1][partner], MIRROR_XY @ positions[0][b], atol=1e-12, err_msg=m.body(b).name
        )


# ------------------------------------------------------------------------------------------ dynamics
def test_one_step_commutes_with_the_mirror_to_machine_precision(state_env):
    report = check_symmetry(state_env, samples=32, reset_samples=0, tol=1e-11)
    assert report.ok, report.format()
    assert report.max_error("step state", "s") < 1e-11
    assert report.max_error("observation", "s") == 0.0


def test_the_actuator_filter_state_must_move_with_the_actuators(state_env):
    m = state_env.model
    perm, signs = state_env.mirror["qpos"][0], state_env.mirror["qpos"][1]
    qvel_perm, qvel_signs = state_env.mirror["qvel"]
    physics_only = signed_permutation_representation(
        C2,
        [
            (
                perm.tolist() + (qvel_perm + m.nq).tolist() + list(range(m.nq + m.nv, m.nq + m.nv + m.na)),
                signs.tolist() + qvel_signs.tolist() + [1] * m.na,
            )
        ],
    )
    errors = []
    for state in visited_states(state_env, 4):
        a = state_env.action_space.sample()
        state_env.set_state(state)
        state_env.step(a)
        expected = state_env.symmetry.state_rep.apply(s, state_env.get_state())
        state_env.set_state(physics_only.apply(s, state))
        state_env.step(state_env.symmetry.act_action(s, a))
        errors.append(np.abs(state_env.get_state() - expected).max())
    assert min(errors) > 1e-3


def test_the_reset_distribution_is_mirror_invariant(state_env):
    report = check_symmetry(state_env, samples=1, reset_samples=400, tol=1e-11)
    assert report.ok, report.format()
    state_env.reset(seed=5)
    assert state_env.data.ncon == 0
    np.testing.assert_array_equal(state_env.data.qpos[:2], 0.0)
    np.testing.assert_array_equal(state_env.data.qpos[3:7], [1, 0, 0, 0])  # upright, facing +x


# ------------------------------------------------------------------------------------------ pixels
def test_pixels_of_the_mirrored_state_are_the_flipped_image(pixel_env):
    worst, mean = pixel_errors(pixel_env)
    print(f"mirrored state vs flipped image: max {worst:.0f}/255, mean {mean:.3f}/255 per pixel")
    assert mean < 0.3
    assert worst <= PIXEL_TOL
    report = check_symmetry(pixel_env, samples=6, reset_samples=0, tol=1e-11)
    assert report.ok, report.format()


def test_a_mirror_symmetric_pose_renders_as_a_mirror_symmetric_image(pixel_env):
    pose = np.zeros(pixel_env.get_state().shape)
    pose[2], pose[3] = 0.6, 1.0  # standing above the origin, facing +x, joints at zero
    frame = pixel_env.set_state(pose)[-3:].astype(np.int64)
    assert np.abs(frame - frame[..., ::-1]).mean() < 0.3
    assert frame.std() > 10  # not a blank image


def test_flipping_the_image_without_relabelling_the_legs_fails(pixel_env):
    worst, mean = pixel_errors(pixel_env, without_leg_relabelling(pixel_env))
    assert mean > 1.0 and worst > PIXEL_TOL
    pixel_env.symmetry.state_rep, correct = without_leg_relabelling(pixel_env), pixel_env.symmetry.state_rep
    try:
        report = check_symmetry(pixel_env, samples=4, reset_samples=0, tol=1e-11)
    finally:
        pixel_env.symmetry.state_rep = correct
    assert not report.ok
    assert report.max_error("step state", "s") > 1e-3
    assert report.max_error("observation", "s") > PIXEL_TOL


def test_a_floor_coloured_by_x_and_y_breaks_the_mirror(pixel_env):
    env = QuadrupedEnv(floor="xy")
    try:
        _, xy_mean = pixel_errors(env, n=4)
    finally:
        env.close()
    _, radial_mean = pixel_errors(pixel_env, n=4)
    assert xy_mean > 1.0 and xy_mean > 10 * radial_mean


def test_the_checker_flags_a_floor_coloured_by_x_and_y_by_its_mean_pixel_error():
    env = QuadrupedEnv(floor="xy")
    try:
        report = check_symmetry(env, samples=4, reset_samples=0, tol=1e-11)
    finally:
        env.close()
    assert not report.ok
    assert any(e.check == "observation" and e.mean > e.mean_tol for e in report.failures)


def test_the_observation_stacks_three_frames_oldest_first(pixel_env):
    obs, info = pixel_env.reset(seed=1)
    assert obs.shape == (9, 64, 64) and obs.dtype == np.uint8
    assert np.array_equal(obs[:3], obs[3:6]) and np.array_equal(obs[3:6], obs[6:])
    np.testing.assert_array_equal(info["xy"], pixel_env.data.qpos[:2])
    nxt, _, _, _, info = pixel_env.step(pixel_env.action_space.sample())
    assert np.array_equal(nxt[:6], obs[3:])
    np.testing.assert_array_equal(info["xy"], pixel_env.data.qpos[:2])


def test_rendering_works_when_mujoco_was_imported_first_without_a_backend():
    code = (
        "import mujoco\n"
        "from gisd.envs.quadruped import QuadrupedEnv\n"
        "env = QuadrupedEnv(); obs, _ = env.reset(seed=0); assert obs.std() > 10; print('rendered')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "rendered" in out.stdout, out.stderr[-2000:]


# ------------------------------------------------------------------------------------------ Gymnasium API
@pytest.mark.parametrize("cls", [QuadrupedStateEnv, QuadrupedEnv, QuadrupedGoalEnv])
def test_passes_gymnasiums_env_checker(cls):
    env = cls()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*infinity.*")  # the state env's unbounded Box
            check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_actions_are_clipped_and_non_finite_actions_raise(state_env):
    state_env.reset(seed=0)
    start = state_env.get_state()
    state_env.step(np.full(12, 7.0))
    clipped = state_env.get_state()
    state_env.set_state(start)
    state_env.step(np.ones(12))
    np.testing.assert_array_equal(state_env.get_state(), clipped)
    np.testing.assert_allclose(state_env.data.ctrl, state_env.model.actuator_ctrlrange[:, 1])
    for bad in (np.nan, np.inf):
        a = np.zeros(12)
        a[4] = bad
        with pytest.raises(ValueError, match="NaN or infinite"):
            state_env.step(a)


def test_episodes_last_200_steps_without_termination_or_reward():
    env = envs.make("quadruped-state")
    env.reset(seed=0)
    for t in range(1, EPISODE_STEPS + 1):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward == 0.0 and not terminated
        assert truncated == (t == EPISODE_STEPS)
    assert env.unwrapped.dt == pytest.approx(0.04)  # 2 control steps of 4 × 5 ms
    env.close()


# ------------------------------------------------------------------------------------------ QuadrupedGoal
def test_goal_reward_is_one_per_step_within_the_radius_and_the_goal_mirrors_like_the_torso():
    env = QuadrupedGoalEnv()
    try:
        obs, info = env.reset(seed=2)
        goal = obs["goal"]
        assert np.all(np.abs(goal) <= GOAL_RANGE) and np.array_equal(info["goal"], goal)
        state = env.get_state()
        assert np.array_equal(state[-2:], goal)
        rewards = []
        for offset in (0.0, GOAL_RADIUS - 0.3, GOAL_RADIUS + 0.5, 5.0):
            near = state.copy()
            near[-2:] = env.data.qpos[:2] + [offset, 0.0]
            env.set_state(near)
            _, reward, *_, info = env.step(np.zeros(12))
            rewards.append(reward)
            assert (reward == 1.0) == (info["distance"] <= GOAL_RADIUS)
        assert rewards == [1.0, 1.0, 0.0, 0.0]
        mirrored = env.set_state(env.symmetry.act_state(s, state))
        np.testing.assert_array_equal(mirrored["goal"], goal * [1, -1])
        goals = np.array([env.reset(seed=i)[0]["goal"] for i in range(50)])
        assert goals.min() >= -GOAL_RANGE and goals.max() <= GOAL_RANGE and goals.std() > 2.0
        report = check_symmetry(env, samples=3, reset_samples=0, tol=1e-11)
        assert report.ok, report.format()
    finally:
        env.close()
