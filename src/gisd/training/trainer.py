"""The training loop: collect skill episodes in a vectorised environment, update, evaluate, checkpoint.

An epoch is `num_envs` episodes collected side by side with one batched policy call per step (METRA: 8
trajectories of 200 steps), then `grad_steps` updates once `learning_starts` transitions are stored.
The run folder holds config.json, metrics.csv, TensorBoard events (tb/), checkpoints (ckpt_<epoch>.pt,
rotated) and the latest skill plot (skills.png). Everything a resumed run needs is in the checkpoint —
networks, optimisers, λ, α, the RNG states, the counters and the replay buffer — so that `--resume`
continues a CPU run with a fixed seed exactly as if it had never stopped.
"""

from __future__ import annotations

import csv
import io
import math
import signal
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from gisd.agents.networks import build_networks, orbit_averaged_statistics
from gisd.agents.skill_discovery import NonFiniteError, SkillAgent, check_finite
from gisd.envs import make, symmetry_of
from gisd.envs.vector import make_vector
from gisd.errors import UserError
from gisd.evaluation.coverage import coverage, region_coverage
from gisd.groups import FourierSpace
from gisd.training import checkpoint as ckpt
from gisd.training.buffer import EpisodeReplayBuffer
from gisd.training.config import Config

METRIC_FIELDS = ["epoch", "env_steps", "coverage", "coverage_frac", "sps", "wall_time", "loss/phi", "loss/dual",
                 "loss/critic", "loss/actor", "loss/alpha", "reward", "dual_lam", "alpha", "phi_step", "entropy"]


# fields a resumed run may change: train longer, on another device, with or without a progress bar
RESUMABLE_CHANGES = ("steps", "device", "progress")


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise UserError(f"unknown device {name!r}; use auto, cpu, cuda or cuda:N") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UserError(f"device {name!r} asked for, but CUDA is not available on this machine")
    return dev


def skill_space(cfg: Config, symmetry) -> FourierSpace | None:
    """GISD's Fourier skill space (the frequency mask), or None for METRA."""
    if cfg.algo != "gisd":
        return None
    if symmetry is None:
        raise UserError(f"GISD needs an environment that declares a symmetry; {cfg.env} declares none")
    try:
        return FourierSpace.from_spec(symmetry.group, cfg.irreps or symmetry.skill_irreps)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def normalizer_stats(cfg: Config, symmetry):
    if cfg.normalize_obs == "none":
        return None
    from gisd.envs.statistics import observation_statistics

    mean, std = observation_statistics(cfg.env)
    if cfg.normalize_obs == "orbit":
        if symmetry is None or symmetry.obs_rep is None:
            raise UserError("orbit-averaged normalisation needs an environment with a vector observation symmetry")
        mean, std = orbit_averaged_statistics(mean, std, symmetry.obs_rep)
    return mean, std


def build_agent(cfg: Config, obs_shape, action_dim: int, symmetry, device: torch.device) -> SkillAgent:
    space = skill_space(cfg, symmetry)
    if cfg.algo == "gisd" and cfg.policy != "plain" and symmetry is None:
        raise UserError(f"an {cfg.policy} policy needs an environment that declares a symmetry")
    skill_dim = space.dim if space is not None else cfg.skill_dim
    phi, actor, c1, c2 = build_networks(
        obs_shape=obs_shape, action_dim=action_dim, skill_dim=skill_dim, hidden=tuple(cfg.hidden), algo=cfg.algo,
        policy=cfg.policy, symmetry=symmetry, skill_rep=space.representation if space is not None else None,
        normalizer_stats=normalizer_stats(cfg, symmetry),
        free_hidden=tuple(cfg.partial_free_hidden), gate_tolerance=cfg.partial_gate_tolerance)
    return SkillAgent(phi, actor, c1, c2, action_dim=action_dim, skill_dim=skill_dim, lr=cfg.lr, discount=cfg.discount,
                      tau=cfg.tau, alpha_init=cfg.alpha_init, target_entropy=-cfg.target_entropy_scale * action_dim,
                      dual_lam_init=cfg.dual_lam_init, dual_slack=cfg.dual_slack, constraint=cfg.constraint, device=device)


class MetricsLog:
    """metrics.csv, one row per epoch; on resume, rows past the checkpoint are dropped (no duplicates)."""

    def __init__(self, path: Path):
        self.path = path

    def truncate_after(self, epoch: int) -> None:
        if not self.path.exists():
            return
        rows = self.read()
        keep = [r for r in rows if int(r["epoch"]) <= epoch]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=METRIC_FIELDS)
        w.writeheader()
        w.writerows(keep)
        ckpt.atomic_write_text(self.path, buf.getvalue())

    def read(self) -> list[dict]:
        with open(self.path, newline="") as f:
            text = f.read()
        lines = text.splitlines(keepends=True)
        if lines and not text.endswith("\n"):
            lines = lines[:-1]  # a row cut by a kill is not a row
        return list(csv.DictReader(lines))

    def append(self, row: dict) -> None:
        new = not self.path.exists()
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=METRIC_FIELDS, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: ("" if row.get(k) is None else row[k]) for k in METRIC_FIELDS})
            f.flush()


@contextmanager
def stop_signals():
    """Turn SIGINT/SIGTERM into a flag, so the loop checkpoints and exits between epochs."""
    state = {"stop": None}

    def handler(signum, frame):
        state["stop"] = signal.Signals(signum).name

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield state
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class Trainer:
    def __init__(self, cfg: Config, out: Path, resume: bool = False):
        cfg.validate()
        self.cfg, self.out = cfg, Path(out)
        self.device = resolve_device(cfg.device)
        self._prepare_folder(resume)
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.env = make_vector(cfg.env, cfg.num_envs, seed=cfg.seed)
        self.symmetry = self.env.symmetry
        obs_shape = self.env.single_observation_space.shape
        action_dim = int(np.prod(self.env.single_action_space.shape))
        self.T = self.env.max_episode_steps
        self.agent = build_agent(cfg, obs_shape, action_dim, self.symmetry, self.device)
        pixels = len(obs_shape) == 3
        self.buffer = EpisodeReplayBuffer(cfg.buffer_size, self.T, obs_shape, action_dim, self.agent.skill_dim,
                                          obs_dtype=np.uint8 if pixels else np.float32, frame_stack=3 if pixels else 1)
        self.metrics = MetricsLog(self.out / "metrics.csv")
        self.epoch, self.env_steps, self.wall_time = 0, 0, 0.0
        if resume:
            self._restore()
        self.eval_env = None

    # ---------------------------------------------------------------- run folder
    def _prepare_folder(self, resume: bool) -> None:
        cfg_path = self.out / "config.json"
        if resume:
            if not self.out.is_dir():
                raise UserError(f"--resume: {self.out} is not a folder")
            saved = Config.load(cfg_path)
            mine, theirs = self.cfg.to_dict(), saved.to_dict()
            diff = sorted(k for k in mine if k not in RESUMABLE_CHANGES and mine[k] != theirs.get(k))
            if diff:
                shown = ", ".join(f"{k}: {theirs.get(k)!r} there, {mine[k]!r} here" for k in diff[:4])
                raise UserError(f"--resume: {self.out} was made with another config ({shown})")
            return
        if cfg_path.exists():
            raise UserError(f"{self.out} already holds a run; pass --resume to continue it or choose another --out")
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self.cfg.save(cfg_path)
        except OSError as exc:
            raise UserError(f"cannot write to {self.out}: {exc.strerror or exc}") from None

    def _restore(self) -> None:
        paths = ckpt.checkpoint_paths(self.out)
        if not paths:
            self.metrics.truncate_after(0)
            return
        errors = []
        for path in paths:  # the newest readable one: a corrupted file falls back to the previous
            try:
                state = ckpt.load_checkpoint(path)
                break
            except UserError as exc:
                errors.append(str(exc))
        else:
            raise UserError("no readable checkpoint: " + "; ".join(errors))
        self.agent.load_training_state(state["agent"])
        self.buffer.load_state_dict(state["buffer"])
        self.rng.bit_generator.state = _rng_state_from(state["numpy_rng"])
        torch.set_rng_state(state["torch_rng"])
        self.epoch, self.env_steps, self.wall_time = int(state["epoch"]), int(state["env_steps"]), float(state["wall_time"])
        self.metrics.truncate_after(self.epoch)

    def save_checkpoint(self) -> Path:
        path = self.out / f"ckpt_{self.epoch}.pt"
        ckpt.save_checkpoint(path, {
            "agent": self.agent.training_state(), "buffer": self.buffer.state_dict(),
            "numpy_rng": _rng_state_to(self.rng.bit_generator.state), "torch_rng": torch.get_rng_state(),
            "epoch": self.epoch, "env_steps": self.env_steps, "wall_time": self.wall_time, "config": self.cfg.to_dict(),
        })
        ckpt.rotate(self.out, self.cfg.keep_checkpoints)
        return path

    # ---------------------------------------------------------------- collection and evaluation
    def collect_epoch(self) -> None:
        n = self.cfg.num_envs
        z = self.agent.sample_skills(n, self.rng)
        obs, _ = self.env.reset(seed=_episode_seed(self.cfg.seed, self.epoch))
        traj = np.empty((n, self.T + 1, *obs.shape[1:]), dtype=self.buffer.obs_dtype)
        actions = np.empty((n, self.T, self.env.single_action_space.shape[0]), dtype=np.float32)
        traj[:, 0] = obs
        for t in range(self.T):
            a = self.agent.act(obs, z)
            obs, _ = self.env.step(a)
            traj[:, t + 1] = obs
            actions[:, t] = a
        if traj.dtype != np.uint8 and not np.isfinite(traj).all():
            raise NonFiniteError(f"non-finite observation at env step {self.env_steps + n * self.T}")
        self.buffer.add_episodes(traj, actions, z)
        self.env_steps += n * self.T

    def evaluation_skills(self) -> np.ndarray:
        """A fixed set of skills (same every evaluation, so curves compare like with like)."""
        return self.agent.sample_skills(self.cfg.eval_skills, np.random.default_rng(10_000 + self.cfg.seed))

    def rollout(self, z: np.ndarray, deterministic: bool = True, seed: int = 0):
        if self.eval_env is None or self.eval_env.num_envs != len(z):
            self.eval_env = make_vector(self.cfg.env, len(z), seed=seed)
        obs, info = self.eval_env.reset(seed=seed)
        xy = [info["xy"]]
        for _ in range(self.T):
            obs, info = self.eval_env.step(self.agent.act(obs, z, deterministic=deterministic))
            xy.append(info["xy"])
        return np.stack(xy, axis=1)  # (skills, T+1, 2)

    def evaluate(self) -> dict:
        z = self.evaluation_skills()
        xy = self.rollout(z, seed=20_000 + self.cfg.seed)
        region = getattr(make(self.cfg.env).unwrapped, "coverage_region", None)
        out = {"coverage": coverage(xy), "coverage_frac": region_coverage(xy, region) if region is not None else None}
        from gisd.evaluation.plots import plot_skills

        plot_skills(xy, z, self.out / "skills.png", title=f"{self.cfg.algo} on {self.cfg.env}, {self.env_steps:,} env steps",
                    region=region)
        return out

    # ---------------------------------------------------------------- the loop
    def train(self) -> dict:
        cfg = self.cfg
        steps_per_epoch = cfg.num_envs * self.T
        total_epochs = math.ceil(cfg.steps / steps_per_epoch)
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(self.out / "tb"), purge_step=self.env_steps or None)
        bar = _progress(cfg, total_epochs * steps_per_epoch, self.env_steps)
        last = {}
        try:
            with stop_signals() as sig:
                while self.epoch < total_epochs:
                    t0 = time.perf_counter()
                    self.collect_epoch()
                    stats = self.update_epoch()
                    self.epoch += 1
                    row = {"epoch": self.epoch, "env_steps": self.env_steps, **stats}
                    if self.epoch % cfg.eval_every == 0 or self.epoch == total_epochs:
                        row.update(self.evaluate())
                    dt = time.perf_counter() - t0
                    self.wall_time += dt
                    row.update(sps=round(steps_per_epoch / dt, 1), wall_time=round(self.wall_time, 2))
                    check_finite({k: v for k, v in row.items() if isinstance(v, float)}, self.env_steps)
                    self.metrics.append(row)
                    for k, v in row.items():
                        if isinstance(v, (int, float)) and k not in ("epoch", "env_steps"):
                            writer.add_scalar(k, v, self.env_steps)
                    last = row
                    if bar is not None:
                        bar.update(steps_per_epoch)
                        bar.set_postfix(sps=row["sps"], coverage=row.get("coverage", last.get("coverage")))
                    if self.epoch % cfg.checkpoint_every == 0 or self.epoch == total_epochs or sig["stop"]:
                        self.save_checkpoint()
                    if sig["stop"]:
                        print(f"stopped by {sig['stop']} at epoch {self.epoch}; resume with --resume", flush=True)
                        break
        finally:
            writer.close()
            if bar is not None:
                bar.close()
        return last

    def update_epoch(self) -> dict:
        if len(self.buffer) < self.cfg.learning_starts:
            return {}
        acc: dict[str, list] = {}
        for _ in range(self.cfg.grad_steps):
            batch = self.buffer.sample(self.cfg.batch_size, self.rng)
            out = self.agent.update({k: self.agent._tensor(v) for k, v in batch.items()})
            for k, v in out.items():
                acc.setdefault(k, []).append(v)
        return {k: float(torch.stack(v).mean()) for k, v in acc.items()}


def _episode_seed(seed: int, epoch: int) -> int:
    return (seed * 1_000_003 + epoch) % 2**31


def _rng_state_to(state: dict) -> dict:
    """numpy's PCG64 state as plain ints and strings (it is already; big ints become strings for safe loading)."""
    return {"bit_generator": state["bit_generator"], "state": str(state["state"]["state"]), "inc": str(state["state"]["inc"]),
            "has_uint32": state["has_uint32"], "uinteger": state["uinteger"]}


def _rng_state_from(saved: dict) -> dict:
    return {"bit_generator": saved["bit_generator"], "state": {"state": int(saved["state"]), "inc": int(saved["inc"])},
            "has_uint32": saved["has_uint32"], "uinteger": saved["uinteger"]}


def _progress(cfg: Config, total: int, initial: int):
    if not cfg.progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True, desc=f"{cfg.algo}/{cfg.env}")
