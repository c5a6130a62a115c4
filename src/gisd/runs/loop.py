"""The epoch loop every run shares: collect, update, evaluate when due, log the epoch, checkpoint when due.

    class MyRun(EpochLoop):
        def collect_epoch(self): ...             # this epoch's episodes into the buffer, counted in env_steps
        def update_epoch(self) -> dict: ...      # its updates; their mean losses
        def evaluate(self) -> dict: ...          # the evaluation's numbers, on the epochs `evaluation_due` picks
        def learner_state(self) -> dict: ...     # what a checkpoint carries beyond the loop's own state
        def load_learner_state(self, state): ...

The skill trainer (`gisd.training.trainer.Trainer`) and the downstream run (`gisd.downstream.run.Downstream`)
are its subclasses. An epoch ends by appending its metrics row (and its TensorBoard scalars), then writing a
checkpoint every `checkpoint_every` epochs, after the last one, and at the end of an epoch during which a
SIGINT or SIGTERM arrived: the run then stops with `stopped_by` set, and its command exits with
STOP_EXIT_CODES. A checkpoint holds the learner's state, the numpy generator that draws the batches, torch's
RNG state (and CUDA's), the counters and the config; `restore` continues from the newest usable one, with the
metrics rows past it dropped, so that a CPU run with a fixed seed continues exactly as if it had not stopped.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import ClassVar

import torch

from gisd.errors import UserError
from gisd.runs import checkpoint as ckpt
from gisd.runs import provenance
from gisd.runs.checkpoint import rng_state_from, rng_state_to, writing
from gisd.runs.folder import config_changes
from gisd.runs.metrics import event_writer, log_scalars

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


class EpochLoop:
    """A run trained epoch by epoch into its folder `out`.

    A subclass sets `cfg` (a config with the fields of `gisd.runs.config.RunSettings`, and `to_dict`), `out`,
    `device`, `rng` (the numpy generator its updates sample from), `metrics` (a `gisd.runs.metrics.MetricsLog`)
    and `resume`, calls `start_counters`, and `restore` when it resumes.

    :ivar epoch: epochs done. :ivar env_steps: environment steps collected. :ivar wall_time: seconds trained.
    :ivar resumed_from: the checkpoint the run continued from (None for a fresh start).
    :ivar stopped_by: the signal that stopped `train` early ("SIGINT", "SIGTERM"), else None.
    """

    resumable_changes: ClassVar[tuple[str, ...]] = ()
    """The config fields a resumed run may change."""

    def start_counters(self) -> None:
        self.epoch, self.env_steps, self.wall_time = 0, 0, 0.0
        self.resumed_from: Path | None = None
        self.stopped_by: str | None = None

    # ---------------------------------------------------------------- what a subclass provides
    @property
    def steps_per_epoch(self) -> int:
        raise NotImplementedError

    def collect_epoch(self):
        """Collect the epoch's episodes and count them in `env_steps`; what `epoch_entries` reads of them."""
        raise NotImplementedError

    def update_epoch(self) -> dict:
        """The epoch's updates; their logged numbers (mean over the updates), {} before learning starts."""
        raise NotImplementedError

    def evaluate(self) -> dict:
        raise NotImplementedError

    def learner_state(self) -> dict:
        """What a checkpoint holds beyond the loop's RNG states, counters and config."""
        raise NotImplementedError

    def load_learner_state(self, state: dict) -> None:
        raise NotImplementedError

    def epoch_entries(self, collected, stats: dict) -> dict:
        """The row's entries for the epoch that is ending, before its evaluation."""
        return stats

    def begin(self, writer) -> None:
        """What `train` does before its first epoch."""

    def check_weights(self) -> None:
        """Raise where the learner's weights must not be logged or checkpointed."""

    def check_row(self, row: dict) -> None:
        """Raise where a metrics row must not be logged."""

    @property
    def config_threads(self) -> int | None:
        """The config's thread setting, recorded in provenance.json."""
        return None

    def progress_label(self) -> str:
        return "run"

    def progress_postfix(self, row: dict, last: dict) -> dict:
        return {}

    # ---------------------------------------------------------------- the loop
    @property
    def total_epochs(self) -> int:
        return math.ceil(self.cfg.steps / self.steps_per_epoch)

    def evaluation_due(self) -> bool:
        """Whether the epoch that is ending (`epoch` + 1) evaluates."""
        return (self.epoch + 1) % self.cfg.eval_every == 0 or self.epoch + 1 == self.total_epochs

    def train(self) -> dict:
        """Run epochs until `steps`, or until a stop signal (then `stopped_by` is set); returns the last row."""
        bar = self._progress_bar()
        last: dict = {}
        try:
            with event_writer(self.out, self.env_steps if self.resume else None) as writer, stop_signals() as sig:
                self.begin(writer)
                while self.epoch < self.total_epochs:
                    t0 = time.perf_counter()
                    collected = self.collect_epoch()
                    entries = self.epoch_entries(collected, self.update_epoch())
                    last, stop = self.close_epoch(entries, t0, writer, sig, bar, last)
                    if stop:
                        break
        finally:
            if bar is not None:
                bar.close()
        return last

    def close_epoch(
        self, entries: dict, t0: float, writer, sig: dict, bar=None, last: dict | None = None, evaluate=None
    ) -> tuple[dict, bool]:
        """After an epoch's collection and updates (begun at perf_counter `t0`), with its row's `entries`: check
        the weights, evaluate when due (by `evaluate()`, default `self.evaluate`), log the row, checkpoint when
        due; (the row, whether the run is to stop)."""
        self.check_weights()
        due = self.evaluation_due()
        self.epoch += 1
        row = {"epoch": self.epoch, "env_steps": self.env_steps, **entries}
        if due:
            row.update((evaluate or self.evaluate)())
        dt = time.perf_counter() - t0
        self.wall_time += dt
        row.update(sps=round(self.steps_per_epoch / dt, 1), wall_time=round(self.wall_time, 2))
        self.check_row(row)
        if bar is not None:
            bar.update(self.steps_per_epoch)
            bar.set_postfix(**self.progress_postfix(row, last or {}))
        return row, self.end_epoch(writer, row, sig)

    def end_epoch(self, writer, row: dict, sig: dict) -> bool:
        """The metrics row on disk, its scalars in TensorBoard, and a checkpoint when one is due (every
        `checkpoint_every` epochs, after the last, or on a stop signal, which sets `stopped_by`). True when
        the run is to stop."""
        self.log_row(writer, row)
        if self.epoch % self.cfg.checkpoint_every == 0 or self.epoch == self.total_epochs or sig["stop"]:
            with writing(self.out / "tb"):
                writer.flush()  # the events up to the checkpoint survive a kill
            self.save_checkpoint()
        if sig["stop"]:
            self.stopped_by = sig["stop"]
            return True
        return False

    def log_row(self, writer, row: dict) -> None:
        """A metrics row on disk, and its numbers in TensorBoard at the row's env step."""
        self.metrics.append(row)
        log_scalars(writer, self.out, row)

    def _progress_bar(self):
        if not self.cfg.progress:
            return None
        from tqdm import tqdm

        total = self.total_epochs * self.steps_per_epoch
        return tqdm(total=total, initial=self.env_steps, unit="step", dynamic_ncols=True, desc=self.progress_label())

    # ---------------------------------------------------------------- checkpoints
    def torch_rng_state(self) -> torch.Tensor:
        """The state of the CPU stream the run samples its noise from (torch's global one)."""
        return torch.get_rng_state()

    def set_torch_rng_state(self, state: torch.Tensor) -> None:
        torch.set_rng_state(state)

    def save_checkpoint(self) -> Path:
        """ckpt_<epoch>.pt, written atomically: everything `--resume` needs to continue exactly."""
        self.check_weights()
        path = self.out / f"ckpt_{self.epoch}.pt"
        payload = {
            **self.learner_state(),
            "numpy_rng": rng_state_to(self.rng.bit_generator.state),
            "torch_rng": self.torch_rng_state(),
            "epoch": self.epoch,
            "env_steps": self.env_steps,
            "wall_time": self.wall_time,
            "config": self.cfg.to_dict(),
        }
        if self.device.type == "cuda":
            payload["cuda_rng"] = torch.cuda.get_rng_state_all()
        with writing(path):
            ckpt.save_checkpoint(path, payload)
            ckpt.rotate(self.out, self.cfg.keep_checkpoints)
        return path

    def restore(self) -> None:
        """Continue from the newest usable checkpoint in `out` (none yet: from epoch 0), dropping the metrics
        rows past it, and record the resume in provenance.json."""
        self.resumed_from = ckpt.restore_newest(self.out, self._apply)
        self.metrics.truncate_after(self.epoch)
        provenance.record(self.out, resumed_at=self.env_steps, threads=self.config_threads)

    def _apply(self, state: dict, path: Path) -> None:
        try:
            diff = config_changes(self.cfg.to_dict(), dict(state["config"]), self.resumable_changes)
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"checkpoint {path} does not fit this run (no config: {type(exc).__name__})") from None
        if diff:
            raise UserError(f"checkpoint {path} belongs to a run with another config ({diff})")
        try:
            self.load_learner_state(state)
            self.rng.bit_generator.state = rng_state_from(state["numpy_rng"])
            self.set_torch_rng_state(state["torch_rng"])
            cuda_rng = state.get("cuda_rng")
            if cuda_rng and torch.cuda.is_available() and len(cuda_rng) == torch.cuda.device_count():
                torch.cuda.set_rng_state_all(cuda_rng)
            self.epoch, self.env_steps = int(state["epoch"]), int(state["env_steps"])
            self.wall_time = float(state["wall_time"])
        except UserError as exc:  # a saved buffer that does not fit
            raise UserError(f"checkpoint {path} does not fit this run ({exc})") from None
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
            raise UserError(
                f"checkpoint {path} does not fit this run ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0][:160] if str(exc) else ''})"
            ) from None
