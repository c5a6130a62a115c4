"""S seeds of one configuration trained in one process, their updates batched into one step.

    batch = SeedBatch(cfg, seeds=[0, 1, 2, 3], root=Path("runs/maze-metra-seeds"))
    batch.train()                     # runs/maze-metra-seeds/seed0, …/seed3: four ordinary run folders

Each seed is an ordinary run (`Trainer`): its own folder and lock, config, replay buffer, numpy stream,
metrics, evaluations and checkpoints, which `gisd eval`, `report`, `downstream` and `--resume` read as any
run's. What is shared is the work: one agent of S seeds (`gisd.agents.seeds`) acts for all of them in one
batch of S × num_envs environments (block k reset as seed k's own batch would be), takes each seed's batch
from its own buffer and updates all of them at once, and evaluates all of them in one batch of S × eval_skills;
after the epoch each run's own agent takes its seed's state back. Each run samples its noise from a generator of its own that continues the
stream the run would use alone (`Trainer(own_stream=True)`), so on a CPU every seed's metrics are bit for
bit those of the same seed trained alone.

A seed whose losses or weights turn non-finite stops alone: its last good checkpoint is kept, and the others
go on (its members still compute, unused, so that the batch keeps its shape).

`root/seeds.json` records the seed set; a resume with another set is refused. A sweep passes its own
folders (`folders`, one per seed) and keeps no record: it resumes whatever its runs have reached.
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import torch

from gisd.agents.seeds import seed_state, stack_agents
from gisd.agents.skill_discovery import NonFiniteError
from gisd.envs.vector import GymLoopVectorEnv, make_vector
from gisd.errors import UserError
from gisd.runs.checkpoint import checkpoint_paths
from gisd.runs.loop import stop_signals
from gisd.runs.metrics import event_writer
from gisd.training.buffer import check_memory
from gisd.training.config import Config
from gisd.training.trainer import Trainer, check_finite_array, check_seed, compile_networks

SEEDS_FILE = "seeds.json"


def seed_folder(root: Path, seed: int) -> Path:
    return Path(root) / f"seed{seed}"


def check_seed_set(seeds: list[int]) -> None:
    if not seeds:
        raise UserError("--seeds needs at least one seed")
    for s in seeds:
        check_seed(s)
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise UserError(f"--seeds lists {', '.join(map(str, repeated))} more than once: each seed is one run")


class SeedBatch:
    """:ivar runs: one `Trainer` per seed. :ivar failed: seed -> why it stopped (non-finite values)."""

    def __init__(
        self,
        cfg: Config,
        seeds: list[int],
        root: Path | None = None,
        resume: bool = False,
        folders: list[Path] | None = None,
    ):
        check_seed_set(list(seeds))
        cfg.validate()
        if (root is None) == (folders is None):
            raise ValueError("SeedBatch takes a root folder or the seeds' folders")
        self.cfg, self.seeds = cfg, list(seeds)
        self.root = None if root is None else Path(root)
        self.folders = (
            [seed_folder(self.root, s) for s in self.seeds] if folders is None else [Path(f) for f in folders]
        )
        if self.root is not None:
            self._check_seed_record(resume)
        self.runs: list[Trainer] = []
        self.failed: dict[int, str] = {}
        self.stopped_by: str | None = None
        try:
            for s, folder in zip(self.seeds, self.folders):
                self.runs.append(Trainer(cfg.override(seed=s), folder, resume=resume, own_stream=True))
                if len(self.runs) == 1:  # the memory of S buffers, before the others are built
                    check_memory(
                        len(self.seeds) * self.runs[0].buffer.nbytes,
                        f"{len(self.seeds)} replay buffers of {cfg.buffer_size:,} transitions (one per seed)",
                    )
            epochs = {r.epoch for r in self.runs}
            if len(epochs) > 1:
                at = ", ".join(f"seed {r.cfg.seed}: epoch {r.epoch}" for r in self.runs)
                raise UserError(
                    f"--resume: the seeds stand at different epochs ({at}); resume them one by one with "
                    f"gisd train --resume --out {self.folders[0]} (and so on)"
                )
            self.agent = stack_agents([r.agent for r in self.runs])
            self.agent.generators = [r.torch_generator for r in self.runs]
            if cfg.compile:
                compile_networks(self.agent)
            first = self.runs[0]
            self.env = make_vector(
                cfg.env, len(self.seeds) * cfg.num_envs, seed=self.seeds[0], threads=first._simulator_threads()
            )
            self.eval_env = None
            # One batch of S × eval_skills environments pays where the batch is stepped natively (the arena,
            # the maze, the Ant's threads); a loop over Gymnasium environments (dm_control's Quadruped) would
            # only multiply its simulators, hundreds of them, so there each seed evaluates alone.
            self.batched_evaluation = not isinstance(self.env, GymLoopVectorEnv)
            if self.root is not None:
                self._write_seed_record()
        except BaseException:
            self.close()
            raise

    # ---------------------------------------------------------------- the seed set
    def _check_seed_record(self, resume: bool) -> None:
        path = self.root / SEEDS_FILE
        if not path.exists():
            return
        try:
            recorded = json.loads(path.read_text())["seeds"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UserError(f"{path} is not a seed record ({exc})") from None
        if resume and sorted(recorded) != sorted(self.seeds):
            raise UserError(
                f"--resume: {self.root} holds the seeds {recorded}; --seeds gave {self.seeds} "
                f"(resume the same set, or train the other seeds into another --out)"
            )

    def _write_seed_record(self) -> None:
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            (self.root / SEEDS_FILE).write_text(json.dumps({"seeds": self.seeds}) + "\n")
        except OSError as exc:
            raise UserError(f"cannot write to {self.root}: {exc.strerror or exc}") from None

    # ---------------------------------------------------------------- the loop
    def active(self) -> list[tuple[int, Trainer]]:
        return [(i, r) for i, r in enumerate(self.runs) if r.cfg.seed not in self.failed]

    def train(self) -> dict[int, dict]:
        """Epochs until `steps` or a stop signal (`stopped_by`); the last metrics row of each seed."""
        last: dict[int, dict] = {r.cfg.seed: {} for r in self.runs}
        total = self.runs[0].total_epochs
        with ExitStack() as stack:
            writers = [stack.enter_context(event_writer(r.out, r.env_steps if r.resume else None)) for r in self.runs]
            sig = stack.enter_context(stop_signals())
            for r, w in zip(self.runs, writers):
                r.evaluate_at_start(w)
                if self.batched_evaluation and r.eval_env is not None:  # the batch evaluates for it from now on
                    r.eval_env.close()
                    r.eval_env = None
            while self.runs[0].epoch < total and self.active():
                t0 = time.perf_counter()
                self.collect_epoch()
                stats = self.update_epoch()
                evaluations = self.evaluate_due()
                for i, r in self.active():
                    if stats[i] is None:
                        continue
                    r.agent.load_training_state(seed_state(self.agent, r.agent, i))
                    try:
                        last[r.cfg.seed], stop = r.close_epoch(
                            stats[i], t0, writers[i], sig, evaluate=evaluations.get(i)
                        )
                    except NonFiniteError as exc:
                        self._fail(r, exc)
                        continue
                    if stop:
                        self.stopped_by = r.stopped_by
                if self.stopped_by:
                    break
        return last

    def collect_epoch(self) -> None:
        """One episode in each of every seed's num_envs environments, all S × num_envs in one batch, acted on by
        the batched agent (each seed's skills from its own stream, its noise from its own generator)."""
        cfg, first = self.cfg, self.runs[0]
        S, N, T = len(self.runs), cfg.num_envs, first.T
        z = np.stack([r.agent.sample_skills(N, r.rng) for r in self.runs])
        obs, _ = self.env.reset(seed=[r.episode_seed for r in self.runs])
        obs = obs.reshape(S, N, *obs.shape[1:])
        traj = np.empty((S, N, T + 1, *obs.shape[2:]), dtype=first.buffer.obs_dtype)
        actions = np.empty((S, N, T, self.env.single_action_space.shape[0]), dtype=np.float32)
        traj[:, :, 0] = obs
        with first.inference_threads():
            for t in range(T):
                a = self.agent.act(obs, z)
                for i, r in self.active():
                    self._check(r, "action", a[i], r.env_steps + N * t)
                obs, _ = self.env.step(np.nan_to_num(a).reshape(S * N, -1))
                obs = obs.reshape(S, N, *obs.shape[1:])
                for i, r in self.active():
                    self._check(r, "observation", obs[i], r.env_steps + N * (t + 1))
                traj[:, :, t + 1] = obs
                actions[:, :, t] = a
        for i, r in self.active():
            r.buffer.add_episodes(traj[i], actions[i], z[i])
            r.env_steps += N * T

    def evaluate_due(self) -> dict:
        """Where this epoch evaluates: every seed's skills rolled out in one batch of S × eval_skills; per seed
        index the call that turns its trajectories into its metrics and plot (`Trainer.evaluation_metrics`)."""
        due = [(i, r) for i, r in self.active() if r.evaluation_due()]
        if not due or not self.batched_evaluation:
            return {}  # each run evaluates alone (Trainer.evaluate), with its own eval_skills environments
        cfg, first = self.cfg, self.runs[0]
        S, K, T = len(self.runs), cfg.eval_skills, first.T
        z = np.stack([r.evaluation_skills(epoch=r.epoch + 1) for r in self.runs])  # the epoch that is ending
        if self.eval_env is None:
            self.eval_env = make_vector(cfg.env, S * K, seed=0, threads=first._simulator_threads())
        obs, info = self.eval_env.reset(seed=[r.evaluation_seed for r in self.runs])
        xy = [info["xy"]]
        with first.inference_threads():
            for _ in range(T):
                a = self.agent.act(obs.reshape(S, K, *obs.shape[1:]), z, deterministic=True)
                obs, info = self.eval_env.step(np.nan_to_num(a).reshape(S * K, -1))
                xy.append(info["xy"])
        xy = np.stack(xy, axis=1).reshape(S, K, T + 1, 2)
        return {i: (lambda r=r, i=i: r.evaluation_metrics(z[i], xy[i])) for i, r in due}

    def _check(self, run: Trainer, name: str, x: np.ndarray, step: int) -> None:
        try:
            check_finite_array(name, x, step)
        except NonFiniteError as exc:
            self._fail(run, exc)

    def update_epoch(self) -> list[dict | None]:
        """Every seed's epoch of updates in one batched step each; per seed its stats (None where it failed now)."""
        cfg, first = self.cfg, self.runs[0]
        if len(first.buffer) < cfg.learning_starts:
            return [{} for _ in self.runs]
        acc: dict[str, list] = {}
        for _ in range(cfg.grad_steps):
            samples = [r.buffer.sample(cfg.batch_size, r.rng) for r in self.runs]
            batch = {k: torch.stack([first.agent._tensor(b[k]) for b in samples]) for k in samples[0]}
            for k, v in self.agent.update(batch).items():
                acc.setdefault(k, []).append(v)
        series = {k: torch.stack(v) for k, v in acc.items()}  # (updates, S)
        out: list[dict | None] = []
        for i, r in enumerate(self.runs):
            if r.cfg.seed in self.failed:
                out.append(None)
                continue
            try:  # the seed's column, contiguous, so that its mean is reduced as a single run's
                out.append(r.epoch_stats({k: v[:, i].contiguous() for k, v in series.items()}))
            except NonFiniteError as exc:
                self._fail(r, exc)
                out.append(None)
        return out

    def _fail(self, run: Trainer, exc: Exception) -> None:
        paths = checkpoint_paths(run.out)
        kept = f"its last good checkpoint, {paths[0]}, is kept" if paths else "no checkpoint had been written yet"
        self.failed[run.cfg.seed] = str(exc)
        print(
            f"gisd train: seed {run.cfg.seed} stopped: {exc}; {kept}; the other seeds go on",
            file=sys.stderr,
            flush=True,
        )

    def close(self) -> None:
        for env in (getattr(self, "env", None), getattr(self, "eval_env", None)):
            if env is not None:
                env.close()
        for r in self.runs:
            r.close()
