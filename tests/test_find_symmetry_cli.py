"""`gisd find-symmetry` from the command line, and the parts it is made of: a three-legged robot whose 120° turn
mixes x and y (orthogonal maps, not signed permutations), the observation fit, the group's name, and the bad
inputs (no MuJoCo model, no state access, an existing --write target)."""

import json

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from gisd.cli import main
from gisd.envs.discovery.group import Element, close, name_group
from gisd.envs.discovery.observe import fit_observation_map
from gisd.envs.named_symmetry import mirror, turn

LEG = """
      <body pos="{x} {y} 0" euler="0 0 {deg}">
        <joint name="hip_{k}" type="hinge" axis="0 0 1" range="-30 30"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.05"/>
        <body pos="0.3 0 0">
          <joint name="ankle_{k}" type="hinge" axis="0 1 0" range="-40 40"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 -0.3" size="0.05"/>
        </body>
      </body>"""
# elliptic friction cones: MuJoCo's default pyramid has edges along the floor's x and y axes, which a 120° turn
# does not keep (the search names that as a mismatch)
TRIPOD = """<mujoco><option timestep="0.01" cone="{cone}"/><worldbody>
  <geom name="floor" type="plane" size="10 10 0.1"/>
  <body name="torso" pos="0 0 0.5"><freejoint name="root"/><geom type="sphere" size="0.2"/>{legs}</body>
</worldbody><actuator>{motors}</actuator></mujoco>"""


def tripod_xml(cone: str = "elliptic") -> str:
    legs = "".join(
        LEG.format(k=k, x=0.2 * np.cos(a), y=0.2 * np.sin(a), deg=np.degrees(a))
        for k, a in enumerate(np.arange(3) * 2 * np.pi / 3)
    )
    motors = "".join(f'<motor joint="{j}_{k}" gear="30" ctrlrange="-1 1"/>' for k in range(3) for j in ("hip", "ankle"))
    return TRIPOD.format(legs=legs, motors=motors, cone=cone)


class MujocoTripod(gym.Env):
    """Three legs at 0°, 120°, 240°; observes qpos ⊕ qvel."""

    max_episode_steps = 50

    def __init__(self):
        self.model = mujoco.MjModel.from_xml_string(tripod_xml())
        self.data = mujoco.MjData(self.model)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(self.model.nq + self.model.nv,))

    def _obs(self):
        return np.concatenate([self.data.qpos, self.data.qvel])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        q = self.model.qpos0.copy()
        q[7:] += self.np_random.uniform(-0.1, 0.1, 6)
        self.set_state(np.concatenate([q, np.zeros(self.model.nv)]))
        return self._obs(), {}

    def step(self, action):
        self.data.ctrl[:] = np.clip(action, -1, 1)
        mujoco.mj_step(self.model, self.data, nstep=2)
        return self._obs(), 0.0, False, False, {}

    def get_state(self):
        return np.concatenate([self.data.qpos, self.data.qvel, self.data.act])

    def set_state(self, state):
        m = self.model
        self.data.qpos[:], self.data.qvel[:] = state[: m.nq], state[m.nq : m.nq + m.nv]
        self.data.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(m, self.data)
        return self._obs()


class NoStateAccess(gym.Env):
    """A MuJoCo model but neither get_state/set_state nor Gymnasium's _get_obs."""

    max_episode_steps = 10

    def __init__(self):
        self.model = mujoco.MjModel.from_xml_string(tripod_xml())
        self.data = mujoco.MjData(self.model)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(6,))
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(1,))


@pytest.fixture
def on_path(tmp_path, monkeypatch):
    """This module importable as `tripod_robot`, for --env tripod_robot:Class."""
    (tmp_path / "tripod_robot.py").write_text(open(__file__).read())
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_the_tripod_is_d3_its_turn_an_orthogonal_map_written_and_checked(on_path, capsys):
    args = ["find-symmetry", "--env", "tripod_robot:MujocoTripod", "--samples", "8", "--json"]
    assert main([*args, "--write", "tripod_d3.py"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert (found["group"], found["order"], found["proposed"], found["proved"]) == ("D3", 6, 5, 5)
    r = found["generators"][0]
    assert r["isometry"] == "turn 120°" and r["joints"]["hip_0"] == "hip_1"
    assert np.allclose(r["plane"], turn(120))
    assert found["written"] == "tripod_d3:MujocoTripodD3"
    text = (on_path / "tripod_d3.py").read_text()
    assert "'perm'" not in text.split("OBSERVATION")[1].split("]")[0]  # the turn's observation map is a matrix
    assert (
        main(["check-symmetry", "--env", "tripod_d3:MujocoTripodD3", "--samples", "8", "--reset-samples", "100"]) == 0
    )


def test_write_onto_an_existing_file_is_refused_unless_forced(on_path, capsys):
    (on_path / "taken.py").write_text("# mine\n")
    assert main(["find-symmetry", "--env", "tripod_robot:MujocoTripod", "--write", "taken.py"]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert (on_path / "taken.py").read_text() == "# mine\n"
    assert (
        main(
            ["find-symmetry", "--env", "tripod_robot:MujocoTripod", "--samples", "4", "--write", "taken.py", "--force"]
        )
        == 0
    )
    assert "class MujocoTripodD3" in (on_path / "taken.py").read_text()
    assert main(["find-symmetry", "--env", "tripod_robot:MujocoTripod", "--write", "notes.txt"]) == 2


@pytest.mark.parametrize(
    "env, needed",
    [
        ("arena", "no MuJoCo model: find-symmetry needs env.unwrapped.model"),
        ("tripod_robot:NoStateAccess", "no get_state()/set_state()"),
    ],
)
def test_an_environment_without_what_the_search_needs_is_one_line_exit_2(on_path, capsys, env, needed):
    assert main(["find-symmetry", "--env", env]) == 2
    err = capsys.readouterr().err
    assert needed in err and len(err.strip().splitlines()) == 1


def test_only_the_identity_is_exit_0_with_the_nearest_candidates(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["find-symmetry", "--env", "HalfCheetah-v5", "--samples", "4", "--write", "cheetah.py"]) == 0
    out = capsys.readouterr().out
    assert "only the identity" in out and "nearest: turn 180°" in out and "largest error" in out
    assert "nothing written" in out and not (tmp_path / "cheetah.py").exists()


def test_the_observation_fit_finds_signed_permutations_orthogonal_blocks_and_what_has_no_image():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 5))
    target = np.zeros((5, 5))
    target[2:4, 0:2] = turn(120)  # a vector turned by 120° lands on other coordinates
    target[0, 3], target[1, 2], target[4, 4] = -1, 1, 1
    y = x @ target.T
    fit = fit_observation_map(x, y, 1e-9)
    assert fit.exact and np.allclose(fit.matrix, target)
    y[:, 4] = rng.normal(size=40)  # a sensor on one side: nothing in obs(s) explains it
    assert fit_observation_map(x, y, 1e-9).unexplained == [4]


def plane(m: np.ndarray) -> Element:
    return Element(m, m, m, m)


@pytest.mark.parametrize(
    "generators, name, labels",
    [
        ([turn(90), mirror(45)], "D4", ["turn 90°", "mirror 0°"]),
        ([turn(270)], "C4", ["turn 90°"]),
        ([turn(120)], "C3", ["turn 120°"]),
        ([mirror(45)], "D1", ["mirror 45°"]),
        ([turn(180), mirror(90)], "D2", ["turn 180°", "mirror 0°"]),
    ],
)
def test_the_closure_is_named_with_the_counter_clockwise_turn_and_the_mirror_nearest_the_x_axis(
    generators, name, labels
):
    elements = close([plane(g) for g in generators])
    group, gens = name_group(elements)
    assert group.name == name and len(elements) == group.order
    assert [g.label for g in gens] == labels


def test_pyramidal_friction_keeps_only_the_mirror_through_a_leg_and_says_why():
    env = MujocoTripod()
    env.model = mujoco.MjModel.from_xml_string(tripod_xml(cone="pyramidal"))
    env.data = mujoco.MjData(env.model)
    from gisd.envs.discovery import find_symmetry

    finding = find_symmetry(env, samples=8, resets=50)
    assert finding.group.name == "D1" and [e.label for e in finding.generators] == ["mirror 0°"]
    for v in finding.verdicts:
        assert v.proved == (v.candidate.label == "mirror 0°")
        assert v.proved or any("pyramidal friction" in x for x in v.candidate.mismatches)
