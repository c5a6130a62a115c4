"""The symmetry checker: it passes the declared symmetries and flags broken ones, naming where they break."""

from __future__ import annotations

import json
import types

import gymnasium as gym
import numpy as np
import pytest

from gisd.cli import main
from gisd.envs import SPECS, EnvSpec
from gisd.envs.ant import AntEnv, ant_action_representation, ant_state_representation, ant_symmetry, xy_representation
from gisd.envs.ant_multigoals import AntMultiGoalsEnv
from gisd.envs.checker import check_symmetry
from gisd.envs.symmetry import Symmetry
from gisd.groups import CyclicGroup, Representation, signed_permutation_representation

C4, C8 = CyclicGroup(4), CyclicGroup(8)
QUICK = dict(samples=12, reset_samples=400)


def generator(rep):
    """(perm, signs) of a C4 representation's generator, as lists to edit."""
    perm, signs = rep.signed_permutation(rep.group.generators[0])
    return list(perm), list(signs)


def broken_ant(state_gen, action_gen, group=C4, dense_state=None):
    """An AntEnv declaring the action given by generators (signed permutations, or a dense state matrix)."""
    if dense_state is not None:
        state_rep = Representation.from_generators(group, [dense_state], name="broken_state")
    else:
        state_rep = signed_permutation_representation(group, [state_gen], name="broken_state")
    action_rep = signed_permutation_representation(group, [action_gen], name="broken_action")
    groups = ant_symmetry().state_groups
    symmetry = Symmetry(
        group, action_rep=action_rep, state_rep=state_rep, obs_rep=state_rep, state_groups=groups, obs_groups=groups
    )
    return AntEnv(symmetry=symmetry)


def failing(report, check):
    return {(e.element, e.group) for e in report.failures if e.check == check}


# ---------------------------------------------------------------- the declared symmetries hold
@pytest.mark.parametrize("env", [AntEnv, AntMultiGoalsEnv])
def test_the_declared_ant_symmetries_hold_to_machine_precision(env):
    report = check_symmetry(env(), samples=32, reset_samples=1000, seed=1)
    assert report.ok, report.format()
    for check in ("step state", "step observation", "observation"):
        assert report.max_error(check) <= 1e-12
    assert report.max_error("step reward") == 0.0
    assert report.max_error("step state", "e") == 0.0  # a step is a function of the state alone


# ---------------------------------------------------------------- broken declarations are caught
def test_dropping_one_ankle_sign_is_refused_as_c4_and_flagged_as_c8():
    state, action = generator(ant_state_representation()), generator(ant_action_representation())
    for gen, index in ((state, 8), (state, 22), (action, 3)):  # ankle_1 → ankle_2: angle, velocity, actuator
        gen[1][index] = -gen[1][index]
    # around the cycle the ankle signs now multiply to -1: the generator has order 8, not 4
    with pytest.raises(ValueError, match="not a homomorphism"):
        broken_ant(state, action)
    report = check_symmetry(broken_ant(state, action, group=C8), **QUICK)
    assert not report.ok
    bad = failing(report, "step state")
    assert {g for g, _ in bad} == {f"r^{k}" if k > 1 else "r" for k in range(1, 8)}
    assert {grp for _, grp in bad} >= {"ankles", "ankle velocities"}


def test_swapping_two_legs_is_flagged():
    # relabel with legs 1 and 2 exchanged: the cycle 1 → 3 → 4 → 2 → 1 instead of 1 → 2 → 3 → 4 → 1
    model_rep = ant_state_representation()
    cycle = {1: 3, 3: 4, 4: 2, 2: 1}
    s = (1, -1, -1, 1)
    state = generator(model_rep)
    hips = {k: 7 + 2 * (k - 1) for k in range(1, 5)}  # qpos addresses; qvel addresses are 14 further
    for k, nxt in cycle.items():
        for offset in (0, 14):
            state[0][hips[k] + offset], state[1][hips[k] + offset] = hips[nxt] + offset, 1
            state[0][hips[k] + 1 + offset], state[1][hips[k] + 1 + offset] = (
                hips[nxt] + 1 + offset,
                s[k - 1] * s[nxt - 1],
            )
    act_hip = {4: 0, 1: 2, 2: 4, 3: 6}  # actuator order of ant.xml
    action = ([0] * 8, [1] * 8)
    for k, nxt in cycle.items():
        action[0][act_hip[k]], action[0][act_hip[k] + 1] = act_hip[nxt], act_hip[nxt] + 1
        action[1][act_hip[k] + 1] = s[k - 1] * s[nxt - 1]
    report = check_symmetry(broken_ant(state, action), **QUICK)
    assert not report.ok
    assert {g for g, _ in failing(report, "step state")} == {"r", "r^2", "r^3"}
    assert not failing(report, "reset")  # the start pose cannot tell legs apart: only the steps do


def test_left_multiplying_the_quaternion_is_refused_as_c4_and_flagged_as_c8():
    gen = ant_state_representation()(C4.generators[0]).copy()
    c = np.sqrt(0.5)
    gen[3:7, 3:7] = [[c, 0, 0, -c], [0, c, -c, 0], [0, c, c, 0], [c, 0, 0, c]]  # q → r ⊗ q
    action = generator(ant_action_representation())
    with pytest.raises(ValueError, match="not a homomorphism"):
        broken_ant(None, action, dense_state=gen)
    report = check_symmetry(broken_ant(None, action, group=C8, dense_state=gen), **QUICK)
    assert not report.ok
    assert ("r", "quaternion") in failing(report, "reset")  # r ⊗ 1 = r: the upright start is not fixed
    assert ("r", "quaternion") in failing(report, "step state")


def test_actions_in_qpos_order_instead_of_actuator_order_are_flagged():
    """A classic wiring bug: the joints' permutation applied to the actuators, which ant.xml orders differently."""
    state = generator(ant_state_representation())
    joint_perm = [p - 7 for p in state[0][7:15]]
    report = check_symmetry(broken_ant(state, (joint_perm, state[1][7:15])), **QUICK)
    assert not report.ok and not failing(report, "observation") and not failing(report, "reset")
    # the half turn negates every ankle in either order: only the quarter turns are wired wrong
    assert {g for g, _ in failing(report, "step state")} == {"r", "r^3"}


class ShiftedStartAnt(AntEnv):
    """Starts 0.3 to the east of the origin: the dynamics keep the symmetry, the reset distribution does not."""

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        s = self.get_state()
        s[0] += 0.3
        return self.set_state(s), {"xy": self.xy}


def test_a_reset_distribution_that_is_not_invariant_is_flagged():
    report = check_symmetry(ShiftedStartAnt(), **QUICK)
    assert failing(report, "step state") == set() and failing(report, "observation") == set()
    assert failing(report, "reset") == {("r", "torso xy"), ("r^2", "torso xy"), ("r^3", "torso xy")}
    (worst,) = [e for e in report.failures if e.element == "r^2"]
    assert worst.worst_index == 0 and "torso xy" in worst.describe() and "r^2" in worst.describe()


# ---------------------------------------------------------------- any env through the public API
class TimeStep(types.SimpleNamespace):
    def last(self):
        return self.step_type == 2


class PointDmEnv:
    """A dm_env-style point mass in the plane (TimeStep results, action_spec, dict observations)."""

    def __init__(self, seed=0, broken=False):
        self.rng = np.random.default_rng(seed)
        self.pos, self.vel = np.zeros(2), np.zeros(2)
        xy = xy_representation()
        turn = (lambda g, v: xy.apply(g, v)) if not broken else (lambda g, v: xy.apply(~g, v))
        self.symmetry = Symmetry(
            C4,
            action_rep=xy,
            state_rep=xy + xy,
            obs_transform=lambda g, o: {"position": turn(g, o["position"]), "velocity": xy.apply(g, o["velocity"])},
        )

    def action_spec(self):
        return types.SimpleNamespace(minimum=-np.ones(2), maximum=np.ones(2), shape=(2,), dtype=np.float64)

    def _obs(self):
        return {"position": self.pos.copy(), "velocity": self.vel.copy()}

    def reset(self):
        self.pos, self.vel = self.rng.normal(size=2), np.zeros(2)
        return TimeStep(step_type=0, reward=None, discount=None, observation=self._obs())

    def step(self, action):
        self.vel = 0.9 * self.vel + 0.1 * np.asarray(action)
        self.pos = self.pos + self.vel
        return TimeStep(step_type=1, reward=-float(np.linalg.norm(self.pos)), discount=1.0, observation=self._obs())

    def get_state(self):
        return np.concatenate([self.pos, self.vel])

    def set_state(self, state):
        self.pos, self.vel = np.array(state[:2]), np.array(state[2:])
        return self._obs()


def test_dm_env_style_envs_with_dict_observations():
    report = check_symmetry(PointDmEnv(), samples=16, reset_samples=400)
    assert report.ok, report.format()
    assert {e.group for e in report.errors if e.check == "observation"} == {"position", "velocity"}
    broken = check_symmetry(PointDmEnv(broken=True), samples=16, reset_samples=400)
    assert failing(broken, "observation") == {("r", "position"), ("r^3", "position")}  # r⁻¹ = r only for r^2


class BlobImageEnv(gym.Env):
    """A point seen as a blurred dot on a 16×16 image, pixel column = x and row = y, symmetric about the centre."""

    def __init__(self, flip_wrong=False):
        self.observation_space = gym.spaces.Box(0, 255, (16, 16, 1), dtype=np.uint8)
        self.action_space = gym.spaces.Box(-1, 1, (2,), dtype=np.float64)
        self.pos = np.zeros(2)
        xy = xy_representation()

        def turn_image(g, img):  # I'(p) = I(R⁻¹ p): one quarter turn is I'[r, c] = I[15 - c, r]
            for _ in range(g.rotation):
                img = img[::-1].transpose(1, 0, 2) if not flip_wrong else img[:, ::-1].transpose(1, 0, 2)
            return img

        self.symmetry = Symmetry(C4, action_rep=xy, state_rep=xy, obs_transform=turn_image, obs_tol=1.0)

    def _obs(self):
        centres = np.arange(16) - 7.5
        d2 = (centres[None, :] - self.pos[0]) ** 2 + (centres[:, None] - self.pos[1]) ** 2
        return np.round(255 * np.exp(-d2 / 8))[..., None].astype(np.uint8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(-4, 4, size=2)
        return self._obs(), {}

    def step(self, action):
        self.pos = np.clip(self.pos + np.asarray(action), -6, 6)
        return self._obs(), 0.0, False, False, {}

    def get_state(self):
        return self.pos.copy()

    def set_state(self, state):
        self.pos = np.array(state)
        return self._obs()


def test_pixel_observations_through_an_image_transform():
    report = check_symmetry(BlobImageEnv(), samples=16, reset_samples=400)
    assert report.ok, report.format()
    assert report.max_error("observation") <= 1.0  # rounding to uint8 may differ by one level
    broken = check_symmetry(BlobImageEnv(flip_wrong=True), samples=16, reset_samples=0)
    assert failing(broken, "observation") == {("r", "obs"), ("r^3", "obs")}
    assert failing(broken, "step state") == set()


def test_an_env_without_a_symmetry_is_refused():
    with pytest.raises(ValueError, match="declares no symmetry"):
        check_symmetry(gym.make("CartPole-v1"), samples=2)


# ---------------------------------------------------------------- the command
def test_command_passes_on_ant(capsys):
    assert main(["check-symmetry", "--env", "ant", "--samples", "8", "--reset-samples", "200"]) == 0
    out = capsys.readouterr().out
    assert "OK: every element of C4 within tolerance" in out and "ankle velocities" in out and "r^3" in out


@pytest.fixture
def broken_env_name(monkeypatch):
    """A registered env whose declared action forgets the ankle signs (a C4 action, but not a symmetry)."""
    state, action = generator(ant_state_representation()), generator(ant_action_representation())
    ankles = {8, 10, 12, 14, 22, 24, 26, 28}  # angles and velocities
    state = (state[0], [1 if i in ankles else sign for i, sign in enumerate(state[1])])
    action = (action[0], [1] * 8)
    gym.register(id="gisd-test/UnsignedAnt-v0", entry_point=lambda: broken_ant(state, action), max_episode_steps=200)
    monkeypatch.setitem(SPECS, "unsigned-ant", EnvSpec("unsigned-ant", "gisd-test/UnsignedAnt-v0", "", 200))
    yield "unsigned-ant"
    gym.registry.pop("gisd-test/UnsignedAnt-v0")


def test_command_fails_naming_elements_and_indices(broken_env_name, capsys):
    assert main(["check-symmetry", "--env", broken_env_name, "--samples", "8", "--reset-samples", "200"]) == 1
    out = capsys.readouterr().out
    assert "FAILED for element(s) r, r^2, r^3" in out
    assert "'ankles' (indices 8, 10, 12, 14)" in out


def test_command_json(broken_env_name, capsys):
    assert main(["check-symmetry", "--env", broken_env_name, "--samples", "4", "--reset-samples", "0", "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False and report["group"] == "C4" and report["failures"]
    bad = [e for e in report["errors"] if not e["ok"]]
    assert {e["element"] for e in bad} == {"r", "r^2", "r^3"}
    assert all({"max", "median", "indices", "worst_index", "tol"} <= set(e) for e in report["errors"])


def test_command_unknown_env_is_one_line_listing_valid_names(capsys):
    assert main(["check-symmetry", "--env", "no-such-env"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no-such-env" in err and "ant, ant-d4, ant-multigoal" in err
