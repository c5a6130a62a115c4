"""Evaluating a trained run: restore its skill policy, roll out skills, measure coverage, draw φ.

    cfg, agent, epoch = load_run("runs/ant-gisd-seed0")
    result = evaluate_run("runs/ant-gisd-seed0", skills=48)   # writes runs/ant-gisd-seed0/eval/

Coverage is measured as both papers count it: 48 trajectories (METRA's protocol) with deterministic
(mean) actions and z uniform on the unit sphere; METRA counts the distinct 1×1 (x, y) cells visited,
GISD the fraction of the cells of the environment's `coverage_region` ([-30, 30]² for Ant). By default
the skills and start states are drawn as the trainer's evaluation draws them, so evaluating the final
checkpoint with `skills = eval_skills` reproduces the last coverage in metrics.csv.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gisd.agents.methods import method_of
from gisd.envs import declared
from gisd.envs.vector import make_vector
from gisd.errors import UserError
from gisd.evaluation.coverage import coverage, dead_ends_reached, region_coverage
from gisd.evaluation.spaces import check_same_spaces, spaces_of
from gisd.runs import checkpoint as ckpt
from gisd.runs import streams
from gisd.training.config import PRESETS, Config, default_preset_for

EVAL_DIR = "eval"
"""Where `evaluate_run` writes inside a run folder (unless told otherwise)."""
METRA_SKILLS = 48
"""METRA's evaluation protocol: 48 trajectories."""


@dataclass
class LoadedRun:
    """A run restored for evaluation: its config, the agent (networks only) and where it came from."""

    cfg: Config
    agent: "torch.nn.Module"
    epoch: int
    env_steps: int
    checkpoint: Path


def load_run_state(run_dir, device: str = "cpu") -> LoadedRun:
    """Validate a run folder and restore its agent from the newest readable checkpoint (networks only, no buffer)."""
    from gisd.agents.methods import build_agent
    from gisd.runs.device import resolve_device

    run = Path(run_dir)
    if not run.exists():
        raise UserError(f"run folder {run} does not exist")
    if not run.is_dir():
        raise UserError(f"{run} is not a folder")
    if not (run / "config.json").is_file():
        raise UserError(f"{run} has no config.json: not a run folder")
    cfg = Config.load(run / "config.json")
    cfg.validate()
    paths = ckpt.checkpoint_paths(run)
    if not paths:
        raise UserError(f"{run} has no checkpoint (ckpt_<epoch>.pt); it has not finished its first epoch")
    errors = []
    for path in paths:  # the newest readable one; a file rotated away or cut by a kill falls back to the previous
        try:
            state = ckpt.load_checkpoint(path)
            break
        except UserError as exc:
            errors.append(str(exc))
    else:
        raise UserError(f"{run} has no readable checkpoint: " + "; ".join(errors))
    saved_env = (state.get("config") or {}).get("env", cfg.env)
    if saved_env != cfg.env:
        raise UserError(
            f"environment mismatch: {path} was trained on {saved_env}, but {run / 'config.json'} says {cfg.env}"
        )
    obs_shape, action_dim, symmetry = spaces_of(cfg.env)
    agent = build_agent(cfg, obs_shape, action_dim, symmetry, resolve_device(device))
    try:
        agent.load_state_dict(state["agent"]["modules"])
    except (KeyError, TypeError):
        raise UserError(f"{path} holds no agent state") from None
    except RuntimeError as exc:
        first = str(exc).splitlines()[1].strip() if len(str(exc).splitlines()) > 1 else str(exc)
        raise UserError(
            f"{path} does not fit the networks of {cfg.algo} on {cfg.env} in its config.json "
            f"(environment or network mismatch: {first[:160]})"
        ) from None
    agent.eval()
    return LoadedRun(cfg, agent, int(state.get("epoch", 0)), int(state.get("env_steps", 0)), path)


def load_run(run_dir, device: str = "cpu"):
    """(cfg, agent, checkpoint_epoch) of a run folder; UserError naming what is missing or unreadable."""
    loaded = load_run_state(run_dir, device)
    return loaded.cfg, loaded.agent, loaded.epoch


def evaluation_seeds(cfg: Config, epoch: int, seed: int | None = None) -> tuple[int | list[int], int]:
    """(skill seed, start-state seed): the trainer's evaluation seeds after `epoch` epochs, for the run's seed
    or another."""
    s = cfg.seed if seed is None else seed
    return streams.evaluation_skills(s, epoch, cfg.eval_skill_draw), streams.evaluation_starts(s)


def rollout_skills(agent, env_name: str, z: np.ndarray, seed: int, deterministic: bool = True) -> dict[str, np.ndarray]:
    """One episode per skill, side by side: xy (n, T+1, 2) and φ(s_t) (n, T+1, D)."""
    env = make_vector(env_name, len(z), seed=seed)
    try:
        obs, info = env.reset(seed=seed)
        if "xy" not in info:
            raise UserError(f"{env_name} reports no (x, y) position (info['xy']): coverage is undefined there")
        xy, phi = [info["xy"]], [agent.encode(obs)]
        for _ in range(env.max_episode_steps):
            obs, info = env.step(agent.act(obs, z, deterministic=deterministic))
            xy.append(info["xy"])
            phi.append(agent.encode(obs))
    finally:
        env.close()
    return {"xy": np.stack(xy, axis=1), "phi": np.stack(phi, axis=1)}


def coverage_metrics(xy: np.ndarray, region=None, dead_ends=None) -> dict:
    """METRA's count of visited 1×1 cells, GISD's fraction of the region's cells (None without a region) and
    how many of the environment's dead ends the skills reach (None where it declares none: the maze does)."""
    return {
        "coverage": coverage(xy),
        "coverage_frac": region_coverage(xy, region) if region is not None else None,
        "dead_ends": dead_ends_reached(xy, dead_ends) if dead_ends is not None else None,
    }


def coverage_region(env_name: str):
    region = declared(env_name, "coverage_region")
    return None if region is None else tuple(float(v) for v in region)


def evaluate_run(
    run_dir,
    *,
    skills: int = METRA_SKILLS,
    seed: int | None = None,
    env_name: str | None = None,
    video: bool = False,
    orbit: bool = False,
    horizon: int | None = None,
    orbit_skills: int = 8,
    out_dir=None,
    device: str = "cpu",
) -> dict:
    """Evaluate the newest checkpoint of a run and write figures and eval.json into `out_dir` (default RUN/eval).

    :param skills: trajectories (METRA: 48), one skill each, z uniform on the sphere, deterministic actions.
    :param seed: evaluation seed (default: the run's, as the trainer evaluates).
    :param env_name: evaluate in another environment with the same spaces (default: the run's).
    :param video: also write video.gif, the skills' (x, y) trajectories drawn step by step.
    :param orbit: also measure skill orbit consistency (orbit.json, orbit.png); see `gisd.evaluation.orbit`.
    :returns: what eval.json holds.
    """
    from gisd.evaluation import plots

    if skills < 1:
        raise UserError(f"--skills must be >= 1, got {skills}")
    loaded = load_run_state(run_dir, device)
    cfg, agent = loaded.cfg, loaded.agent
    env_name = env_name or cfg.env
    check_same_spaces(cfg.env, env_name)
    out = _output_folder(Path(out_dir) if out_dir is not None else Path(run_dir) / EVAL_DIR)
    skill_seed, env_seed = evaluation_seeds(cfg, loaded.epoch, seed)
    z = agent.sample_skills(skills, np.random.default_rng(skill_seed))
    traj = rollout_skills(agent, env_name, z, seed=env_seed)
    region = coverage_region(env_name)
    what = f"{method_name(cfg)} on {env_name}, {loaded.env_steps:,} env steps"
    result = {
        "run": str(run_dir),
        "checkpoint": loaded.checkpoint.name,
        "epoch": loaded.epoch,
        "env_steps": loaded.env_steps,
        "env": env_name,
        "algo": cfg.algo,
        "policy": method_of(cfg).variant,
        "skills": skills,
        "skill_dim": agent.skill_dim,
        "seed": {"skills": skill_seed, "start": env_seed},
        "deterministic": True,
        "episode_steps": traj["xy"].shape[1] - 1,
        **coverage_metrics(traj["xy"], region, declared(env_name, "dead_ends")),
        "coverage_region": list(region) if region is not None else None,
        "files": {"skills": "skills.png", "phi": "phi.png"},
    }
    title = f"{what}: {result['coverage']} cells"
    plots.plot_skills(traj["xy"], z, out / "skills.png", title=title, region=region, walls=declared(env_name, "walls"))
    plots.plot_phi(traj["phi"], z, out / "phi.png", title=f"φ(s_t) of {skills} skills, {what}")
    if video:
        plots.write_trajectory_video(traj["xy"], z, out / "video.gif", title=what, region=region)
        result["files"]["video"] = "video.gif"
    if orbit:
        o = _orbit_files(agent, cfg, env_name, traj, out, what, orbit_skills, horizon, env_seed, result["files"])
        result["orbit"] = orbit_summary(o)
    ckpt.atomic_write_text(out / "eval.json", json.dumps(result, indent=1) + "\n")
    result["files"]["eval"] = "eval.json"
    result["out"] = str(out)
    return result


def _output_folder(out: Path) -> Path:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
    return out


def _orbit_files(agent, cfg, env_name, traj, out: Path, what: str, skills, horizon, seed, files: dict) -> dict:
    """orbit.json (and orbit.png where orbits are defined): the skill orbit consistency beside the skill set's
    asymmetry, which, unlike the z-indexed orbit error, needs no g·z."""
    from gisd.evaluation import plots
    from gisd.evaluation.orbit import UndefinedOrbitError, orbit_consistency
    from gisd.evaluation.set_symmetry import skill_set_asymmetry

    try:
        o = orbit_consistency(agent, cfg, env_name, skills=skills, horizon=horizon, seed=seed)
    except UndefinedOrbitError as exc:
        o = {"defined": False, "reason": str(exc), "env": env_name, "algo": cfg.algo}
    else:
        plots.plot_orbit_errors({method_name(cfg): o}, out / "orbit.png", title=f"skill orbit consistency, {what}")
        files["orbit_plot"] = "orbit.png"
    o.update(skill_set_asymmetry(traj["xy"], spaces_of(env_name)[2]))
    ckpt.atomic_write_text(out / "orbit.json", json.dumps(o, indent=1) + "\n")
    files["orbit"] = "orbit.json"
    return o


def orbit_summary(o: dict) -> dict:
    """The scalars of an orbit_consistency result and the skill set's asymmetry (the curves left out)."""
    set_keys = ("set_asymmetry_cells", "set_asymmetry_trajectories", "set_skills")
    if not o.get("defined", True):
        return {"defined": False, "reason": o.get("reason"), **{k: o[k] for k in set_keys if k in o}}
    keys = (
        "defined",
        "group",
        "skills",
        "horizon",
        "chaos_horizon",
        "summary_step",
        "orbit_error",
        "orbit_error_max",
        "orbit_error_xy",
        "skill_representation",
    ) + set_keys
    return {k: o[k] for k in keys if k in o}


def method_name(cfg: Config) -> str:
    """`metra`, or `gisd-<policy>` (equivariant, partial or plain SAC), with `[irreps]` when the skills' frequency
    mask is not the one of the environment's GISD preset (e.g. `gisd-equivariant[trivial,rot1]`), and
    ` norm=<normalize_obs>` when the observation normalisation is not the preset's (e.g. the Ant's GISD as the
    paper runs it, `gisd-partial norm=none`, beside the preset's orbit-averaged one), and ` bf16` for updates
    asked for in bf16 (`--precision bf16`; `auto` is not marked, being fp32 until bf16 is measured to learn
    alike)."""
    method = method_of(cfg)
    preset = PRESETS.get(default_preset_for(cfg.env, method.name) or "", {})
    name = method.label(cfg, preset.get("irreps"))
    norm = preset.get("normalize_obs", Config.normalize_obs)
    name = name if cfg.normalize_obs == norm else f"{name} norm={cfg.normalize_obs}"
    return f"{name} bf16" if cfg.precision == "bf16" else name
