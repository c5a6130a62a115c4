"""Downstream control over frozen skills: the high level picks a unit skill every K steps, its equivariant
version is invariant in the paper's sense, π^h(g·z | g·s) = π^h(z | s), the goal-quadrant restriction
is a task the group maps onto the other quadrants, `gisd downstream` writes its files or refuses
bad input with one line and exit code 2, and a run stopped, killed or left with a corrupted checkpoint
resumes to exactly the rows of an uninterrupted one."""

import csv
import dataclasses
import json
import math
import signal

import gymnasium as gym
import numpy as np
import pytest
import torch

from gisd.cli import main
from gisd.downstream import DownstreamConfig, TaskEnvs, build_high_level, rollout, unit_skill
from gisd.downstream.figures import figure_title, mirrored_goal_skills, plot_fourier_skills
from gisd.downstream.hierarchical import (
    QUADRANT_SIGNS,
    TASKS,
    Downstream,
    HighLevelSAC,
    SemiMDPEpisodes,
    TransitionBuffer,
    act_on_task_obs,
    load_skill_run,
    quadrant_orbit,
    to_tensor,
)
from gisd.envs.ant_multigoals import multigoal_symmetry
from gisd.errors import UserError
from gisd.groups import FourierSpace
from gisd.nn import act, tanh_gaussian_log_prob
from gisd.runs import checkpoint as ckpt

torch.set_num_threads(1)

TINY = [
    "--steps",
    "1600",
    "--set",
    "hidden=16,16",
    "learning_starts=800",
    "grad_steps=2",
    "eval_every=1",
    "eval_skills=4",
    "num_envs=8",
    "partial_free_hidden=8",
    "buffer_size=1600",
    "--no-progress",
]
FAST = [
    "--steps",
    "400",
    "--no-progress",
    "--set",
    "num_envs=2",
    "hidden=16,16",
    "learning_starts=8",
    "grad_steps=2",
    "batch_size=8",
    "eval_episodes=2",
    "transfer_episodes=2",
]


@pytest.fixture(scope="module")
def skill_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("skills")
    runs = {"gisd": root / "ant-gisd", "metra": root / "ant-metra"}
    assert (
        main(["train", "--env", "ant", "--algo", "gisd", "--policy", "equivariant", "--out", str(runs["gisd"]), *TINY])
        == 0
    )
    assert main(["train", "--env", "ant", "--algo", "metra", "--out", str(runs["metra"]), *TINY]) == 0
    return runs


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------ the command
def test_downstream_over_gisd_skills_writes_metrics_transfer_and_the_fourier_figure(skill_runs, tmp_path):
    out = tmp_path / "ds"
    assert (
        main(
            [
                "downstream",
                str(skill_runs["gisd"]),
                "--task",
                "ant-multigoal",
                "--out",
                str(out),
                "--goal-quadrant",
                "1",
                "--fourier-figure",
                *FAST,
            ]
        )
        == 0
    )
    for name in ("config.json", "metrics.csv", "highlevel.pt", "transfer.json", "fourier_skills.png"):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())
    rows = read_csv(out / "metrics.csv")
    assert {"env_steps", "return", "eval_return", "loss/critic"} <= set(rows[0])
    assert [int(r["env_steps"]) for r in rows] == [400]
    assert rows[-1]["loss/critic"] != ""  # the SAC updated
    assert json.loads((out / "config.json").read_text())["goal_quadrant"] == 1
    transfer = json.loads((out / "transfer.json").read_text())
    assert transfer["high_level"] == "equivariant" and transfer["trained_on"] == "1"
    assert set(transfer["quadrants"]) == {"all", "1", "2", "3", "4"}
    assert transfer["orbit_of_trained_quadrant"] == [1, 2, 3, 4]  # C4 turns quadrant 1 onto every other
    assert all(0 <= v["return"] <= 200 for v in transfer["quadrants"].values())


def test_downstream_over_metra_skills_is_plain_sac(skill_runs, tmp_path):
    out = tmp_path / "ds"
    assert main(["downstream", str(skill_runs["metra"]), "--task", "ant-multigoal", "--out", str(out), *FAST]) == 0
    transfer = json.loads((out / "transfer.json").read_text())
    assert transfer["method"] == "metra" and transfer["high_level"] == "plain" and transfer["trained_on"] == "all"


def test_bad_input_is_one_line_and_exit_code_2(skill_runs, tmp_path, capsys):
    incomplete = tmp_path / "incomplete"
    incomplete.mkdir()
    (incomplete / "config.json").write_text((skill_runs["gisd"] / "config.json").read_text())
    cases = [
        ([str(skill_runs["gisd"]), "--task", "quadruped-goal"], "quadruped"),  # an Ant run on the Quadruped task
        ([str(tmp_path / "missing"), "--task", "ant-multigoal"], "does not exist"),
        ([str(incomplete), "--task", "ant-multigoal"], "checkpoint"),
        ([str(skill_runs["metra"]), "--task", "ant-multigoal", "--fourier-figure"], "GISD"),
        ([str(skill_runs["metra"]), "--task", "ant-multigoal", "--high-level", "equivariant"], "GISD"),
        ([str(skill_runs["gisd"]), "--task", "ant-multigoal", "--k", "500"], "episode length"),
    ]
    for i, (argv, words) in enumerate(cases):
        assert main(["downstream", *argv, "--out", str(tmp_path / f"out{i}"), "--no-progress"]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err


# ------------------------------------------------------------------ the semi-MDP
@pytest.fixture(scope="module")
def gisd_skills(skill_runs):
    return load_skill_run(skill_runs["gisd"], torch.device("cpu"))


@pytest.mark.parametrize("k", [25, 30])
def test_the_skill_changes_only_every_k_steps_and_is_unit_length(gisd_skills, k):
    envs = TaskEnvs(TASKS["ant-multigoal"], 2)
    calls = []
    rng = np.random.default_rng(0)

    def choose(obs):
        calls.append(obs.shape)
        a = rng.uniform(-1, 1, (2, gisd_skills.skill_dim)).astype(np.float32)
        return a, unit_skill(torch.as_tensor(a)).numpy()

    ep = rollout(envs, gisd_skills, choose, k, envs.reset([1, 2]))
    T = envs.horizon
    assert len(calls) == math.ceil(T / k) == ep.skills.shape[1]
    for t in range(T):
        np.testing.assert_array_equal(ep.skill_trace[:, t], ep.skills[:, t // k])
    np.testing.assert_allclose(np.linalg.norm(ep.skill_trace, axis=-1), 1.0, atol=1e-6)
    assert ep.rewards.shape == (2, math.ceil(T / k)) and (ep.returns <= T).all()
    envs.close()


def test_the_semi_mdp_is_invariant_over_equivariant_skills(gisd_skills):
    """Theorem 2: from g·s with skill g·z, K steps of the frozen equivariant skill policy reach g·s' and earn
    the same reward (up to float32 round-off in the policy, amplified by the contacts over K steps: ~1e-4 after
    25 steps, against the ≥ 0.1 the Ant moves and the O(1) error of a wrong group action)."""
    envs = TaskEnvs(TASKS["ant-multigoal"], 2)
    sym, rep = envs.symmetry, gisd_skills.space.representation
    envs.reset([5, 5])
    u = envs.envs[0].unwrapped
    u.goals = u.xy + np.array(
        [[2.0, 1.0], [4.0, -3.0], [0.0, -6.0], [-5.0, -4.0]]
    )  # the first goal within reach of the start
    g = sym.group.generators[0]
    state = u.get_state()
    obs = envs.set_states([state, sym.act_state(g, state)])
    np.testing.assert_allclose(obs[1], sym.act_obs(g, obs[0]), atol=1e-12)
    z = np.array([[0.6, 0.8]], dtype=np.float32)
    z = np.concatenate([z, rep.apply(g, z)])
    ep = rollout(envs, gisd_skills, lambda o: (z, z), 25, obs, high_level_steps=1)
    assert np.abs(ep.obs[1][0] - obs[0]).max() > 0.1  # the Ant moved
    np.testing.assert_allclose(ep.obs[1][1], sym.act_obs(g, ep.obs[1][0]), atol=2e-3)
    assert ep.rewards[0, 0] == ep.rewards[1, 0] > 0
    envs.close()


def test_unit_skill_normalises_and_commutes_with_the_group():
    space = FourierSpace.from_spec(multigoal_symmetry().group, "rot1")
    a = torch.randn(64, 2) * torch.rand(64, 1)
    z = unit_skill(a)
    torch.testing.assert_close(z.norm(dim=-1), torch.ones(64))
    for g in space.group:
        torch.testing.assert_close(unit_skill(act(space.representation, g, a)), act(space.representation, g, z))


def test_the_high_level_agent_acts_with_unit_skills(gisd_skills):
    sym = multigoal_symmetry()
    actor, critic = build_high_level(
        gym.spaces.Box(-np.inf, np.inf, (31,)), sym, 2, gisd_skills.space.representation, (16, 16)
    )
    agent = HighLevelSAC(
        actor,
        critic,
        skill_dim=2,
        lr=1e-3,
        discount=0.99,
        tau=0.005,
        alpha_init=0.1,
        target_entropy=-1.0,
        device=torch.device("cpu"),
    )
    for deterministic in (False, True):
        a, z = agent.act(np.random.default_rng(0).normal(size=(5, 31)) * 3, deterministic=deterministic)
        np.testing.assert_allclose(np.linalg.norm(z, axis=-1), 1.0, atol=1e-6)
        np.testing.assert_allclose(z, a / np.linalg.norm(a, axis=-1, keepdims=True), atol=1e-6)


def high_level_invariance_errors(actor, critic, sym, skill_rep, obs, dtype=torch.float64):
    """max over g of |log π^h(g·a | g·s) − log π^h(a | s)|, |Q(g·s, g·a) − Q(s, a)| and |z(g·s) − ρ(g) z(s)|.

    float64 keeps round-off out of the way of randomised weights; pixel encoders compute in float32.
    """
    actor, critic = actor.to(dtype), critic.to(dtype)
    errs = {"log_prob": 0.0, "critic": 0.0, "skill": 0.0}
    n = len(obs["goal"]) if isinstance(obs, dict) else len(obs)
    a = torch.rand(n, skill_rep.size, generator=torch.Generator().manual_seed(3), dtype=dtype) * 1.8 - 0.9
    with torch.no_grad():
        s = cast(to_tensor(obs, torch.device("cpu")), dtype)
        mean, log_std = actor(s)
        lp, q, z = tanh_gaussian_log_prob(mean, log_std, a), critic(s, a), unit_skill(torch.tanh(mean))
        for g in sym.group:
            gs = cast(to_tensor(act_on_task_obs(sym, g, obs), torch.device("cpu")), dtype)
            ga = act(skill_rep, g, a)
            m2, s2 = actor(gs)
            errs["log_prob"] = max(errs["log_prob"], float((tanh_gaussian_log_prob(m2, s2, ga) - lp).abs().max()))
            errs["critic"] = max(errs["critic"], float((critic(gs, ga) - q).abs().max()))
            errs["skill"] = max(errs["skill"], float((unit_skill(torch.tanh(m2)) - act(skill_rep, g, z)).abs().max()))
    return errs


def cast(obs, dtype):
    if isinstance(obs, dict):
        return {k: cast(v, dtype) for k, v in obs.items()}
    return obs if obs.dtype == torch.uint8 else obs.to(dtype)


def randomise(module, seed=1, scale=0.3):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * scale)


def test_the_equivariant_high_level_policy_is_invariant_on_ant_multigoal():
    sym = multigoal_symmetry()
    rep = FourierSpace.from_spec(sym.group, "rot1").representation
    actor, critic = build_high_level(gym.spaces.Box(-np.inf, np.inf, (31,)), sym, 2, rep, (32, 32))
    randomise(actor)
    randomise(critic)
    obs = np.random.default_rng(0).normal(size=(32, 31)) * 2
    errs = high_level_invariance_errors(actor, critic, sym, rep, obs)
    assert max(errs.values()) < 1e-5, errs
    # and a plain high level is not: the check has teeth
    plain, plain_q = build_high_level(gym.spaces.Box(-np.inf, np.inf, (31,)), sym, 2, None, (32, 32))
    assert high_level_invariance_errors(plain, plain_q, sym, rep, obs)["log_prob"] > 1e-2


def test_the_equivariant_high_level_policy_is_invariant_on_pixels_and_goal():
    env = TASKS["quadruped-goal"]
    task_env = gym.make("gisd/QuadrupedGoal-v0")
    sym = task_env.unwrapped.symmetry
    rep = FourierSpace.from_spec(sym.group, sym.skill_irreps).representation
    actor, critic = build_high_level(task_env.observation_space, sym, rep.size, rep, (16, 16))
    rng = np.random.default_rng(0)
    obs = {"pixels": rng.integers(0, 256, (3, 9, 64, 64), dtype=np.uint8), "goal": rng.uniform(-7.5, 7.5, (3, 2))}
    errs = high_level_invariance_errors(actor, critic, sym, rep, obs, dtype=torch.float32)
    assert max(errs.values()) < 1e-5, errs
    assert env.skill_obs(obs) is obs["pixels"]
    task_env.close()


# ------------------------------------------------------------------ goals in one quadrant
@pytest.mark.parametrize("quadrant", [1, 2, 3, 4])
def test_goal_quadrant_puts_every_goal_offset_in_that_quadrant(quadrant):
    envs = TaskEnvs(TASKS["ant-multigoal"], 3, quadrant)
    obs = envs.reset([0, 1, 2])
    for i, env in enumerate(envs.envs):
        u = env.unwrapped
        offsets = np.diff(np.vstack([u.xy, u.goals]), axis=0)
        assert (np.sign(offsets) == QUADRANT_SIGNS[quadrant]).all()
        np.testing.assert_array_equal(obs[i, 29:], u.goals[0])
    envs.close()


def test_the_group_maps_the_trained_quadrant_onto_its_orbit():
    assert quadrant_orbit(multigoal_symmetry(), 1) == [1, 2, 3, 4]
    from gisd.envs.quadruped import C2, xy_representation

    class Mirror:
        group, xy_rep = C2, xy_representation()

    assert quadrant_orbit(Mirror, 1) == [1, 4] and quadrant_orbit(Mirror, 2) == [2, 3]


# ------------------------------------------------------------------ the Quadruped's dict observations
def test_quadruped_goal_runs_over_a_pixel_skill_run(tmp_path):
    """A fake (untrained) pixel skill run: one short epoch through pixels, the dict buffer and an update."""
    from gisd.agents.methods import build_agent
    from gisd.runs import checkpoint as ckpt
    from gisd.training.config import preset

    cfg = preset("quadruped-gisd").override(hidden=(16, 16), device="cpu")
    env = gym.make("gisd/Quadruped-v0")
    agent = build_agent(
        cfg, env.observation_space.shape, env.action_space.shape[0], env.unwrapped.symmetry, torch.device("cpu")
    )
    env.close()
    run = tmp_path / "quadruped-run"
    run.mkdir()
    cfg.save(run / "config.json")
    ckpt.save_checkpoint(
        run / "ckpt_1.pt", {"agent": agent.training_state(), "epoch": 1, "env_steps": 0, "config": cfg.to_dict()}
    )
    ds = Downstream(
        DownstreamConfig(
            run=str(run),
            task="quadruped-goal",
            steps=200,
            k=100,
            num_envs=1,
            hidden=(16, 16),
            learning_starts=2,
            grad_steps=1,
            batch_size=2,
            eval_episodes=1,
            progress=False,
        ),
        tmp_path / "ds",
    )
    assert ds.equivariant and ds.agent.skill_dim == 4
    with ds:
        last = ds.run()[0]
    assert last["env_steps"] == 200 and "loss/critic" in last
    assert set(ds.record.buffer.obs) == {"pixels", "goal"} and ds.record.buffer.obs["pixels"].dtype == np.uint8
    data = mirrored_goal_skills(ds, steps=1)
    np.testing.assert_allclose(data["goals_g"], data["goals"] * [1, -1])  # the mirrored goal
    assert data["z"].shape == data["z_g"].shape == (1, 4)
    plot_fourier_skills(data, ds.skills.space, tmp_path / "fourier.png", figure_title(ds, data["g"]))
    assert (tmp_path / "fourier.png").is_file()
    ds.close()


# ------------------------------------------------------------------ checkpoints and --resume
class Killed(BaseException):
    """A kill in the middle of an epoch: nothing after it runs, no checkpoint is written."""


def interrupt(ds, epoch: int, how: str):
    """When `ds` starts epoch `epoch` (counted from 1): SIGTERM (it arrives during that epoch) or a kill."""
    collect = ds.collect

    def collect_and_interrupt(active):
        if ds.record.epoch + 1 == epoch:
            if how == "kill":
                raise Killed
            signal.raise_signal(getattr(signal, how))
        return collect(active)

    ds.collect = collect_and_interrupt
    return ds


def small_config(skills, **changes):
    """Epochs of 400 steps (2 envs), checkpoints every 2 epochs, evaluations every 2."""
    base = DownstreamConfig(
        run=str(skills.path),
        task="ant-multigoal",
        steps=2400,
        num_envs=2,
        hidden=(16, 16),
        learning_starts=8,
        grad_steps=2,
        batch_size=8,
        eval_every=2,
        eval_episodes=2,
        checkpoint_every=2,
        device="cpu",
        progress=False,
    )
    return dataclasses.replace(base, **changes)


def rows_but_timing(folder):
    return [{k: v for k, v in r.items() if k not in ("sps", "wall_time")} for r in read_csv(folder / "metrics.csv")]


def checkpoint_names(folder):
    return sorted(p.name for p in folder.glob("ckpt_*.pt"))


def tensorboard_scalars(folder, tag):
    """{step: [values]} of `tag` as TensorBoard reads them: the event files in the order they were begun, each
    resumed writer's purge (a session start at step p) dropping the events it is about to redo."""
    from tensorboard.backend.event_processing.event_file_loader import LegacyEventFileLoader

    files = [list(LegacyEventFileLoader(str(p)).Load()) for p in (folder / "tb").glob("events.out.tfevents.*")]
    out: dict[int, list] = {}
    for events in sorted(files, key=lambda ev: ev[0].wall_time):
        for e in events:
            if e.HasField("session_log") and e.session_log.status == e.session_log.START:
                out = {s: v for s, v in out.items() if s < e.step}
            for v in e.summary.value:
                if v.tag == tag:
                    out.setdefault(e.step, []).append(v.simple_value)
    return out


def test_a_stopped_killed_and_resumed_run_writes_the_rows_of_an_uninterrupted_one(gisd_skills, tmp_path):
    cfg = small_config(gisd_skills)  # 6 epochs
    with Downstream(cfg, tmp_path / "whole", skills=gisd_skills) as whole:
        whole.run()

    out = tmp_path / "parts"

    def resume(cfg):
        return Downstream(cfg, out, skills=gisd_skills, resume=True)

    # 1. a 4-epoch run (--resume on a folder with no run starts one) gets SIGTERM during epoch 3: it ends the
    #    epoch, checkpoints it and stops, without highlevel.pt
    short = dataclasses.replace(cfg, steps=1600)
    with interrupt(resume(short), 3, "SIGTERM") as ds:
        assert not ds.record.resumed and ds.record.resumed_from is None
        ds.run()
    assert ds.stopped_by == "SIGTERM" and ds.record.epoch == 3
    assert checkpoint_names(out) == ["ckpt_2.pt", "ckpt_3.pt"] and not (out / "highlevel.pt").exists()
    # 2. resumed, it finishes its 4 epochs
    with resume(short) as ds:
        assert ds.record.resumed_from == out / "ckpt_3.pt" and ds.record.epoch == 3
        ds.run()
    assert ds.stopped_by is None and (out / "highlevel.pt").is_file()
    # 3. resumed with more steps (and so a larger transition buffer) and killed in epoch 6, after epoch 5's
    #    row but before a checkpoint
    with pytest.raises(Killed), interrupt(resume(cfg), 6, "kill") as ds:
        ds.run()
    assert len(read_csv(out / "metrics.csv")) == 5 and checkpoint_names(out) == ["ckpt_3.pt", "ckpt_4.pt"]
    # 4. resumed from ckpt_4, it drops epoch 5's row and redoes it
    with resume(cfg) as ds:
        assert ds.record.resumed_from == out / "ckpt_4.pt" and len(read_csv(out / "metrics.csv")) == 4
        ds.run()

    rows = rows_but_timing(out)
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3, 4, 5, 6]
    assert rows == rows_but_timing(tmp_path / "whole")
    assert rows[-1]["loss/critic"] != "" and rows[1]["eval_return"] != ""
    assert checkpoint_names(out) == ["ckpt_4.pt", "ckpt_6.pt"]
    mine, theirs = (ckpt.load_checkpoint(f / "highlevel.pt") for f in (out, tmp_path / "whole"))
    assert mine["epoch"] == theirs["epoch"] == 6
    for key, t in theirs["highlevel"]["modules"].items():
        assert torch.equal(mine["highlevel"]["modules"][key], t), key
    # TensorBoard shows every epoch once, with the values of metrics.csv
    scalars = tensorboard_scalars(out, "return")
    assert sorted(scalars) == [400 * e for e in range(1, 7)]
    assert all(
        len(v) == 1 and math.isclose(v[0], float(r["return"]), rel_tol=1e-6)
        for (_, v), r in zip(sorted(scalars.items()), rows)
    )


def test_a_corrupted_newest_checkpoint_falls_back_to_the_previous_one(gisd_skills, tmp_path, capsys):
    cfg = small_config(gisd_skills, steps=1200, checkpoint_every=1)  # 3 epochs, a checkpoint after each
    out = tmp_path / "ds"
    with Downstream(cfg, out, skills=gisd_skills) as ds:
        ds.run()
    before = rows_but_timing(out)
    assert checkpoint_names(out) == ["ckpt_2.pt", "ckpt_3.pt"]
    data = (out / "ckpt_3.pt").read_bytes()
    (out / "ckpt_3.pt").write_bytes(data[: len(data) // 2])  # cut short, as by a full disk

    with Downstream(cfg, out, skills=gisd_skills, resume=True) as ds:
        err = capsys.readouterr().err
        assert "ckpt_3.pt is truncated" in err and "falling back to the previous checkpoint" in err, err
        r = ds.record
        assert r.resumed_from == out / "ckpt_2.pt" and r.epoch == 2 and len(read_csv(out / "metrics.csv")) == 2
        ds.run()
    assert rows_but_timing(out) == before

    # every checkpoint unusable: refused, rather than silently starting again
    (out / "ckpt_2.pt").write_bytes((out / "ckpt_2.pt").read_bytes()[:100])
    (out / "ckpt_3.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="no usable checkpoint"), Downstream(cfg, out, skills=gisd_skills, resume=True):
        pass


def test_downstream_resume_refuses_another_config_and_continues_a_stopped_run(
    skill_runs, tmp_path, capsys, monkeypatch
):
    out = tmp_path / "ds"
    line = ["downstream", str(skill_runs["gisd"]), "--task", "ant-multigoal", "--out", str(out), "--no-progress"]
    collect = Downstream.collect

    def sigterm_in_epoch_1(self, active):
        if self.record.epoch == 0:
            signal.raise_signal(signal.SIGTERM)
        return collect(self, active)

    monkeypatch.setattr(Downstream, "collect", sigterm_in_epoch_1)
    assert main([*line, *FAST, "checkpoint_every=5", "--steps", "800"]) == 143  # FAST's --steps, overridden
    assert "stopped by SIGTERM at epoch 1" in capsys.readouterr().out
    assert checkpoint_names(out) == ["ckpt_1.pt"] and not (out / "transfer.json").exists()
    monkeypatch.setattr(Downstream, "collect", collect)

    assert main(line) == 2  # without --resume, a folder that holds a run is refused as before
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already holds a downstream run" in err and "--resume" in err, err

    def no_work(*args, **kwargs):
        raise AssertionError("a refused --resume loaded the skills")

    with monkeypatch.context() as m:
        m.setattr("gisd.downstream.run.load_skill_run", no_work)
        for extra, field in (
            (["--k", "10"], "k"),
            (["--set", "hidden=32,32"], "hidden"),
            (["--seed", "3"], "seed"),
            (["--goal-quadrant", "2"], "goal_quadrant"),
        ):
            assert main([*line, "--resume", *extra]) == 2, extra
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1 and "was made with another config" in err and f"{field}: " in err, err
        assert main([*line, "--resume", "--out", str(skill_runs["gisd"])]) == 2  # a skill run is no downstream run
        assert "holds no downstream run" in capsys.readouterr().err
    assert len(read_csv(out / "metrics.csv")) == 1

    # the saved config supplies the options; steps may change
    assert main([*line, "--resume", "--steps", "1200"]) == 0
    stdout = capsys.readouterr().out
    assert "--resume: resuming from ckpt_1.pt, epoch 1 of 3" in stdout and "done: 1,200 env steps" in stdout, stdout
    assert [int(r["epoch"]) for r in read_csv(out / "metrics.csv")] == [1, 2, 3]
    assert json.loads((out / "config.json").read_text())["steps"] == 1200
    assert (out / "highlevel.pt").is_file() and (out / "transfer.json").is_file()
    assert main([*line, "--resume"]) == 0  # a finished run: nothing left to train
    assert [int(r["epoch"]) for r in read_csv(out / "metrics.csv")] == [1, 2, 3]


def test_the_transition_buffer_comes_back_as_saved_or_in_order_at_another_capacity():
    def episodes(start, n):  # n transitions of one episode, numbered from `start`
        obs = [np.full((1, 3), start + h, np.float64) for h in range(n + 1)]
        return SemiMDPEpisodes(
            obs=obs,
            actions=np.zeros((1, n, 2), np.float32),
            skills=np.zeros((1, n, 2), np.float32),
            rewards=np.arange(start, start + n, dtype=np.float64)[None],
            skill_trace=np.zeros((1, n, 2)),
            xy=np.zeros((1, n + 1, 2)),
        )

    buf = TransitionBuffer(5, np.zeros(3), 2)
    buf.add_episodes(episodes(0, 7))  # wrapped: slots hold 5, 6, 2, 3, 4
    state = buf.state_dict()
    same = TransitionBuffer(5, np.zeros(3), 2)
    same.load_state_dict(state)
    assert (same.size, same.pos) == (5, 2)
    np.testing.assert_array_equal(same.reward, [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(same.obs[None][:, 0], [5, 6, 2, 3, 4])
    larger = TransitionBuffer(8, np.zeros(3), 2)
    larger.load_state_dict(state)
    assert (larger.size, larger.pos) == (5, 5)
    np.testing.assert_array_equal(larger.reward[:5], [2, 3, 4, 5, 6])
    np.testing.assert_array_equal(larger.next_obs[None][:5, 0], [3, 4, 5, 6, 7])
    smaller = TransitionBuffer(3, np.zeros(3), 2)
    smaller.load_state_dict(state)
    assert (smaller.size, smaller.pos) == (3, 0)
    np.testing.assert_array_equal(smaller.reward, [4, 5, 6])
    with pytest.raises(UserError, match="shape"):
        TransitionBuffer(5, np.zeros(4), 2).load_state_dict(state)
