"""Every environment is one registered spec that everything reads: its declared symmetry holds, its horizon is
the spec's, METRA and GISD build for it, and the presets, the names, the batched back-ends and what evaluation
reads all come from the specs."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from gisd.envs import DECLARED, SPECS, EnvSpec, declared, env_id, make, register, spec_of
from gisd.envs.checker import check_symmetry
from gisd.envs.vector import GymLoopVectorEnv, make_vector
from gisd.errors import UserError
from gisd.training.config import PRESETS, Config, preset

try:
    from gisd.agents.methods import build_agent
except ImportError:
    from gisd.training.trainer import build_agent

torch.set_num_threads(1)


@pytest.fixture(scope="module", params=list(SPECS))
def built(request):
    """(spec, environment) for every registered spec; a pixel one is skipped where nothing can render."""
    spec = SPECS[request.param]
    try:
        env = make(spec.name)
        env.reset(seed=0)
    except Exception as exc:
        if spec.observation == "pixels":
            pytest.skip(f"{spec.name}: rendering is unavailable here ({type(exc).__name__}: {exc})")
        raise
    yield spec, env
    env.close()


def box_observation(env) -> gym.spaces.Box | None:
    """The observation space, or the pixels of a dict observation; None for another dict."""
    space = env.observation_space
    if isinstance(space, gym.spaces.Dict):
        return space.spaces.get("pixels")
    return space


# ---------------------------------------------------------------- every environment
def test_the_declared_symmetry_holds(built):
    spec, env = built
    report = check_symmetry(env, samples=3, reset_samples=50)
    assert report.ok, report.format()


def test_the_horizon_is_the_specs(built):
    spec, env = built
    assert env.spec.id == spec.id and env.spec.max_episode_steps == spec.horizon
    if spec.observation == "pixels":
        return  # a pixel episode renders every step: the registration says it
    env.reset(seed=0)
    truncated = [env.step(env.action_space.sample())[3] for _ in range(spec.horizon)]
    assert truncated[-1] and not any(truncated[:-1])


def test_the_spec_declares_what_the_environment_declares(built):
    spec, env = built
    for attribute in DECLARED:
        ours, its = getattr(spec, attribute), getattr(env.unwrapped, attribute, None)
        if its is None or ours is None:
            assert ours is its, attribute
        else:
            assert len(ours) == len(its) and all(np.array_equal(a, b) for a, b in zip(ours, its)), attribute
    space = box_observation(env)
    pixels = space is not None and space.dtype == np.uint8 and len(space.shape) == 3
    assert (spec.observation == "pixels") == pixels
    if pixels:
        assert space.shape[0] == 3 * spec.frame_stack  # RGB frames stacked along the channels


@pytest.mark.parametrize("algo", ["metra", "gisd"])
def test_metra_and_gisd_build_for_it(built, algo):
    spec, env = built
    space = env.observation_space
    if not isinstance(space, gym.spaces.Box):
        # a dict observation is a downstream task's: its skills are learnt on the environment that names it
        assert any(spec.name in other.tasks for other in SPECS.values())
        return
    cfg = preset(f"{spec.name}-{algo}") if spec.preset is not None else Config(env=spec.name, algo=algo)
    cfg = cfg.override(hidden=(16, 16), partial_free_hidden=(8, 8), device="cpu")
    cfg.validate()
    agent = build_agent(
        cfg, space.shape, int(np.prod(env.action_space.shape)), env.unwrapped.symmetry, torch.device("cpu")
    )
    obs, _ = env.reset(seed=0)
    z = agent.sample_skills(1, np.random.default_rng(0))
    action = agent.act(obs[None], z, deterministic=True)
    assert action.shape == (1, *env.action_space.shape) and np.all(np.abs(action) <= 1)
    assert agent.encode(obs[None]).shape == (1, agent.skill_dim)


# ---------------------------------------------------------------- the presets, the names, the back-ends
def test_the_presets_are_built_from_the_specs():
    assert PRESETS["ant-metra"] == dict(
        env="ant",
        num_envs=8,
        grad_steps=50,
        steps=10_000_000,
        eval_every=10,
        checkpoint_every=10,
        algo="metra",
        normalize_obs="preset",
    )
    assert PRESETS["ant-gisd-paper"] == {k: v for k, v in PRESETS["ant-gisd"].items() if k != "normalize_obs"}
    assert PRESETS["ant-gisd"]["normalize_obs"] == "orbit" and PRESETS["ant-gisd"]["policy"] == "partial"
    arena, maze = PRESETS["arena-gisd"], PRESETS["maze-metra"]
    assert arena["hidden"] == (128, 128) and arena["irreps"] == "rot1" and "init" not in arena  # METRA's
    assert maze["hidden"] == (128, 128) and maze["steps"] == maze["buffer_size"] == 300_000 and maze["algo"] == "metra"
    assert PRESETS["quadruped-state-gisd"]["threads"] == 1
    with_preset = [s.name for s in SPECS.values() if s.preset is not None]
    assert list(PRESETS) == [
        *[
            f"{n}-{a}"
            for n in with_preset
            for a in ("metra", "gisd")
            + (("gisd-paper", "cpu-metra", "cpu-gisd", "cpu-gisd-paper") if n == "ant" else ())
        ]
    ]
    for name in PRESETS:
        preset(name).validate()


def test_the_ant_cpu_presets_are_the_full_ones_at_2x512_and_2m_steps():
    """Both methods at the same number of hidden units (GISD's: 128 regular fields of C4 a layer)."""
    for method in ("metra", "gisd", "gisd-paper"):
        full, cpu = PRESETS[f"ant-{method}"], PRESETS[f"ant-cpu-{method}"]
        assert cpu == {**full, "hidden": (512, 512), "steps": 2_000_000}


def test_an_unknown_environment_is_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match="no-such-env") as refused:
        spec_of("no-such-env")
    assert all(name in str(refused.value) for name in SPECS)
    with pytest.raises(UserError, match="valid: ant, ant-d4, ant-multigoal, quadruped"):
        Config(env="no-such-env").validate()


def test_declared_reads_the_spec_and_builds_no_environment(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("an environment was built")

    monkeypatch.setattr(gym, "make", refuse)
    assert declared("ant", "coverage_region") == (-30.0, 30.0, -30.0, 30.0)
    assert declared("maze", "walls") is SPECS["maze"].walls and len(declared("maze", "scripted_waypoints")) == 48
    assert declared("quadruped", "dead_ends", "none") == "none"
    assert declared("gisd/BranchingMaze-v0", "dead_ends").shape == (32, 4)  # the Gymnasium id names it too
    with pytest.raises(ValueError, match="valid: coverage_region"):
        declared("arena", "half_width")


class Counted(gym.Env):
    """A user's environment that counts its instances."""

    built = 0
    max_episode_steps = 7
    coverage_region = (-1.0, 1.0, -1.0, 1.0)
    observation_space = gym.spaces.Box(-1.0, 1.0, (2,))
    action_space = gym.spaces.Box(-1.0, 1.0, (2,))

    def __init__(self):
        Counted.built += 1


def test_a_user_environments_spec_is_read_from_one_instance_once():
    gid = env_id(f"{__name__}:Counted")
    before = Counted.built
    spec = spec_of(f"{__name__}:Counted")
    assert spec.id == gid and spec.horizon == 7 and spec.observation == "vector"
    assert spec.preset is None and spec.vector is None and spec.walls is None
    assert declared(f"{__name__}:Counted", "coverage_region") == (-1.0, 1.0, -1.0, 1.0)
    assert spec_of(f"{__name__}:Counted") is spec and Counted.built == before + 1


def test_make_vector_takes_the_specs_back_end():
    for name, spec in SPECS.items():
        if spec.vector is not None:
            with make_vector(name, 2, seed=0) as venv:
                assert type(venv) is spec.vector_backend() and venv.max_episode_steps == spec.horizon
    with make_vector("ant-multigoal", 2, seed=0) as looped:
        assert isinstance(looped, GymLoopVectorEnv)
    with pytest.raises(ValueError, match=r"stepped in threads only \(ant, ant-d4\)"):
        make_vector("maze", 2, threads=1)


def test_a_new_environment_is_one_registered_spec():
    """What a new module's last lines do: register a spec, which the names, `make` and the batches then read."""
    from gisd.envs.arena import PlanarArenaEnv

    spec = EnvSpec("tiny-arena", "gisd-test/TinyArena-v0", PlanarArenaEnv, 5, walls=PlanarArenaEnv.walls)
    try:
        register(spec)
        assert spec_of("tiny-arena") is spec and env_id("tiny-arena") == spec.id
        assert make("tiny-arena").spec.max_episode_steps == 5
        with make_vector("tiny-arena", 2, seed=0) as venv:
            assert isinstance(venv, GymLoopVectorEnv) and venv.max_episode_steps == 5
        assert np.array_equal(declared("tiny-arena", "walls"), PlanarArenaEnv.walls)
        with pytest.raises(ValueError, match="clashes"):
            register(EnvSpec("tiny-arena", "gisd-test/Other-v0", PlanarArenaEnv, 5))
        with pytest.raises(ValueError, match="clashes"):
            register(EnvSpec("other", spec.id, PlanarArenaEnv, 5))
    finally:
        SPECS.pop("tiny-arena", None)
        gym.registry.pop(spec.id, None)


def test_a_malformed_spec_is_refused():
    with pytest.raises(ValueError, match="horizon"):
        EnvSpec("x", "gisd-test/X-v0", "m:X", 0)
    with pytest.raises(ValueError, match="observation"):
        EnvSpec("x", "gisd-test/X-v0", "m:X", 5, observation="voxels")
    with pytest.raises(ValueError, match="frame stack"):
        EnvSpec("x", "gisd-test/X-v0", "m:X", 5, frame_stack=3)
    with pytest.raises(ValueError, match="shared `preset`"):
        EnvSpec("x", "gisd-test/X-v0", "m:X", 5, gisd=dict(policy="plain"))
    with pytest.raises(TypeError):
        SPECS["ant"].preset["num_envs"] = 1  # a preset built from a spec cannot change it
