"""Training the runs of a sweep in the process that runs them (a local worker or a Ray task): one run
(`run_one`), or a group of seeds as one seed batch (`run_group`). Neither raises: every outcome, a failure
included, comes back as a `RunResult`, and the run's own output goes to its `train.log`."""

from __future__ import annotations

import os
import sys
import time
import traceback
from contextlib import ExitStack, contextmanager, suppress
from pathlib import Path

from gisd.errors import UserError
from gisd.runs.lock import hold
from gisd.sweep.plan import RunSpec, SeedGroup
from gisd.sweep.results import LOG, RunResult, mark_done, one_line, run_state, summary


def run_item(item) -> list[RunResult]:
    """A run (`run_one`) or a group of seeds (`run_group`) trained in this process; never raises."""
    return run_group(item) if isinstance(item, SeedGroup) else [run_one(item)]


def run_one(spec: RunSpec) -> RunResult:
    """Train one run of a sweep to its end in this process (nothing, if it is finished); never raises."""
    t0 = time.monotonic()
    limit_threads(spec.threads)
    folder = Path(spec.folder)
    try:
        if run_state(spec) == "finished":
            return summary(spec, "finished", t0)
        folder.mkdir(parents=True, exist_ok=True)
        with hold(folder, "sweep run"), output_to(folder / LOG):
            return _train(spec, t0)
    except UserError as exc:
        return RunResult(spec.name, "failed", error=one_line(exc), seconds=time.monotonic() - t0)
    except KeyboardInterrupt:
        return RunResult(spec.name, "stopped", error="interrupted", seconds=time.monotonic() - t0)
    except Exception as exc:  # a failure outside training (an unwritable folder): the run is reported, not the sweep
        return RunResult(spec.name, "failed", error=one_line(exc), seconds=time.monotonic() - t0)


def _train(spec: RunSpec, t0: float) -> RunResult:
    import torch

    from gisd.training.config import Config
    from gisd.training.trainer import Trainer

    folder = Path(spec.folder)
    cfg = Config.from_dict(spec.config)
    print(
        f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} {spec.name}: {cfg.algo} on {cfg.env}, {cfg.steps:,} env steps, "
        f"pid {os.getpid()}, {torch.get_num_threads()} torch thread(s)",
        flush=True,
    )
    try:
        if run_state(spec) == "finished":  # finished by another sweep while this one waited
            return summary(spec, "finished", t0)
        with Trainer(cfg, folder, resume=(folder / "config.json").exists()) as trainer:
            (record,) = trainer.records
            if record.epoch:
                print(f"resuming at epoch {record.epoch} ({record.env_steps:,} env steps)", flush=True)
            trainer.run()
    except KeyboardInterrupt:
        print("interrupted; the last checkpoint is kept", flush=True)
        return RunResult(spec.name, "stopped", error="interrupted", seconds=time.monotonic() - t0)
    except BaseException as exc:
        traceback.print_exc()
        return RunResult(spec.name, "failed", error=one_line(exc), seconds=time.monotonic() - t0)
    if record.stopped:
        return RunResult(spec.name, "failed", error=record.stopped, seconds=time.monotonic() - t0)
    if record.env_steps < cfg.steps:  # a stop signal: the run checkpointed and returned early
        print(f"stopped at {record.env_steps:,} env steps; the sweep resumes it", flush=True)
        return _stopped(spec, record.env_steps, t0)
    mark_done(folder, record)
    return summary(spec, "done", t0)


def _stopped(spec: RunSpec, env_steps: int, t0: float) -> RunResult:
    return RunResult(
        spec.name,
        "stopped",
        error=f"stopped at {env_steps:,} env steps",
        env_steps=env_steps,
        seconds=time.monotonic() - t0,
    )


def run_group(group: SeedGroup) -> list[RunResult]:
    """Train a group's unfinished runs as one seed batch (one by one where they stand at different epochs)."""
    t0 = time.monotonic()
    limit_threads(group.threads)
    results: dict[str, RunResult] = {}
    todo = []
    for spec in group.specs:
        try:
            state = run_state(spec)
        except UserError as exc:
            results[spec.name] = RunResult(spec.name, "failed", error=one_line(exc))
            continue
        if state == "finished":
            results[spec.name] = summary(spec, "finished", t0)
        else:
            todo.append(spec)
    if len(todo) == 1:
        results[todo[0].name] = run_one(todo[0])
    elif todo:
        try:
            for spec in todo:
                Path(spec.folder).mkdir(parents=True, exist_ok=True)
            with ExitStack() as stack:
                for spec in todo:
                    stack.enter_context(hold(Path(spec.folder), "sweep run"))
                stack.enter_context(output_to(Path(todo[0].folder) / LOG))
                results.update(_train_group(todo, t0))
        except KeyboardInterrupt:
            results.update(
                {s.name: RunResult(s.name, "stopped", error="interrupted") for s in todo if s.name not in results}
            )
        except Exception as exc:  # UserError included: every run of the group not yet reported fails with it
            results.update(
                {s.name: RunResult(s.name, "failed", error=one_line(exc)) for s in todo if s.name not in results}
            )
    return [results[s.name] for s in group.specs]


def _train_group(specs: list[RunSpec], t0: float) -> dict[str, RunResult]:
    from gisd.training.config import Config
    from gisd.training.trainer import Trainer

    cfg = Config.from_dict(specs[0].config)
    seeds = [s.config["seed"] for s in specs]
    print(
        f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} {', '.join(s.name for s in specs)}: one seed batch, {cfg.algo} on "
        f"{cfg.env}, {cfg.steps:,} env steps, pid {os.getpid()}",
        flush=True,
    )
    for spec in specs[1:]:
        with suppress(OSError), open(Path(spec.folder) / LOG, "a") as log:
            log.write(
                f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} trained in a seed batch: see {Path(specs[0].folder) / LOG}\n"
            )
    batch = Trainer(cfg, seeds=seeds, folders=[Path(s.folder) for s in specs], resume=True)
    with ExitStack() as stack:
        try:
            stack.enter_context(batch)
        except UserError as exc:  # (refused on entering, the batch has closed)
            if "different epochs" not in str(exc):
                raise
            print(f"{exc}: training them one by one", flush=True)
            return {s.name: _train(s, t0) for s in specs}
        try:
            batch.run()
        except BaseException:
            traceback.print_exc()
            raise
    out = {}
    for spec, run in zip(specs, batch.records):
        if run.stopped:
            out[spec.name] = RunResult(spec.name, "failed", error=run.stopped, seconds=time.monotonic() - t0)
        elif run.env_steps < cfg.steps:
            out[spec.name] = _stopped(spec, run.env_steps, t0)
        else:
            mark_done(Path(spec.folder), run)
            out[spec.name] = summary(spec, "done", t0)
    return out


def limit_threads(n: int) -> None:
    """n intra-op threads for torch and the BLAS/OpenMP pools (set before torch creates them)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(n)
    import torch

    torch.set_num_threads(n)
    with suppress(RuntimeError):  # allowed only before any inter-op work
        torch.set_num_interop_threads(n)


@contextmanager
def output_to(path: Path):
    """Point this process's stdout and stderr (file descriptors 1 and 2, so C libraries' output too) at `path`."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    try:
        with open(path, "a") as log:
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            try:
                yield
            finally:
                with suppress(OSError, ValueError):
                    sys.stdout.flush()
                    sys.stderr.flush()
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
    finally:
        os.close(saved[0])
        os.close(saved[1])
