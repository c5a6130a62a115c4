"""Skill videos (`gisd eval RUN --render`): skills spread over the skill space, GISD's orbit tiles turned by g,
trajectories drawn in the skill plot's colours on the floor of MuJoCo scenes (Ant, state Quadruped, a user's
MuJoCo robot) and in a point mass's 2-D picture, the GIF alone without ffmpeg, and exit 2 where nothing can
render."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from gisd.envs import make
from gisd.errors import UserError
from gisd.evaluation import render
from gisd.evaluation.render_painters import MujocoPainter, PlanarPainter
from gisd.training.config import preset
from gisd.training.trainer import Trainer

torch.set_num_threads(1)
MAGENTA = np.array([[1.0, 0.0, 1.0]])
"""A trail colour neither robot nor floor has (the Quadruped's floor is green and blue)."""


@pytest.fixture(scope="module")
def arena_run(tmp_path_factory):
    """A GISD arena run of one epoch (untrained skills: enough to render)."""
    out = tmp_path_factory.mktemp("render") / "gisd"
    tiny = dict(steps=800, hidden=(16, 16), learning_starts=800, eval_skills=4, progress=False, device="cpu")
    with Trainer(preset("arena-gisd").override(**tiny, partial_free_hidden=(8,)), out) as run:
        run.run()
    return out


def on_the_circle(n, seed):
    angle = np.random.default_rng(seed).uniform(0, 2 * np.pi, n)
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)


def test_the_skills_are_spread_over_the_circle():
    z = render.spread_skills(on_the_circle, 6)
    angles = np.sort(np.arctan2(z[:, 1], z[:, 0]))
    gaps = np.diff(np.append(angles, angles[0] + 2 * np.pi))
    assert gaps.min() > 0.85 * 2 * np.pi / 6  # six random draws leave gaps of a fifth of that or less, mostly


def test_the_orbit_tiles_are_z_and_its_images_and_metra_has_none(arena_run):
    from gisd.evaluation.evaluate import load_run_state
    from gisd.evaluation.spaces import spaces_of

    loaded = load_run_state(arena_run)
    symmetry = spaces_of("arena")[2]
    z, labels = render.orbit_of_skill(loaded.cfg, symmetry, on_the_circle)
    assert labels == ["e·z", "r·z", "r^2·z", "r^3·z"]
    turn = np.array([[0.0, -1.0], [1.0, 0.0]])  # rot1: the skill turns with the quarter turn r
    for k in range(4):
        assert np.allclose(z[k], np.linalg.matrix_power(turn, k) @ z[0], atol=1e-6)
    with pytest.raises(UserError, match="metra skills carry no group action"):
        render.orbit_of_skill(preset("arena-metra"), symmetry, on_the_circle)


def test_the_point_mass_picture_draws_the_trajectory_in_its_colour_walls_and_the_point():
    painter = PlanarPainter(64, (-20, 20, -20, 20), np.array([[5.0, 10.0, 5.0, 10.0]]))
    trail = [np.array([-15.0, -15.0]), np.array([-15.0, 0.0])]
    (tile,) = painter.paint([trail], MAGENTA)
    c, r = painter.pixel(np.array([-15.0, -8.0]))
    assert tuple(tile[r, c]) == (255, 0, 255)  # halfway along the trajectory
    c, r = painter.pixel(np.array([7.5, 7.5]))
    assert tuple(tile[r, c]) == (200, 200, 200)  # inside the wall
    c, r = painter.pixel(np.array([-15.0, 0.0]))
    assert tuple(tile[r, c]) == (0, 0, 0)  # the point, where the trajectory ends
    c, r = painter.pixel(np.array([15.0, -15.0]))
    assert tuple(tile[r, c]) == (255, 255, 255)


def magenta_pixels(tile: np.ndarray) -> int:
    t = tile.astype(int)
    return int(((t[..., 0] > 140) & (t[..., 2] > 140) & (t[..., 1] < 90)).sum())


@pytest.mark.parametrize("env_name", ["ant", "quadruped-state"])
def test_a_mujoco_robot_is_rendered_with_its_trajectory_on_the_floor(env_name):
    env = make(env_name)
    env.reset(seed=0)
    painter = MujocoPainter([env], 64)
    try:
        trail = [np.zeros(2), np.array([0.6, 0.0]), np.array([0.6, 0.6])]
        (with_trail,) = painter.paint([trail], MAGENTA)
        (without,) = painter.paint([trail[:1]], MAGENTA)
    finally:
        painter.close()
        env.close()
    assert with_trail.shape == (64, 64, 3) and with_trail.std() > 10  # a picture, not a blank
    assert magenta_pixels(with_trail) > 20 and magenta_pixels(without) == 0


class UsersMujocoRobot(gym.Env):
    """A user's MuJoCo robot: a ball on a plane, its model and data where Gymnasium's MujocoEnv keeps them."""

    XML = """<mujoco><worldbody><geom type="plane" size="5 5 .1" rgba=".5 .5 .5 1"/>
      <body pos="0 0 .2"><freejoint/><geom type="sphere" size=".2" rgba="1 0 0 1"/></body></worldbody></mujoco>"""

    def __init__(self):
        import mujoco

        self.model = mujoco.MjModel.from_xml_string(self.XML)
        self.data = mujoco.MjData(self.model)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def test_a_users_mujoco_robot_gets_mujocos_renderer():
    import mujoco

    env = UsersMujocoRobot()
    mujoco.mj_forward(env.model, env.data)
    painter = MujocoPainter([env], 48)
    try:
        (tile,) = painter.paint([[np.zeros(2), np.array([0.6, 0.0]), np.array([0.6, 0.6])]], MAGENTA)
    finally:
        painter.close()
    assert (
        magenta_pixels(tile) > 5 and ((tile[..., 0].astype(int) - tile[..., 1] > 100) & (tile[..., 2] < 90)).any()
    )  # the trail, the red ball


def test_render_writes_the_video_and_the_gif_and_says_what_it_did(arena_run, cli, tmp_path):
    out = tmp_path / "video"
    rc, stdout, err = cli(["eval", str(arena_run), "--render", "--skills", "4", "--size", "40", "--out", str(out)])
    assert rc == 0, err
    result = json.loads((out / "render.json").read_text())
    assert result["files"] == {"video": "skills.mp4", "gif": "skills.gif"} and result["frames"] == 101
    assert (out / "skills.mp4").stat().st_size > 0 and "4 skills on arena" in stdout
    from PIL import Image

    gif = Image.open(out / "skills.gif")
    assert gif.size == (2 * 40 // 2, 2 * (40 + render.LABEL_HEIGHT) // 2)  # 2×2 tiles, labelled, at half size


def test_without_ffmpeg_only_the_gif_is_written_and_the_command_says_so(arena_run, cli, tmp_path, monkeypatch):
    monkeypatch.setattr(render, "find_ffmpeg", lambda: None)
    out = tmp_path / "video"
    rc, stdout, _ = cli(["eval", str(arena_run), "--render", "--skills", "2", "--size", "32", "--out", str(out)])
    assert rc == 0 and (out / "skills.gif").exists() and not (out / "skills.mp4").exists()
    assert "note: no ffmpeg (pip install 'gisd[video]'): skills.gif only" in stdout


class NoPicture(gym.Env):
    """An environment with the arena's spaces and nothing to render: no model, no region, no render_mode."""

    def __init__(self):
        arena = make("arena")
        self.observation_space, self.action_space = arena.observation_space, arena.action_space

    def reset(self, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}


def test_render_where_nothing_can_render_exits_2_with_the_reason(arena_run, cli):
    if "test-render/NoPicture-v0" not in gym.registry:
        gym.register("test-render/NoPicture-v0", entry_point=NoPicture, max_episode_steps=10)
    rc, _, err = cli(["eval", str(arena_run), "--render", "--env", "test-render/NoPicture-v0"])
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "test-render/NoPicture-v0 cannot be rendered: it has no MuJoCo model" in err
    assert "takes no render_mode='rgb_array'" in err


def test_render_options_that_do_not_combine_exit_2(arena_run, cli):
    assert "--video and --horizon" in cli(["eval", str(arena_run), "--render", "--video"])[2]
    assert cli(["eval", str(arena_run), "--size", "64"])[2].strip().endswith("--size is an option of --render")
