"""A user's own robot, declared in the user's own module, trains from the CLI with `--env module:Class` and
loads with gisd.load; a module that does not import, a class that is not an environment, or an environment
without a Symmetry for GISD is refused with the reason (exit 2)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import gisd
from gisd.training.config import scaled_width

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TINY = [
    "--steps",
    "1600",
    "--no-progress",
    "--set",
    "learning_starts=800",
    "grad_steps=2",
    "eval_every=1",
    "eval_skills=4",
    "threads=1",
    "hidden=24,24",
]


def test_the_example_tripod_trains_from_the_cli_in_a_fresh_process_and_loads(tmp_path):
    out = tmp_path / "tripod"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(EXAMPLES), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "gisd.cli",
            "train",
            "--env",
            "tripod:TripodEnv",
            "--algo",
            "gisd",
            "--out",
            str(out),
            *TINY,
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "gisd on tripod:TripodEnv, 1,600 env steps" in done.stdout
    sys.path.insert(0, str(EXAMPLES))
    try:
        skills = gisd.load(out)
        assert skills.group.order == 3 and skills.config.env == "tripod:TripodEnv"
        obs = np.stack(
            [
                skills.symmetry.obs_rep.apply(
                    skills.group.identity, np.random.default_rng(s).normal(size=skills.symmetry.obs_rep.size)
                )
                for s in range(5)
            ]
        )
        z = skills.sample_skills(5)
        a = skills.act(obs, z)
        for g in skills.group:  # the loaded policy of the user's robot turns with C3
            np.testing.assert_allclose(
                skills.act(skills.symmetry.act_obs(g, obs), skills.transform_skill(g, z)),
                skills.symmetry.act_action(g, a),
                atol=1e-5,
            )
    finally:
        sys.path.remove(str(EXAMPLES))


def test_an_environment_without_a_preset_gets_networks_as_wide_as_its_observations():
    assert scaled_width(2) == 128 and scaled_width(29) == 1024 and scaled_width(200) == 1024
    assert scaled_width(2, 3) == 129 and scaled_width(2, 6) == 132 and scaled_width(6, 3) == 258  # 256 up to 3·86


def test_bad_user_environments_are_refused_with_the_reason(tmp_path, cli, monkeypatch):
    (tmp_path / "mine.py").write_text(
        "import gymnasium as gym\nimport numpy as np\n"
        "class Bare(gym.Env):\n"
        "    observation_space = gym.spaces.Box(-1, 1, (2,))\n    action_space = gym.spaces.Box(-1, 1, (2,))\n"
        "    max_episode_steps = 10\n"
        "class NoHorizon(Bare):\n    max_episode_steps = None\n"
        "NOT_AN_ENV = 3\n"
    )
    (tmp_path / "broken.py").write_text("raise RuntimeError('the robot is not plugged in')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    cases = {
        "nosuchmodule:Robot": "cannot import nosuchmodule",
        "broken:Robot": "importing broken failed (RuntimeError: the robot",
        "mine:Missing": "mine has no Missing",
        "mine:NOT_AN_ENV": "NOT_AN_ENV is not a Gymnasium environment class",
        "mine:NoHorizon": "declares no max_episode_steps",
        "mine:Bare": "declares no Symmetry",
    }
    for env, reason in cases.items():
        rc, _, err = cli(["train", "--env", env, "--algo", "gisd", "--out", str(tmp_path / "run"), *TINY])
        assert rc == 2 and reason in err, (env, err)
    assert not (tmp_path / "run").exists()
    rc, _, err = cli(["check-symmetry", "--env", "nosuchmodule:Robot"])
    assert rc == 2 and "cannot import nosuchmodule" in err


def test_a_seed_batch_of_a_looped_environment_evaluates_each_seed_alone(tmp_path, monkeypatch):
    """A batch of S × eval_skills simulators would multiply a looped environment's memory for no speed: there
    each seed evaluates in its own eval_skills environments, as alone; a native batch (the arena) batches it."""
    from gisd.training.config import config_for_env, preset
    from gisd.training.trainer import Trainer

    monkeypatch.syspath_prepend(str(EXAMPLES))
    small = dict(
        steps=800, eval_every=1, eval_skills=4, hidden=(24, 24), learning_starts=10_000, threads=1, progress=False
    )
    tripod = config_for_env("tripod:TripodEnv", "metra", 6, 3).override(**small)
    with Trainer(tripod, tmp_path / "t", seeds=[0, 1]) as looped:
        assert not looped.batched_evaluation
        last = looped.run()
        assert all(last[s]["coverage"] is not None for s in (0, 1))
        assert looped.eval_env.num_envs == 4  # one seed's skills at a time
    with Trainer(preset("arena-metra").override(**small), tmp_path / "a", seeds=[0, 1]) as native:
        assert native.batched_evaluation
        native.run()
        assert native.eval_env.num_envs == 8
