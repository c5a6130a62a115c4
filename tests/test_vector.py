"""Vector environments: a batch of N steps exactly as N single environments, reproducibly."""

import numpy as np
import pytest

from gisd.envs import make
from gisd.envs.vector import AntVectorEnv, ArenaVectorEnv, GymLoopVectorEnv, make_vector


def random_actions(venv, rng, scale=1.2):
    low, high = venv.single_action_space.low, venv.single_action_space.high
    return rng.uniform(scale * low, scale * high, size=(venv.num_envs, *low.shape))  # some out of bounds


def rollout(venv, steps, seed=0, reset_seed=None):
    rng = np.random.default_rng(seed)
    obs, info = venv.reset(seed=reset_seed)
    out, xy = [obs], [info["xy"]]
    for _ in range(steps):
        obs, info = venv.step(random_actions(venv, rng))
        out.append(obs)
        xy.append(info["xy"])
    return np.stack(out), np.stack(xy)


def test_make_vector_picks_the_native_batches():
    assert isinstance(make_vector("arena", 2), ArenaVectorEnv)
    with make_vector("gisd/Ant-v0", 2, threads=1) as ant:
        assert isinstance(ant, AntVectorEnv)
    with pytest.raises(ValueError, match="valid"):
        make_vector("no-such-env", 2)
    with pytest.raises(ValueError, match="positive integer"):
        make_vector("arena", 0)
    with pytest.raises(ValueError, match="stepped in threads only"):
        make_vector("arena", 2, threads=2)


@pytest.mark.parametrize("name", ["arena", "ant"])
def test_the_batch_steps_like_single_environments(name):
    """From the same states, under the same actions, environment i of the batch is the i-th single env, bit for bit."""
    n, steps = 3, 40
    with make_vector(name, n, seed=5) as venv:
        obs, _ = venv.reset()
        singles = [make(name).unwrapped for _ in range(n)]
        states = venv.get_state()
        np.testing.assert_array_equal(np.stack([env.set_state(s) for env, s in zip(singles, states)]), obs)
        rng = np.random.default_rng(0)
        for _ in range(steps):
            a = random_actions(venv, rng)
            obs, info = venv.step(a)
            expected = [env.step(ai) for env, ai in zip(singles, a)]
            np.testing.assert_array_equal(obs, np.stack([e[0] for e in expected]))
            np.testing.assert_array_equal(info["xy"], np.stack([e[4]["xy"] for e in expected]))
        np.testing.assert_array_equal(venv.get_state(), np.stack([env.get_state() for env in singles]))


@pytest.mark.parametrize("name", ["arena", "ant"])
def test_a_batch_of_one_resets_like_the_single_environment_with_the_same_seed(name):
    obs, info = make(name).reset(seed=11)
    with make_vector(name, 1, seed=11) as venv:
        vobs, vinfo = venv.reset()
    np.testing.assert_array_equal(vobs, obs[None])
    np.testing.assert_array_equal(vinfo["xy"], info["xy"][None])


def test_ant_threads_do_not_change_the_result():
    with make_vector("ant", 4, seed=2, threads=1) as one, make_vector("ant", 4, seed=2, threads=2) as two:
        np.testing.assert_array_equal(rollout(one, 15)[0], rollout(two, 15)[0])


def test_the_gymnasium_loop_matches_the_native_arena_batch():
    native = make_vector("arena", 3)
    loop = GymLoopVectorEnv("gisd/PlanarArena-v0", 3, seed=0)
    loop.reset()
    native.reset()
    states = loop.get_state()
    np.testing.assert_array_equal(native.set_state(states), states)
    rng = np.random.default_rng(1)
    for _ in range(30):
        a = random_actions(native, rng)
        o1, i1 = native.step(a)
        o2, i2 = loop.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(i1["xy"], i2["xy"])
    assert loop.symmetry is not None and loop.max_episode_steps == native.max_episode_steps


@pytest.mark.parametrize(
    "build",
    [
        lambda seed: make_vector("arena", 4, seed=seed),
        lambda seed: make_vector("ant", 2, seed=seed),
        lambda seed: GymLoopVectorEnv("gisd/PlanarArena-v0", 4, seed=seed),
    ],
    ids=["arena", "ant", "gym-loop"],
)
def test_seeds_reproduce_episodes(build):
    def run(seed, reset_seed=None):
        venv = build(seed)
        try:
            first = rollout(venv, 10, reset_seed=reset_seed)[1]
            second = rollout(venv, 10)[1]  # the next episode continues the random stream
            return first, second
        finally:
            venv.close()

    a, b = run(0), run(0)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0][0], a[1][0])  # a new episode starts elsewhere
    assert not np.array_equal(a[0][0], run(1)[0][0])
    np.testing.assert_array_equal(run(7, reset_seed=3)[0], run(8, reset_seed=3)[0])  # reset(seed) reseeds
    x = a[0][0]
    assert len(np.unique(x, axis=0)) == len(x)  # the environments of a batch start apart


def test_the_arena_batch_commutes_with_the_symmetry():
    venv = make_vector("arena", 64, seed=0)
    sym = venv.symmetry
    rng = np.random.default_rng(0)
    venv.reset()
    for _ in range(30):
        venv.step(random_actions(venv, rng))
    s, a = venv.get_state(), random_actions(venv, rng)
    venv.step(a)
    nxt = venv.get_state()
    for g in sym.group:
        venv.set_state(sym.act_state(g, s))
        np.testing.assert_array_equal(venv.step(sym.act_action(g, a))[0], sym.act_obs(g, nxt))


@pytest.mark.parametrize("name", ["arena", "ant"])
def test_bad_actions_and_misuse_raise(name):
    with make_vector(name, 2, seed=0) as venv:
        shape = (2, *venv.single_action_space.shape)
        with pytest.raises(RuntimeError, match="reset"):
            venv.step(np.zeros(shape))
        venv.reset()
        bad = np.zeros(shape)
        bad[1, 0] = np.nan
        with pytest.raises(ValueError, match=r"environment\(s\) \[1\]"):
            venv.step(bad)
        with pytest.raises(ValueError, match="shape"):
            venv.step(np.zeros((3, *shape[1:])))
        with pytest.raises(ValueError, match="shape"):
            venv.set_state(np.zeros((3, venv.get_state().shape[1])))


def test_the_horizon_is_fixed_and_shared():
    venv = make_vector("arena", 2, seed=0)
    venv.reset()
    for _ in range(venv.max_episode_steps):
        venv.step(np.zeros((2, 2)))
    with pytest.raises(RuntimeError, match="episode is over"):
        venv.step(np.zeros((2, 2)))
    venv.reset()
    assert venv.elapsed_steps == 0


@pytest.mark.parametrize("threads", [1, 2])
def test_a_run_s_thread_budget_reaches_torch_and_the_ant_batch(threads, tmp_path):
    """On a Ray node a worker sees every core: the run's `threads` must bound MuJoCo's pool, not only torch's."""
    import torch

    from gisd.training.config import preset
    from gisd.training.trainer import Trainer

    before = torch.get_num_threads()
    try:
        cfg = preset("ant-metra").override(threads=threads, hidden=(32, 32), buffer_size=2_000, progress=False)
        trainer = Trainer(cfg, tmp_path / "run")
        assert torch.get_num_threads() == threads
        assert len(trainer.env._shares) == threads and (trainer.env._pool is None) == (threads == 1)
    finally:
        torch.set_num_threads(before)
    arena = Trainer(preset("arena-gisd").override(threads=1, progress=False), tmp_path / "arena")
    assert arena.env.num_envs == 8  # no simulator threads to bound: accepted, ignored
