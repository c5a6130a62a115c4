"""The skill-discovery run: collect skill episodes in a vectorised environment, update, evaluate, checkpoint,
on the epoch loop and run folder every run shares (`gisd.runs`).

An epoch is `num_envs` episodes collected side by side with one batched policy call per step (METRA: 8
trajectories of 200 steps), then `grad_steps` updates once `learning_starts` transitions are stored.
The run folder holds config.json, metrics.csv, TensorBoard events (tb/), checkpoints (ckpt_<epoch>.pt,
rotated) and the latest skill plot (skills.png). Everything a resumed run needs is in the checkpoint —
networks, optimisers, λ, α, the RNG states, the counters and the replay buffer — so that `--resume`
continues a CPU run with a fixed seed exactly as if it had never stopped. The replay buffer is saved
because without it a resumed agent would train on a fresh, small buffer and take a different path; it
makes a checkpoint as large as the filled part of the buffer.

Crash safety (`gisd.runs.loop`). Each epoch appends its metrics row, then (every `checkpoint_every` epochs)
writes a checkpoint atomically. After a kill at any point, `--resume` restores the newest usable checkpoint (an
unreadable one is reported and the previous one used), drops the metrics rows written after it, and
purges TensorBoard events past it, so no row is lost or doubled. The environments' randomness needs no
saving: every epoch resets the training environments with a seed derived from (seed, epoch), and every
evaluation resets its environments with a fixed seed.

Numerical guards. A NaN or infinite observation, action, loss, reward or weight stops the run with a
`NonFiniteError` naming the quantity and the env step, before the epoch's checkpoint is written, so the
last checkpoint on disk is always a finite one.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from gisd.agents.methods import build_agent
from gisd.agents.skill_discovery import NonFiniteError, check_finite
from gisd.envs import declared, spec_of
from gisd.envs.vector import make_vector
from gisd.errors import UserError
from gisd.runs import folder
from gisd.runs.checkpoint import owned, writing
from gisd.runs.device import resolve_device
from gisd.runs.lock import hold
from gisd.runs.loop import STOP_EXIT_CODES, EpochLoop
from gisd.runs.metrics import MetricsLog
from gisd.training.buffer import EpisodeReplayBuffer
from gisd.training.config import Config
from gisd.training.coverage import coverage, dead_ends_reached, evaluation_skill_seed, region_coverage
from gisd.training.skill_plot import plot_skills

__all__ = ["METRIC_FIELDS", "RESUMABLE_CHANGES", "STOP_EXIT_CODES", "MetricsLog", "Trainer", "compile_networks"]

METRIC_FIELDS = [
    "epoch",
    "env_steps",
    "coverage",
    "coverage_frac",
    "dead_ends",
    "sps",
    "wall_time",
    "loss/phi",
    "loss/dual",
    "loss/critic",
    "loss/actor",
    "loss/alpha",
    "reward",
    "dual_lam",
    "alpha",
    "phi_step",
    "entropy",
]


# fields a resumed run may change: train longer, on another device, in another precision or with other
# threads, with or without a progress bar
RESUMABLE_CHANGES = ("steps", "device", "precision", "threads", "progress", "compile")


class Trainer(EpochLoop):
    """The skill-discovery run: `gisd.runs.loop.EpochLoop` with skill episodes, METRA/GISD updates and
    coverage evaluations.

    :param resume: continue the run in `out` from its newest usable checkpoint (a folder that holds no
        run yet, as after a kill before its config was written, starts one).
    :param own_stream: the agent samples its noise from a generator of its own (`torch_generator`), which
        continues torch's global stream from after the networks are built: what the run draws is what it
        would draw alone, while other runs in the process draw from theirs (`gisd.training.seed_batch`).
    """

    resumable_changes = RESUMABLE_CHANGES

    def __init__(self, cfg: Config, out: Path, resume: bool = False, own_stream: bool = False):
        cfg.validate()
        self.own_stream = own_stream
        check_seed(cfg.seed)
        self.cfg, self.out = cfg, Path(out)
        self.device = resolve_device(cfg.device)
        if resume and self.out.exists() and not self.out.is_dir():
            raise UserError(f"--resume: {self.out} is not a folder")
        if not resume:
            folder.check_writable(self.out)
        self._lock = hold(self.out, "run")  # before the folder is read for resuming or written
        try:
            self._build(resume)
        except BaseException:
            self._lock.release(abandon=True)
            raise

    def _build(self, resume: bool) -> None:
        cfg = self.cfg
        self.resume = resume and folder.check_resumable(self.out, cfg, RESUMABLE_CHANGES)
        if not self.resume:
            folder.check_creatable(self.out)
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.env = make_vector(cfg.env, cfg.num_envs, seed=cfg.seed, threads=self._simulator_threads())
        self.symmetry = self.env.symmetry
        obs_shape = self.env.single_observation_space.shape
        action_dim = int(np.prod(self.env.single_action_space.shape))
        self.T = self.env.max_episode_steps
        self.agent = build_agent(cfg, obs_shape, action_dim, self.symmetry, self.device)
        # the agent's sampling noise: torch's global stream, or (seed-batched runs) a generator of its own that
        # continues it from here, so that the run draws what it would draw alone
        self.torch_generator = continued_generator(self.device) if self.own_stream else None
        self.agent.generators = None if self.torch_generator is None else [self.torch_generator]
        if cfg.compile and not self.own_stream:  # a seed batch compiles its batched agent instead
            compile_networks(self.agent)
        spec = spec_of(cfg.env)
        pixels = spec.observation == "pixels"
        self.buffer = EpisodeReplayBuffer(
            cfg.buffer_size,
            self.T,
            obs_shape,
            action_dim,
            self.agent.skill_dim,
            obs_dtype=np.uint8 if pixels else np.float32,
            frame_stack=spec.frame_stack,
            terminal_last_step=cfg.terminal_last_step,
        )
        self.coverage_region = declared(cfg.env, "coverage_region")
        self.walls = declared(cfg.env, "walls")
        self.dead_ends = declared(cfg.env, "dead_ends")
        self.metrics = MetricsLog(self.out / "metrics.csv", METRIC_FIELDS)
        self.start_counters()
        self.eval_env = None
        if self.resume:
            self.restore()
        else:
            folder.create(self.out, cfg, threads=cfg.threads)

    # ---------------------------------------------------------------- checkpoints
    def learner_state(self) -> dict:
        state = {"agent": self.agent.training_state(), "buffer": self.buffer.state_dict()}
        if self.torch_generator is not None and not self._own_cpu_stream():
            state["torch_generator"] = self.torch_generator.get_state()
        return state

    def load_learner_state(self, state: dict) -> None:
        self.agent.load_training_state(owned(state["agent"]))
        self.buffer.load_state_dict(state["buffer"])
        if self.torch_generator is not None and not self._own_cpu_stream() and "torch_generator" in state:
            self.torch_generator.set_state(state["torch_generator"])

    def check_weights(self) -> None:
        """NonFiniteError for a NaN or infinite weight: never logged as an epoch, never checkpointed."""
        check_finite_weights(self.agent, self.env_steps)

    @property
    def config_threads(self) -> int:
        return self.cfg.threads

    def _own_cpu_stream(self) -> bool:
        return self.torch_generator is not None and self.torch_generator.device.type == "cpu"

    def torch_rng_state(self) -> torch.Tensor:
        """The state of the CPU stream the agent samples from: its own generator, or torch's global one (so a
        seed of a batched run resumes alone, and a single run in a batch, on the same stream)."""
        return self.torch_generator.get_state() if self._own_cpu_stream() else torch.get_rng_state()

    def set_torch_rng_state(self, state: torch.Tensor) -> None:
        if self._own_cpu_stream():
            self.torch_generator.set_state(state)
        else:
            torch.set_rng_state(state)

    def close(self) -> None:
        self.env.close()
        if self.eval_env is not None:
            self.eval_env.close()
        self._lock.release()

    # ---------------------------------------------------------------- collection and evaluation
    @contextmanager
    def inference_threads(self):
        """One torch thread while acting on a CPU: a small-batch forward gains nothing from more, and extra
        threads contend with the simulator's (measured: 0.9 ms per batched call with one, 17 ms with two)."""
        if self.device.type != "cpu":
            yield
            return
        before = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            yield
        finally:
            torch.set_num_threads(before)

    def _simulator_threads(self) -> int | None:
        """The run's thread budget for a batch that steps in threads (the Ant's); None: its default."""
        return (self.cfg.threads or None) if spec_of(self.cfg.env).vector_threads else None

    @property
    def episode_seed(self) -> int:
        """The start states of this epoch's collection."""
        return _episode_seed(self.cfg.seed, self.epoch)

    def collect_epoch(self) -> None:
        n = self.cfg.num_envs
        z = self.agent.sample_skills(n, self.rng)
        obs, _ = self.env.reset(seed=self.episode_seed)
        check_finite_array("observation", obs, self.env_steps)
        traj = np.empty((n, self.T + 1, *obs.shape[1:]), dtype=self.buffer.obs_dtype)
        actions = np.empty((n, self.T, self.env.single_action_space.shape[0]), dtype=np.float32)
        traj[:, 0] = obs
        with self.inference_threads():
            for t in range(self.T):
                a = self.agent.act(obs, z)
                check_finite_array("action", a, self.env_steps + n * t)
                obs, _ = self.env.step(a)
                check_finite_array("observation", obs, self.env_steps + n * (t + 1))
                traj[:, t + 1] = obs
                actions[:, t] = a
        self.buffer.add_episodes(traj, actions, z)
        self.env_steps += n * self.T

    def evaluation_skills(self, epoch: int | None = None) -> np.ndarray:
        """Skills from the prior: fresh at every evaluation (METRA's protocol), or the same set every time
        (`eval_skill_draw=fixed`). Drawn from their own stream of (seed, epoch) (default: the epoch reached),
        so evaluating never changes the training run and a resumed run draws the same skills."""
        epoch = self.epoch if epoch is None else epoch
        seed = evaluation_skill_seed(self.cfg.seed, epoch, self.cfg.eval_skill_draw)
        return self.agent.sample_skills(self.cfg.eval_skills, np.random.default_rng(seed))

    def rollout(self, z: np.ndarray, deterministic: bool = True, seed: int = 0):
        if self.eval_env is None or self.eval_env.num_envs != len(z):
            self.eval_env = make_vector(self.cfg.env, len(z), seed=seed, threads=self._simulator_threads())
        obs, info = self.eval_env.reset(seed=seed)
        xy = [info["xy"]]
        with self.inference_threads():
            for t in range(self.T):
                check_finite_array("evaluation observation", obs, self.env_steps, detail=f"evaluation step {t}")
                obs, info = self.eval_env.step(self.agent.act(obs, z, deterministic=deterministic))
                xy.append(info["xy"])
        return np.stack(xy, axis=1)  # (skills, T+1, 2)

    @property
    def evaluation_seed(self) -> int:
        """The start states of every evaluation (the same each time, so that curves compare skills, not starts)."""
        return 20_000 + self.cfg.seed

    def evaluate(self) -> dict:
        z = self.evaluation_skills()
        return self.evaluation_metrics(z, self.rollout(z, seed=self.evaluation_seed))

    def evaluation_metrics(self, z: np.ndarray, xy: np.ndarray) -> dict:
        """Coverage (and dead ends reached) of the skills z's trajectories xy (skills, T + 1, 2), and their plot."""
        region = self.coverage_region
        out = {
            "coverage": coverage(xy),
            "coverage_frac": region_coverage(xy, region) if region is not None else None,
            "dead_ends": dead_ends_reached(xy, self.dead_ends) if self.dead_ends is not None else None,
        }
        with writing(self.out / "skills.png"):
            plot_skills(
                xy,
                z,
                self.out / "skills.png",
                title=f"{self.cfg.algo} on {self.cfg.env}, {self.env_steps:,} env steps",
                region=region,
                walls=self.walls,
            )
        return out

    # ---------------------------------------------------------------- the loop
    @property
    def steps_per_epoch(self) -> int:
        return self.cfg.num_envs * self.T

    def begin(self, writer) -> None:
        self.evaluate_at_start(writer)

    def check_row(self, row: dict) -> None:
        check_finite({k: v for k, v in row.items() if isinstance(v, float)}, self.env_steps)

    def progress_label(self) -> str:
        return f"{self.cfg.algo}/{self.cfg.env}"

    def progress_postfix(self, row: dict, last: dict) -> dict:
        return {"sps": row["sps"], "coverage": row.get("coverage", last.get("coverage"))}

    def evaluate_at_start(self, writer) -> None:
        """The epoch-0 row: coverage of the untrained skills (deterministic acting and its own skill stream,
        so the training run is the same with or without it). Written once: a resume before the first
        checkpoint finds it there."""
        if self.epoch or not self.cfg.eval_at_start:
            return
        if self.metrics.path.exists() and any(r["epoch"] == 0 for r in self.metrics.read()):
            return
        self.log_row(writer, {"epoch": 0, "env_steps": 0, **self.evaluate()})

    def update_epoch(self) -> dict:
        if len(self.buffer) < self.cfg.learning_starts:
            return {}
        acc: dict[str, list] = {}
        for _ in range(self.cfg.grad_steps):
            batch = self.buffer.sample(self.cfg.batch_size, self.rng)
            out = self.agent.update({k: self.agent._tensor(v) for k, v in batch.items()})
            for k, v in out.items():
                acc.setdefault(k, []).append(v)
        return self.epoch_stats({k: torch.stack(v) for k, v in acc.items()})

    def epoch_stats(self, series: dict[str, torch.Tensor]) -> dict:
        """The epoch's mean of each logged scalar over its updates (`series`: one value per update); NonFiniteError
        naming the first update that went wrong and what it broke (found only now: no device sync per update)."""
        stats = {k: float(v.mean()) for k, v in series.items()}
        bad = [k for k, v in stats.items() if not math.isfinite(v)]
        if bad:
            first = min(int((~torch.isfinite(series[k])).nonzero()[0]) for k in bad)
            names = [k for k in bad if not math.isfinite(float(series[k][first]))]
            raise NonFiniteError(
                f"non-finite {', '.join(names)} at env step {self.env_steps} "
                f"(update {first + 1} of {self.cfg.grad_steps} in epoch {self.epoch + 1})"
            )
        return stats


def compile_networks(agent) -> None:
    """torch.compile each network of the agent in place (its state dict keeps its names)."""
    for net in (agent.phi, agent.actor, agent.critic, agent.target):
        net.compile()


def continued_generator(device: torch.device) -> torch.Generator:
    """A generator on `device` whose draws continue torch's global stream there from its present state."""
    g = torch.Generator(device=device)
    g.set_state(torch.get_rng_state() if device.type == "cpu" else torch.cuda.get_rng_state(device))
    return g


def check_finite_array(name: str, x: np.ndarray, step: int, detail: str = "") -> None:
    """NonFiniteError naming `name`, the env step and the first environment with a NaN or infinite entry."""
    if x.dtype == np.uint8 or np.isfinite(x).all():
        return
    env = int(np.flatnonzero(~np.isfinite(x.reshape(len(x), -1)).all(axis=1))[0])
    where = f"environment {env}" + (f", {detail}" if detail else "")
    raise NonFiniteError(f"non-finite {name} at env step {step} ({where})")


def check_finite_weights(agent: torch.nn.Module, step: int) -> None:
    """NonFiniteError naming the first parameter or buffer of `agent` that holds a NaN or infinite entry."""
    tensors = [(n, t) for n, t in agent.state_dict().items() if t.is_floating_point()]
    if all(bool(torch.isfinite(t).all()) for _, t in tensors):
        return
    name = next(n for n, t in tensors if not bool(torch.isfinite(t).all()))
    raise NonFiniteError(f"non-finite weights ({name}) after the updates at env step {step}")


def check_seed(seed: int) -> None:
    if not 0 <= seed < 2**32:
        raise UserError(f"seed must be in [0, 2**32), got {seed}")


def _episode_seed(seed: int, epoch: int) -> int:
    return (seed * 1_000_003 + epoch) % 2**31
