"""The epoch loop every run shares: a group of seeds, one record each, one learner for all of them.

    with Trainer(cfg, out) as run:       # the constructor builds; entering takes each seed's folder lock
        rows = run.run()                  # and creates or restores its folder; run() trains; leaving closes

A run is S ≥ 1 seeds of one configuration; a single run is S = 1. Each seed has a `SeedRecord`: its folder
and lock, metrics, buffer, random streams, counters and checkpoints. One learner collects and updates for
all of them at once. An epoch reads, in `EpochLoop.run`: collect; update; count the epoch; evaluate if due;
log the row; checkpoint if due; stop if asked. `epoch` is always the number of epochs done.

A subclass provides `steps_per_epoch`, `collect(active)`, `update(active)` and `evaluate(due)` (over the
records that take part), and `learner_state(r)` / `load_learner_state(r, state)`, what a checkpoint carries
beyond the record's own state. A seed whose numbers turn non-finite stops alone (`stop_seed`): its last good
checkpoint is kept, and the others go on to their own `steps`.

Checkpoints are written every `checkpoint_every` epochs, after the last one, and at the end of an epoch
during which a SIGINT or SIGTERM arrived: the run then stops with `stopped_by` set, and its command exits
with STOP_EXIT_CODES. A checkpoint holds the learner's state, the numpy generator that draws the batches,
the torch stream of the noise (and CUDA's), the counters and the config; entering a resumed run continues
from the newest usable one, with the metrics rows past it dropped, so that a CPU run with a fixed seed
continues exactly as if it had not stopped.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from gisd.agents.skill_discovery import NonFiniteError
from gisd.errors import UserError
from gisd.runs import checkpoint as ckpt
from gisd.runs import folder, provenance
from gisd.runs.checkpoint import rng_state_from, rng_state_to, writing
from gisd.runs.lock import hold
from gisd.runs.metrics import MetricsLog, event_writer, log_scalars

STOP_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}
"""What a stop signal makes a run's command exit with (the shell's 128 + signal number)."""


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


class SeedRecord:
    """One seed of a run: its config, folder (`out`) and lock, metrics, buffer, random streams and counters.

    :ivar rng: the numpy generator its skills and batches are drawn from. :ivar generator: the torch generator
        its noise is drawn from (None: torch's global stream). :ivar epoch: epochs done.
    :ivar resumed: whether entering the run found a run of this config in `out` to continue.
    :ivar resumed_from: the checkpoint it continued from. :ivar stopped: why it stopped early (non-finite numbers).
    """

    def __init__(self, cfg, out: Path, fields, buffer, generator: torch.Generator | None = None):
        self.cfg, self.seed, self.out = cfg, cfg.seed, Path(out)
        self.buffer, self.generator = buffer, generator
        self.rng = np.random.default_rng(cfg.seed)
        self.metrics = MetricsLog(self.out / "metrics.csv", fields)
        self.epoch, self.env_steps, self.wall_time = 0, 0, 0.0
        self.resumed, self.resumed_from, self.stopped = False, None, None
        self.lock = self.writer = None
        self.last: dict = {}

    def _own_cpu_stream(self) -> bool:
        return self.generator is not None and self.generator.device.type == "cpu"

    def stream_state(self) -> dict:
        """The torch streams a checkpoint saves: the CPU stream of the noise (its own generator, or torch's
        global one, so that a seed of a group resumes alone and a single run in a group), and a device
        generator's state beside it."""
        state = {"torch_rng": self.generator.get_state() if self._own_cpu_stream() else torch.get_rng_state()}
        if self.generator is not None and not self._own_cpu_stream():
            state["torch_generator"] = self.generator.get_state()
        return state

    def load_stream_state(self, state: dict) -> None:
        if self._own_cpu_stream():
            self.generator.set_state(state["torch_rng"])
            return
        torch.set_rng_state(state["torch_rng"])
        if self.generator is None:
            return
        if "torch_generator" in state:
            self.generator.set_state(state["torch_generator"])
        elif len(state.get("cuda_rng") or ()) > (i := self.generator.device.index or 0):
            self.generator.set_state(state["cuda_rng"][i])  # a run that drew its noise from the device's global stream


class EpochLoop:
    """A run of seeds trained epoch by epoch, each into its record's folder; see the module docstring.

    :ivar stopped_by: the signal that stopped `run` early ("SIGINT", "SIGTERM"), else None.
    """

    resumable_changes: ClassVar[tuple[str, ...]] = ()
    """The config fields a resumed run may change."""
    what: ClassVar[str] = "run"
    """What its folders hold, in messages."""
    command: ClassVar[str] = "gisd"

    def __init__(self, cfg, records: list[SeedRecord], device: torch.device, resume: bool = False):
        self.cfg, self.records, self.device, self.resume = cfg, records, device, resume
        self.stopped_by: str | None = None
        self.signals: dict = {"stop": None}
        self.bar = None
        self._shown: dict = {}

    # ---------------------------------------------------------------- what a subclass provides
    @property
    def steps_per_epoch(self) -> int:
        raise NotImplementedError

    def collect(self, active: list[SeedRecord]):
        """The epoch's episodes into each record's buffer, counted in its `env_steps`; what `entries` reads."""
        raise NotImplementedError

    def update(self, active: list[SeedRecord]) -> dict[SeedRecord, dict]:
        """The epoch's updates; per record its logged numbers (mean over the updates), {} before learning starts."""
        raise NotImplementedError

    def evaluate(self, due: list[SeedRecord]) -> dict[SeedRecord, dict]:
        raise NotImplementedError

    def learner_state(self, r: SeedRecord) -> dict:
        """What r's checkpoint holds beyond its record's RNG states, counters and config."""
        raise NotImplementedError

    def load_learner_state(self, r: SeedRecord, state: dict) -> None:
        raise NotImplementedError

    def entries(self, r: SeedRecord, collected, stats: dict) -> dict:
        """r's row entries for the epoch just counted, before its evaluation."""
        return stats

    def begin(self) -> None:
        """What `run` does before its first epoch."""

    def check_row(self, r: SeedRecord, row: dict) -> None:
        """Raise where a metrics row must not be logged."""

    @property
    def config_threads(self) -> int | None:
        """The config's thread setting, recorded in provenance.json."""
        return None

    @property
    def provenance_extra(self) -> dict:
        """What else provenance.json records of this run, at its start and at each resume."""
        return {}

    def progress_label(self) -> str:
        return "run"

    def progress_postfix(self, row: dict) -> dict:
        return {}

    # ---------------------------------------------------------------- the loop
    @property
    def total_epochs(self) -> int:
        return math.ceil(self.cfg.steps / self.steps_per_epoch)

    def active(self) -> list[SeedRecord]:
        """The records still training: not stopped, not at their `steps`."""
        return [r for r in self.records if r.stopped is None and r.epoch < self.total_epochs]

    def run(self) -> dict[int, dict]:
        """Epochs until every seed is at its `steps` or has stopped, or until a stop signal (`stopped_by`);
        each seed's last row."""
        with self.running():
            self.begin()
            while active := self.active():
                t0 = time.perf_counter()
                collected = self.collect(active)
                stats = self.update(self.alive(active))
                counted = self.count_epoch(active)
                evaluations = self.evaluate([r for r in counted if self.evaluation_due(r)])
                logged = self.log_rows(counted, collected, stats, evaluations, t0)
                self.checkpoint_if_due(logged)
                if self.signals["stop"]:
                    self.stopped_by = self.signals["stop"]
                    break
        return {r.seed: r.last for r in self.records}

    def alive(self, records: list[SeedRecord]) -> list[SeedRecord]:
        return [r for r in records if r.stopped is None]

    def count_epoch(self, active: list[SeedRecord]) -> list[SeedRecord]:
        """The records that came through the epoch's collection and updates, their epoch counted."""
        counted = self.alive(active)
        for r in counted:
            r.epoch += 1
        return counted

    def evaluation_due(self, r: SeedRecord) -> bool:
        return r.epoch % self.cfg.eval_every == 0 or r.epoch == self.total_epochs

    def log_rows(self, counted, collected, stats: dict, evaluations: dict, t0: float) -> list[SeedRecord]:
        """Each counted record's row on disk and in TensorBoard; the records logged (a row that may not be
        logged stops its seed)."""
        dt = time.perf_counter() - t0
        logged = []
        for r in self.alive(counted):
            r.wall_time += dt
            row = {"epoch": r.epoch, "env_steps": r.env_steps, **self.entries(r, collected, stats[r])}
            row.update(evaluations.get(r, {}))
            row.update(sps=round(self.steps_per_epoch / dt, 1), wall_time=round(r.wall_time, 2))
            try:
                self.check_row(r, row)
            except NonFiniteError as exc:
                self.stop_seed(r, exc)
                continue
            self.log_row(r, row)
            logged.append(r)
        if self.bar is not None and logged:
            self.bar.update(self.steps_per_epoch)
            shown = self.progress_postfix(logged[0].last)
            self._shown.update((k, v) for k, v in shown.items() if v is not None)  # the last evaluation stays
            self.bar.set_postfix(**self._shown)
        return logged

    def log_row(self, r: SeedRecord, row: dict) -> None:
        """A metrics row on disk, and its numbers in TensorBoard at the row's env step."""
        r.metrics.append(row)
        log_scalars(r.writer, r.out, row)
        r.last = row

    def checkpoint_if_due(self, logged: list[SeedRecord]) -> None:
        for r in logged:
            if r.epoch % self.cfg.checkpoint_every == 0 or r.epoch == self.total_epochs or self.signals["stop"]:
                with writing(r.out / "tb"):
                    r.writer.flush()  # the events up to the checkpoint survive a kill
                self.save_checkpoint(r)

    def stop_seed(self, r: SeedRecord, exc: Exception) -> None:
        """r stops here (its numbers turned non-finite); the others go on."""
        r.stopped = str(exc)
        paths = ckpt.checkpoint_paths(r.out)
        kept = f"its last good checkpoint, {paths[0]}, is kept" if paths else "no checkpoint had been written yet"
        if len(self.records) == 1:
            print(f"{self.command}: stopped: {exc}; seed {r.seed}: {kept}", file=sys.stderr, flush=True)
        else:
            print(
                f"{self.command}: seed {r.seed} stopped: {exc}; {kept}; the other seeds go on",
                file=sys.stderr,
                flush=True,
            )

    @contextmanager
    def running(self):
        """The loop's own writers (one per record), signal flag and progress bar, for the time of `run`."""
        try:
            with ExitStack() as stack:
                for r in self.records:
                    r.writer = stack.enter_context(event_writer(r.out, r.env_steps if r.resumed else None))
                self.signals = stack.enter_context(stop_signals())
                self.bar = self._progress_bar()
                yield
        finally:
            if self.bar is not None:
                self.bar.close()
            self.bar = None

    def _progress_bar(self):
        if not self.cfg.progress or not self.active():
            return None
        from tqdm import tqdm

        total = self.total_epochs * self.steps_per_epoch
        first = self.active()[0]
        return tqdm(total=total, initial=first.env_steps, unit="step", dynamic_ncols=True, desc=self.progress_label())

    # ---------------------------------------------------------------- folders and checkpoints
    def __enter__(self):
        try:
            self.open()
        except BaseException:  # refused: nothing of the run stays open, and no folder it created stays empty
            self.release(abandon=True)
            self.close()
            raise
        return self

    def open(self) -> None:
        """Take each seed's lock, then create its folder or restore its run."""
        for r in self.records:
            self.open_folder(r)

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.release()

    def release(self, abandon: bool = False) -> None:
        for r in self.records:
            if r.lock is not None:
                r.lock.release(abandon=abandon)
                r.lock = None

    def open_folder(self, r: SeedRecord) -> None:
        if self.resume and r.out.exists() and not r.out.is_dir():
            raise UserError(f"--resume: {r.out} is not a folder")
        if not self.resume:
            folder.check_writable(r.out)
        r.lock = hold(r.out, self.what)  # before the folder is read for resuming or written
        r.resumed = self.resume and self.check_resumable(r)
        if r.resumed:
            self.restore(r)
        else:
            folder.check_creatable(r.out, self.what)
            folder.create(r.out, r.cfg, threads=self.config_threads, extra=self.provenance_extra)

    def check_resumable(self, r: SeedRecord) -> bool:
        """Whether r's folder holds a run of this config to continue (False: none yet)."""
        return folder.check_resumable(r.out, r.cfg, self.resumable_changes, what=self.what)

    def save_checkpoint(self, r: SeedRecord) -> Path:
        """ckpt_<epoch>.pt in r's folder, written atomically: everything `--resume` needs to continue exactly."""
        path = r.out / f"ckpt_{r.epoch}.pt"
        payload = {
            **self.learner_state(r),
            **r.stream_state(),
            "numpy_rng": rng_state_to(r.rng.bit_generator.state),
            "epoch": r.epoch,
            "env_steps": r.env_steps,
            "wall_time": r.wall_time,
            "config": r.cfg.to_dict(),
        }
        if self.device.type == "cuda":
            payload["cuda_rng"] = torch.cuda.get_rng_state_all()
        with writing(path):
            ckpt.save_checkpoint(path, payload)
            ckpt.rotate(r.out, r.cfg.keep_checkpoints)
        return path

    def restore(self, r: SeedRecord) -> None:
        """Continue r from the newest usable checkpoint in its folder (none yet: from epoch 0), dropping the
        metrics rows past it, and record the resume in provenance.json."""
        r.resumed_from = ckpt.restore_newest(r.out, lambda state, path: self._apply(r, state, path))
        r.metrics.truncate_after(r.epoch)
        provenance.record(r.out, resumed_at=r.env_steps, threads=self.config_threads, extra=self.provenance_extra)

    def _apply(self, r: SeedRecord, state: dict, path: Path) -> None:
        try:
            diff = folder.config_changes(r.cfg.to_dict(), dict(state["config"]), self.resumable_changes)
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"checkpoint {path} does not fit this run (no config: {type(exc).__name__})") from None
        if diff:
            raise UserError(f"checkpoint {path} belongs to a run with another config ({diff})")
        try:
            self.load_learner_state(r, state)
            r.rng.bit_generator.state = rng_state_from(state["numpy_rng"])
            r.load_stream_state(state)
            cuda_rng = state.get("cuda_rng")
            if cuda_rng and torch.cuda.is_available() and len(cuda_rng) == torch.cuda.device_count():
                torch.cuda.set_rng_state_all(cuda_rng)
            r.epoch, r.env_steps = int(state["epoch"]), int(state["env_steps"])
            r.wall_time = float(state["wall_time"])
        except UserError as exc:  # a saved buffer that does not fit
            raise UserError(f"checkpoint {path} does not fit this run ({exc})") from None
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
            raise UserError(
                f"checkpoint {path} does not fit this run ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0][:160] if str(exc) else ''})"
            ) from None
