"""The training loop: collect skill episodes in a vectorised environment, update, evaluate, checkpoint.

An epoch is `num_envs` episodes collected side by side with one batched policy call per step (METRA: 8
trajectories of 200 steps), then `grad_steps` updates once `learning_starts` transitions are stored.
The run folder holds config.json, metrics.csv, TensorBoard events (tb/), checkpoints (ckpt_<epoch>.pt,
rotated) and the latest skill plot (skills.png). Everything a resumed run needs is in the checkpoint —
networks, optimisers, λ, α, the RNG states, the counters and the replay buffer — so that `--resume`
continues a CPU run with a fixed seed exactly as if it had never stopped. The replay buffer is saved
because without it a resumed agent would train on a fresh, small buffer and take a different path; it
makes a checkpoint as large as the filled part of the buffer.

Crash safety. Each epoch appends its metrics row, then (every `checkpoint_every` epochs) writes a
checkpoint atomically. After a kill at any point, `--resume` restores the newest usable checkpoint (an
unreadable one is reported and the previous one used), drops the metrics rows written after it, and
purges TensorBoard events past it, so no row is lost or doubled. The environments' randomness needs no
saving: every epoch resets the training environments with a seed derived from (seed, epoch), and every
evaluation resets its environments with a fixed seed.

Numerical guards. A NaN or infinite observation, action, loss, reward or weight stops the run with a
`NonFiniteError` naming the quantity and the env step, before the epoch's checkpoint is written, so the
last checkpoint on disk is always a finite one.
"""

from __future__ import annotations

import csv
import io
import math
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager, suppress
from pathlib import Path

import numpy as np
import torch

from gisd.agents.methods import build_agent
from gisd.agents.skill_discovery import NonFiniteError, check_finite
from gisd.envs import ENVS, declared, env_id
from gisd.envs.vector import make_vector
from gisd.errors import UserError
from gisd.evaluation.coverage import coverage, dead_ends_reached, evaluation_skill_seed, region_coverage
from gisd.runs.lock import hold
from gisd.training import checkpoint as ckpt
from gisd.training import provenance
from gisd.training.buffer import EpisodeReplayBuffer
from gisd.training.config import Config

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
# what a stop signal makes the run exit with (the shell's 128 + signal number)
STOP_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except (RuntimeError, ValueError, TypeError):
        dev = None
    if dev is None or dev.type not in ("cpu", "cuda"):  # e.g. "meta" holds no data, a run cannot train on it
        raise UserError(f"unknown device {name!r}; use auto, cpu, cuda or cuda:N")
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UserError(f"device {name!r} asked for, but CUDA is not available on this machine")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise UserError(f"device {name!r} asked for, but this machine has {torch.cuda.device_count()} CUDA device(s)")
    return dev


class MetricsLog:
    """metrics.csv, one row per epoch; on resume, rows past the checkpoint are dropped (no duplicates)."""

    fields = METRIC_FIELDS

    def __init__(self, path: Path):
        self.path = path

    def truncate_after(self, epoch: int) -> None:
        """Keep the rows of epochs 1..`epoch` (rewritten atomically, so a kill here loses nothing)."""
        if not self.path.exists():
            return
        keep = [r for r in self.read() if r["epoch"] <= epoch]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(keep)
        with writing(self.path):
            ckpt.atomic_write_text(self.path, buf.getvalue())

    def read(self) -> list[dict]:
        """The rows, epoch as an int; a last row cut short by a kill or a full disk is left out."""
        try:
            with open(self.path, newline="") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"cannot read {self.path}: {getattr(exc, 'strerror', None) or exc}") from None
        lines = text.splitlines(keepends=True)
        if lines and not text.endswith("\n"):
            lines = lines[:-1]
        rows = []
        for n, r in enumerate(csv.DictReader(lines), start=2):
            try:
                r["epoch"] = int(r["epoch"])
            except (KeyError, TypeError, ValueError):
                raise UserError(f"{self.path}, line {n}: not a metrics row (no epoch number)") from None
            rows.append(r)
        return rows

    def append(self, row: dict) -> None:
        new = not self.path.exists() or self.path.stat().st_size == 0
        with writing(self.path), open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: ("" if row.get(k) is None else row[k]) for k in self.fields})
            f.flush()
            os.fsync(f.fileno())  # on disk before the checkpoint that counts it


@contextmanager
def event_writer(out: Path, resumed_at: int | None):
    """TensorBoard's writer for the run folder `out`. A run resumed from the checkpoint at env step
    `resumed_at` drops the events logged after it (the epochs it is about to redo). Closed on the way out;
    on an error, a failing close does not hide the error."""
    from torch.utils.tensorboard import SummaryWriter

    with writing(out / "tb"):
        writer = SummaryWriter(str(out / "tb"), purge_step=None if resumed_at is None else resumed_at + 1)
    try:
        yield writer
    except BaseException:
        with suppress(OSError):
            writer.close()
        raise
    with writing(out / "tb"):
        writer.close()


def log_row(run, writer, row: dict) -> None:
    """A metrics row on disk, and its numbers in TensorBoard at the row's env step."""
    run.metrics.append(row)
    with writing(run.out / "tb"):
        for k, v in row.items():
            if isinstance(v, (int, float)) and k not in ("epoch", "env_steps"):
                writer.add_scalar(k, v, row["env_steps"])


def end_epoch(run, writer, row: dict, sig: dict, *, total_epochs: int, checkpoint_every: int) -> bool:
    """What a run (the skill trainer, a downstream run) does after each epoch: the metrics row on disk, its
    scalars in TensorBoard, and a checkpoint when one is due (every `checkpoint_every` epochs, after the last,
    or on a stop signal, which sets `run.stopped_by`). True when the run is to stop."""
    log_row(run, writer, row)
    if run.epoch % checkpoint_every == 0 or run.epoch == total_epochs or sig["stop"]:
        with writing(run.out / "tb"):
            writer.flush()  # the events up to the checkpoint survive a kill
        run.save_checkpoint()
    if sig["stop"]:
        run.stopped_by = sig["stop"]
        return True
    return False


def restore_newest(out: Path, apply) -> Path | None:
    """Continue from the newest checkpoint in `out` that loads and that `apply(state, path)` accepts (it
    raises UserError for one that does not fit), reporting each newer one refused; the checkpoint used, or
    None when there is none yet (a run stopped before its first one starts again from epoch 0)."""
    ckpt.remove_stale_temporaries(out)
    refused = []
    for path in ckpt.checkpoint_paths(out):
        try:
            apply(ckpt.load_checkpoint(path), path)
        except UserError as exc:
            refused.append(str(exc))
            continue
        for reason in refused:
            print(f"warning: {reason}; falling back to the previous checkpoint", file=sys.stderr, flush=True)
        return path
    if refused:
        raise UserError(f"--resume: no usable checkpoint in {out}: " + "; ".join(refused))
    return None


@contextmanager
def writing(path: Path):
    """Report a failed write (a full disk, an unwritable folder) as a one-line UserError naming the file."""
    try:
        yield
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}") from None


@contextmanager
def stop_signals():
    """Turn the first SIGINT/SIGTERM into a flag, so the loop checkpoints and exits at the end of the epoch;
    a second one stops at once (KeyboardInterrupt), leaving the last checkpoint as it is."""
    state = {"stop": None}
    if threading.current_thread() is not threading.main_thread():  # only the main thread may take signals
        yield state
        return

    def handler(signum, frame):
        if state["stop"] is not None:
            raise KeyboardInterrupt
        state["stop"] = signal.Signals(signum).name

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield state
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class Trainer:
    """:param resume: continue the run in `out` from its newest usable checkpoint (a folder that holds no
        run yet, as after a kill before its config was written, starts one).
    :param own_stream: the agent samples its noise from a generator of its own (`torch_generator`), which
        continues torch's global stream from after the networks are built: what the run draws is what it
        would draw alone, while other runs in the process draw from theirs (`gisd.training.seed_batch`).
    :ivar resumed_from: the checkpoint the run continued from (None for a fresh start).
    :ivar stopped_by: the signal that stopped `train` early ("SIGINT", "SIGTERM"), else None.
    """

    def __init__(self, cfg: Config, out: Path, resume: bool = False, own_stream: bool = False):
        cfg.validate()
        self.own_stream = own_stream
        check_seed(cfg.seed)
        self.cfg, self.out = cfg, Path(out)
        self.device = resolve_device(cfg.device)
        if resume and self.out.exists() and not self.out.is_dir():
            raise UserError(f"--resume: {self.out} is not a folder")
        if not resume:
            self._check_writable()
        self._lock = hold(self.out, "run")  # before the folder is read for resuming or written
        try:
            self._build(resume)
        except BaseException:
            self._lock.release(abandon=True)
            raise

    def _build(self, resume: bool) -> None:
        cfg = self.cfg
        self.resume = resume and self._check_resumable()
        if not self.resume:
            self._check_creatable()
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
        pixels = len(obs_shape) == 3
        self.buffer = EpisodeReplayBuffer(
            cfg.buffer_size,
            self.T,
            obs_shape,
            action_dim,
            self.agent.skill_dim,
            obs_dtype=np.uint8 if pixels else np.float32,
            frame_stack=3 if pixels else 1,
            terminal_last_step=cfg.terminal_last_step,
        )
        self.coverage_region = declared(cfg.env, "coverage_region")
        self.walls = declared(cfg.env, "walls")
        self.dead_ends = declared(cfg.env, "dead_ends")
        self.metrics = MetricsLog(self.out / "metrics.csv")
        self.epoch, self.env_steps, self.wall_time = 0, 0, 0.0
        self.resumed_from: Path | None = None
        self.stopped_by: str | None = None
        self.eval_env = None
        if self.resume:
            self._restore()
        else:
            self._create_folder()

    # ---------------------------------------------------------------- run folder
    def _check_resumable(self) -> bool:
        """Whether `out` holds a run made with this config (False: none yet); UserError if it is another run."""
        cfg_path = self.out / "config.json"
        if not cfg_path.exists():
            return False
        diff = config_changes(self.cfg.to_dict(), Config.load(cfg_path).to_dict())
        if diff:
            raise UserError(f"--resume: {self.out} was made with another config ({diff})")
        return True

    def _check_creatable(self) -> None:
        """Refuse, before anything is built, a folder that holds a run already."""
        if (self.out / "config.json").exists():
            raise UserError(f"{self.out} already holds a run; pass --resume to continue it or choose another --out")

    def _check_writable(self) -> None:
        """Refuse a folder that cannot be made, before anything is written."""
        existing = next((p for p in (self.out, *self.out.absolute().parents) if p.exists()), None)
        if existing is not None and not existing.is_dir():
            raise UserError(f"cannot write to {self.out}: {existing} is not a folder")
        if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
            raise UserError(f"cannot write to {self.out}: {existing} is not writable")

    def _create_folder(self) -> None:
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self.cfg.save(self.out / "config.json")
            provenance.record(self.out, threads=self.cfg.threads)
        except OSError as exc:
            raise UserError(f"cannot write to {self.out}: {exc.strerror or exc}") from None

    def _restore(self) -> None:
        self.resumed_from = restore_newest(self.out, self._apply)
        self.metrics.truncate_after(self.epoch)
        provenance.record(self.out, resumed_at=self.env_steps, threads=self.cfg.threads)

    def _apply(self, state: dict, path: Path) -> None:
        try:
            diff = config_changes(self.cfg.to_dict(), dict(state["config"]))
            if diff:
                raise UserError(f"checkpoint {path} belongs to a run with another config ({diff})")
            self.agent.load_training_state(owned(state["agent"]))
            self.buffer.load_state_dict(state["buffer"])
            self.rng.bit_generator.state = rng_state_from(state["numpy_rng"])
            self.set_torch_rng_state(state["torch_rng"])
            cuda_rng = state.get("cuda_rng")
            if cuda_rng and torch.cuda.is_available() and len(cuda_rng) == torch.cuda.device_count():
                torch.cuda.set_rng_state_all(cuda_rng)
            if self.torch_generator is not None and not self._own_cpu_stream() and "torch_generator" in state:
                self.torch_generator.set_state(state["torch_generator"])
            self.epoch, self.env_steps, self.wall_time = (
                int(state["epoch"]),
                int(state["env_steps"]),
                float(state["wall_time"]),
            )
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError) as exc:
            raise UserError(
                f"checkpoint {path} does not fit this run ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0][:160] if str(exc) else ''})"
            ) from None

    def save_checkpoint(self) -> Path:
        """ckpt_<epoch>.pt, written atomically; refused (NonFiniteError) if any weight is not finite."""
        check_finite_weights(self.agent, self.env_steps)
        path = self.out / f"ckpt_{self.epoch}.pt"
        payload = {
            "agent": self.agent.training_state(),
            "buffer": self.buffer.state_dict(),
            "numpy_rng": rng_state_to(self.rng.bit_generator.state),
            "torch_rng": self.torch_rng_state(),
            "epoch": self.epoch,
            "env_steps": self.env_steps,
            "wall_time": self.wall_time,
            "config": self.cfg.to_dict(),
        }
        if self.device.type == "cuda":
            payload["cuda_rng"] = torch.cuda.get_rng_state_all()
        if self.torch_generator is not None and not self._own_cpu_stream():
            payload["torch_generator"] = self.torch_generator.get_state()
        with writing(path):
            ckpt.save_checkpoint(path, payload)
            ckpt.rotate(self.out, self.cfg.keep_checkpoints)
        return path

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
        return (self.cfg.threads or None) if env_id(self.cfg.env) == ENVS["ant"][0] else None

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

    def evaluation_due(self) -> bool:
        """Whether the epoch that is ending (`epoch` + 1) evaluates."""
        return (self.epoch + 1) % self.cfg.eval_every == 0 or self.epoch + 1 == self.total_epochs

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
        from gisd.evaluation.plots import plot_skills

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
    def train(self) -> dict:
        """Run epochs until `steps`, or until a stop signal (then `stopped_by` is set); returns the last row."""
        cfg = self.cfg
        total_epochs = self.total_epochs
        bar = _progress(cfg, total_epochs * cfg.num_envs * self.T, self.env_steps)
        last = {}
        try:
            with event_writer(self.out, self.env_steps if self.resume else None) as writer, stop_signals() as sig:
                self.evaluate_at_start(writer)
                while self.epoch < total_epochs:
                    t0 = time.perf_counter()
                    self.collect_epoch()
                    stats = self.update_epoch()
                    last, stop = self.close_epoch(stats, t0, writer, sig, bar, last)
                    if stop:
                        break
        finally:
            if bar is not None:
                bar.close()
        return last

    @property
    def total_epochs(self) -> int:
        return math.ceil(self.cfg.steps / (self.cfg.num_envs * self.T))

    def close_epoch(
        self, stats: dict, t0: float, writer, sig: dict, bar=None, last: dict | None = None, evaluate=None
    ) -> tuple[dict, bool]:
        """After an epoch's collection and updates (begun at perf_counter `t0`): check the weights, evaluate when
        due (by `evaluate()`, default `self.evaluate`), log the row, checkpoint when due; (the row, whether the
        run is to stop)."""
        cfg, steps_per_epoch = self.cfg, self.cfg.num_envs * self.T
        check_finite_weights(self.agent, self.env_steps)
        due = self.evaluation_due()
        self.epoch += 1
        row = {"epoch": self.epoch, "env_steps": self.env_steps, **stats}
        if due:
            row.update((evaluate or self.evaluate)())
        dt = time.perf_counter() - t0
        self.wall_time += dt
        row.update(sps=round(steps_per_epoch / dt, 1), wall_time=round(self.wall_time, 2))
        check_finite({k: v for k, v in row.items() if isinstance(v, float)}, self.env_steps)
        if bar is not None:
            bar.update(steps_per_epoch)
            bar.set_postfix(sps=row["sps"], coverage=row.get("coverage", (last or {}).get("coverage")))
        stop = end_epoch(self, writer, row, sig, total_epochs=self.total_epochs, checkpoint_every=cfg.checkpoint_every)
        return row, stop

    def evaluate_at_start(self, writer) -> None:
        """The epoch-0 row: coverage of the untrained skills (deterministic acting and its own skill stream,
        so the training run is the same with or without it). Written once: a resume before the first
        checkpoint finds it there."""
        if self.epoch or not self.cfg.eval_at_start:
            return
        if self.metrics.path.exists() and any(r["epoch"] == 0 for r in self.metrics.read()):
            return
        log_row(self, writer, {"epoch": 0, "env_steps": 0, **self.evaluate()})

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


def config_changes(mine: dict, theirs: dict) -> str:
    """The fields (other than RESUMABLE_CHANGES) where two configs differ, as text; empty when they agree."""
    diff = sorted(k for k in mine if k not in RESUMABLE_CHANGES and mine[k] != theirs.get(k))
    return ", ".join(f"{k}: {theirs.get(k)!r} there, {mine[k]!r} here" for k in diff[:4])


def owned(state):
    """A copy of a loaded state whose tensors no longer map the checkpoint file (rotation deletes it)."""
    if isinstance(state, torch.Tensor):
        return state.clone()
    if isinstance(state, dict):
        return {k: owned(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(owned(v) for v in state)
    return state


def _episode_seed(seed: int, epoch: int) -> int:
    return (seed * 1_000_003 + epoch) % 2**31


def rng_state_to(state: dict) -> dict:
    """numpy's PCG64 state as plain ints and strings (it is already; big ints become strings for safe loading)."""
    return {
        "bit_generator": state["bit_generator"],
        "state": str(state["state"]["state"]),
        "inc": str(state["state"]["inc"]),
        "has_uint32": state["has_uint32"],
        "uinteger": state["uinteger"],
    }


def rng_state_from(saved: dict) -> dict:
    return {
        "bit_generator": saved["bit_generator"],
        "state": {"state": int(saved["state"]), "inc": int(saved["inc"])},
        "has_uint32": saved["has_uint32"],
        "uinteger": saved["uinteger"],
    }


def _progress(cfg: Config, total: int, initial: int):
    if not cfg.progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True, desc=f"{cfg.algo}/{cfg.env}")
