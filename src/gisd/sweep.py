"""A sweep: every (algorithm, seed) of one environment trained as a run of its own, then averaged over seeds.

    specs = plan("arena", ["metra", "gisd"], [0, 1, 2, 3], "runs/arena")
    results = run_sweep(specs, workers=4)                  # or ray_address="head:6379"
    write_coverage(finished_folders(specs, results), "runs/arena")

The run of (algo, seed) lives in OUT/<env>-<algo>-seed<seed> and trains in a process of its own: one of a local
pool of spawned processes (not forked: a worker inherits no threads, locks or CUDA state from the parent,
and a run that crashes its process takes no other run with it), or a Ray task on a cluster.

A sweep can be started again at any time and does only what is left. A run whose `done.json` (written
atomically once it reached `steps`) or final checkpoint says it is finished is not touched; an unfinished
one resumes from its newest checkpoint (the Trainer drops the metrics rows logged after it, so none is
doubled); a new one starts. A run folder made with another config, or one whose checkpoints were deleted
after it had logged past its first checkpoint, is refused rather than started over, so a sweep never
loses a run's results. A failed run does not stop the others: it is reported at the end, with its error
line, and its full traceback is in its `train.log`.

With `batch_seeds` S > 1, the runs of one method, which differ only by seed, train S at a time in one
process (`gisd.training.seed_batch`): one worker, S ordinary run folders, one batched update step. A group
whose runs stand at different epochs (one resumed further than another) trains them one by one.

The curves are those of the paper's coverage figure: coverage (cells) against environment steps, mean ±
standard error over seeds, one curve per method, in OUT/coverage.png and OUT/coverage.csv.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path

from gisd.errors import UserError
from gisd.runs.lock import hold

DONE = "done.json"
"""Written atomically in a run folder when the run has reached its `steps`."""
LOG = "train.log"
"""A run's own stdout and stderr (warnings, the traceback of a failure), appended at every attempt."""

INSTALL_RAY = "pip install 'gisd[ray]'"
RAY_PROBE_TIMEOUT_S = 5.0
"""How long to wait for a Ray address to accept a connection and answer as a gRPC server."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: where it lives and the whole config it trains with (`Config.to_dict()`)."""

    name: str
    folder: str
    """Absolute path: a Ray worker does not run in the driver's working folder."""
    config: dict
    threads: int = 1
    """Cores of the run: its torch threads, and the cores a local worker is pinned to."""


@dataclass(frozen=True)
class SeedGroup:
    """Runs of a sweep that differ only by seed, trained together in one process (`gisd.training.seed_batch`)."""

    name: str
    specs: tuple[RunSpec, ...]

    @property
    def threads(self) -> int:
        return self.specs[0].threads

    @property
    def folder(self) -> str:
        return self.specs[0].folder


def group_by_seed(specs: list[RunSpec], size: int) -> list:
    """The specs, with those that differ only by seed gathered into `SeedGroup`s of at most `size` (1: none)."""
    if size <= 1:
        return list(specs)
    by_config: dict[str, list[RunSpec]] = {}
    for spec in specs:
        key = json.dumps({k: v for k, v in spec.config.items() if k != "seed"}, sort_keys=True)
        by_config.setdefault(key, []).append(spec)
    items = []
    for same in by_config.values():
        for i in range(0, len(same), size):
            chunk = tuple(same[i : i + size])
            items.append(
                chunk[0]
                if len(chunk) == 1
                else SeedGroup(
                    f"{chunk[0].name.rsplit('-seed', 1)[0]}-seeds{'+'.join(str(s.config['seed']) for s in chunk)}",
                    chunk,
                )
            )
    return items


def names(item) -> list[str]:
    return [s.name for s in item.specs] if isinstance(item, SeedGroup) else [item.name]


@dataclass
class RunResult:
    name: str
    status: str
    """`done` (trained to the end now), `finished` (finished before: untouched), `failed`, or `stopped`
    (by a signal, or never started; it resumes when the sweep runs again)."""
    error: str = ""
    env_steps: int = 0
    coverage: float | None = None
    seconds: float = 0.0


def run_name(env: str, algo: str, seed: int) -> str:
    return f"{env}-{algo}-seed{seed}"


def plan(
    env: str,
    algos: Iterable[str],
    seeds: Iterable[int],
    out,
    *,
    steps: int | None = None,
    policy: str | None = None,
    irreps: str | None = None,
    device: str | None = None,
    precision: str | None = None,
    overrides: Iterable[str] = (),
    threads: int = 1,
) -> list[RunSpec]:
    """The runs of a sweep, each config resolved as `gisd train --env ENV --algo A --seed S` would.

    :param policy: GISD's SAC variant (METRA runs ignore it, so it is not written into their configs).
    :param irreps: GISD's frequency mask (likewise).
    :param overrides: `KEY=VALUE` items applied to every run, as `gisd train --set`.
    :raises UserError: an unknown environment, algorithm or config field, or a value of the wrong type.
    """
    import argparse

    from gisd.commands.train import resolve_config

    specs = []
    for algo in dict.fromkeys(algos):
        for seed in dict.fromkeys(seeds):
            if not 0 <= seed < 2**32:
                raise UserError(f"seed must be in [0, 2**32), got {seed}")
            folder = (Path(out) / run_name(env, algo, seed)).absolute()
            gisd_only = algo == "gisd"
            args = argparse.Namespace(
                preset=None,
                env=env,
                algo=algo,
                policy=policy if gisd_only else None,
                irreps=irreps if gisd_only else None,
                steps=steps,
                seed=seed,
                device=device,
                precision=precision,
                resume=False,
                out=folder,
                overrides=list(overrides),
                no_progress=True,
            )
            cfg, _ = resolve_config(args)
            # the run's share of the machine, for torch and for a simulator that steps in threads (on Ray a
            # worker sees every core of its node)
            cfg = cfg.override(threads=threads)
            specs.append(RunSpec(folder.name, str(folder), cfg.to_dict(), threads))
    return specs


# ------------------------------------------------------------------ the state of a run folder
def run_state(spec: RunSpec) -> str:
    """`new`, `unfinished` or `finished`; UserError for a folder that must not be trained into."""
    from gisd.training.config import Config
    from gisd.training.trainer import RESUMABLE_CHANGES

    folder = Path(spec.folder)
    if not (folder / "config.json").exists():
        return "new"
    saved = Config.load(folder / "config.json").to_dict()
    diff = sorted(k for k, v in spec.config.items() if k not in RESUMABLE_CHANGES and saved.get(k) != v)
    if diff:
        shown = ", ".join(f"{k}: {saved.get(k)!r} there, {spec.config[k]!r} here" for k in diff[:4])
        raise UserError(f"{folder} holds a run made with another config ({shown}); choose another --out")
    steps = spec.config["steps"]
    if _marked_steps(folder) >= steps or _checkpointed_steps(folder) >= steps:
        return "finished"
    logged = _metrics_rows(folder)
    if logged and not _checkpoint_epochs(folder) and int(logged[-1]["epoch"]) >= spec.config["checkpoint_every"]:
        raise UserError(
            f"{folder}: metrics.csv logs {len(logged)} epochs but no checkpoint is left to resume from, "
            "and starting again would drop them; move the folder away to train it anew"
        )
    return "unfinished"


def _marked_steps(folder: Path) -> int:
    try:
        return int(json.loads((folder / DONE).read_text())["env_steps"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _checkpoint_epochs(folder: Path) -> list[int]:
    epochs = []
    for p in folder.glob("ckpt_*.pt"):
        with suppress(ValueError):
            epochs.append(int(p.stem.split("_", 1)[1]))
    return sorted(epochs)


def _checkpointed_steps(folder: Path) -> int:
    """env_steps at the newest checkpoint, from its metrics row (rows are written before the checkpoint)."""
    epochs = _checkpoint_epochs(folder)
    if not epochs:
        return 0
    return next((int(r["env_steps"]) for r in _metrics_rows(folder) if int(r["epoch"]) == epochs[-1]), 0)


def _metrics_rows(folder: Path) -> list[dict]:
    from gisd.training.trainer import MetricsLog

    path = folder / "metrics.csv"
    return MetricsLog(path).read() if path.exists() else []


def _final_coverage(folder: Path) -> float | None:
    values = [r["coverage"] for r in _metrics_rows(folder) if r.get("coverage") not in (None, "")]
    return float(values[-1]) if values else None


def _summary(spec: RunSpec, status: str, t0: float) -> RunResult:
    folder = Path(spec.folder)
    try:
        marker = json.loads((folder / DONE).read_text())
    except (OSError, ValueError):
        marker = {"env_steps": _checkpointed_steps(folder), "coverage": _final_coverage(folder)}
    return RunResult(
        spec.name,
        status,
        env_steps=int(marker.get("env_steps", 0)),
        coverage=marker.get("coverage"),
        seconds=time.monotonic() - t0,
    )


# ------------------------------------------------------------------ one run, in the process that trains it
def run_one(spec: RunSpec) -> RunResult:
    """Train one run of a sweep to its end in this process (nothing, if it is finished); never raises."""
    t0 = time.monotonic()
    _limit_threads(spec.threads)
    folder = Path(spec.folder)
    try:
        if run_state(spec) == "finished":
            return _summary(spec, "finished", t0)
        folder.mkdir(parents=True, exist_ok=True)
        with hold(folder, "sweep run"), _output_to(folder / LOG):
            return _train(spec, t0)
    except UserError as exc:
        return RunResult(spec.name, "failed", error=_one_line(exc), seconds=time.monotonic() - t0)
    except KeyboardInterrupt:
        return RunResult(spec.name, "stopped", error="interrupted", seconds=time.monotonic() - t0)
    except Exception as exc:  # a failure outside training (an unwritable folder): the run is reported, not the sweep
        return RunResult(spec.name, "failed", error=_one_line(exc), seconds=time.monotonic() - t0)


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
            return _summary(spec, "finished", t0)
        trainer = Trainer(cfg, folder, resume=(folder / "config.json").exists())
        if trainer.epoch:
            print(f"resuming at epoch {trainer.epoch} ({trainer.env_steps:,} env steps)", flush=True)
        trainer.train()
    except KeyboardInterrupt:
        print("interrupted; the last checkpoint is kept", flush=True)
        return RunResult(spec.name, "stopped", error="interrupted", seconds=time.monotonic() - t0)
    except BaseException as exc:
        traceback.print_exc()
        return RunResult(spec.name, "failed", error=_one_line(exc), seconds=time.monotonic() - t0)
    if trainer.env_steps < cfg.steps:  # a stop signal: the Trainer checkpointed and returned early
        print(f"stopped at {trainer.env_steps:,} env steps; the sweep resumes it", flush=True)
        return RunResult(
            spec.name,
            "stopped",
            error=f"stopped at {trainer.env_steps:,} env steps",
            env_steps=trainer.env_steps,
            seconds=time.monotonic() - t0,
        )
    _mark_done(folder, trainer)
    return _summary(spec, "done", t0)


def _mark_done(folder: Path, trainer) -> None:
    from gisd.training.checkpoint import atomic_write_text

    marker = {
        "env_steps": trainer.env_steps,
        "epoch": trainer.epoch,
        "steps": trainer.cfg.steps,
        "coverage": _final_coverage(folder),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    atomic_write_text(folder / DONE, json.dumps(marker, indent=2) + "\n")
    print(f"finished {folder.name}: {trainer.env_steps:,} env steps, coverage {marker['coverage']}", flush=True)


# ------------------------------------------------------------------ seeds of one method, in one process
def run_item(item) -> list[RunResult]:
    """A run (`run_one`) or a group of seeds (`run_group`) trained in this process; never raises."""
    return run_group(item) if isinstance(item, SeedGroup) else [run_one(item)]


def run_group(group: SeedGroup) -> list[RunResult]:
    """Train a group's unfinished runs as one seed batch (one by one where they stand at different epochs)."""
    from contextlib import ExitStack

    t0 = time.monotonic()
    _limit_threads(group.threads)
    results: dict[str, RunResult] = {}
    todo = []
    for spec in group.specs:
        try:
            state = run_state(spec)
        except UserError as exc:
            results[spec.name] = RunResult(spec.name, "failed", error=_one_line(exc))
            continue
        if state == "finished":
            results[spec.name] = _summary(spec, "finished", t0)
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
                stack.enter_context(_output_to(Path(todo[0].folder) / LOG))
                results.update(_train_group(todo, t0))
        except UserError as exc:
            results.update(
                {s.name: RunResult(s.name, "failed", error=_one_line(exc)) for s in todo if s.name not in results}
            )
        except KeyboardInterrupt:
            results.update(
                {s.name: RunResult(s.name, "stopped", error="interrupted") for s in todo if s.name not in results}
            )
        except Exception as exc:
            results.update(
                {s.name: RunResult(s.name, "failed", error=_one_line(exc)) for s in todo if s.name not in results}
            )
    return [results[s.name] for s in group.specs]


def _train_group(specs: list[RunSpec], t0: float) -> dict[str, RunResult]:
    from gisd.training.config import Config
    from gisd.training.seed_batch import SeedBatch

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
    try:
        batch = SeedBatch(cfg, seeds, folders=[Path(s.folder) for s in specs], resume=True)
    except UserError as exc:
        if "different epochs" not in str(exc):
            raise
        print(f"{exc}: training them one by one", flush=True)
        return {s.name: _train(s, t0) for s in specs}
    try:
        batch.train()
    except BaseException:
        traceback.print_exc()
        raise
    finally:
        batch.close()
    out = {}
    for spec, run in zip(specs, batch.runs):
        if run.cfg.seed in batch.failed:
            out[spec.name] = RunResult(
                spec.name, "failed", error=batch.failed[run.cfg.seed], seconds=time.monotonic() - t0
            )
        elif run.env_steps < cfg.steps:
            out[spec.name] = RunResult(
                spec.name,
                "stopped",
                error=f"stopped at {run.env_steps:,} env steps",
                env_steps=run.env_steps,
                seconds=time.monotonic() - t0,
            )
        else:
            _mark_done(Path(spec.folder), run)
            out[spec.name] = _summary(spec, "done", t0)
    return out


def _limit_threads(n: int) -> None:
    """n intra-op threads for torch and the BLAS/OpenMP pools (set before torch creates them)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(n)
    import torch

    torch.set_num_threads(n)
    with suppress(RuntimeError):  # allowed only before any inter-op work
        torch.set_num_interop_threads(n)


@contextmanager
def _output_to(path: Path):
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


def _one_line(exc: BaseException) -> str:
    cause = getattr(exc, "cause", None)  # a Ray task error wraps the worker's exception
    if isinstance(cause, BaseException) and cause is not exc:
        exc = cause
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    text = lines[0] if lines else ""
    return text if isinstance(exc, UserError) else f"{type(exc).__name__}: {text}".rstrip(": ")


# ------------------------------------------------------------------ running many: a local pool or Ray
Report = Callable[[str], None]


def run_sweep(
    specs: list[RunSpec],
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    report: Report = print,
    batch_seeds: int = 1,
) -> list[RunResult]:
    """Train every run that is not finished, `workers` at a time; results in the order of `specs`.

    Locally (no `ray_address`) `workers` defaults to the usable cores divided by the threads per run.
    On Ray it caps the runs in flight (default: all; the cluster schedules them by their `threads` CPUs).
    A Ctrl-C lets running runs checkpoint and stop (a second one stops them at once); they, and the
    runs not started, come back as `stopped`.
    """
    results: dict[str, RunResult] = {}
    todo, resuming = [], 0
    for spec in specs:
        try:
            state = run_state(spec)
        except UserError as exc:
            results[spec.name] = RunResult(spec.name, "failed", error=_one_line(exc))
            report(_line(results[spec.name]))
            continue
        if state == "finished":
            results[spec.name] = _summary(spec, "finished", time.monotonic())
        else:
            todo.append(spec)
            resuming += state == "unfinished"
    finished = sum(r.status == "finished" for r in results.values())
    where = f"the Ray cluster at {ray_address}" if ray_address else "local worker processes"
    report(
        f"sweep: {len(specs)} run{'s' * (len(specs) != 1)}, {finished} finished before, {len(todo)} to train"
        f"{f' ({resuming} resuming)' if resuming else ''} on {where}"
    )
    if todo:
        run = _run_ray if ray_address else _run_local
        for result in run(group_by_seed(todo, batch_seeds), workers, ray_address, report):
            results[result.name] = result
    return [results[s.name] for s in specs]


def _line(r: RunResult) -> str:
    if r.status in ("done", "finished"):
        cov = f", coverage {r.coverage:g} cells" if r.coverage is not None else ""
        when = f" in {r.seconds:.0f} s" if r.status == "done" else " before"
        return f"  {r.status:<8} {r.name}: {r.env_steps:,} env steps{cov}{when}"
    return f"  {r.status:<8} {r.name}: {r.error}"


def _usable_cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _worker(item, cores: list[int] | None, conn) -> None:
    if cores:  # the run's own cores: MuJoCo's and torch's threads stay off the other runs'
        os.sched_setaffinity(0, cores)
    conn.send(run_item(item))
    conn.close()


def _run_local(specs: list, workers: int | None, _address, report: Report) -> list[RunResult]:
    """Train the items (`RunSpec`s and `SeedGroup`s) `workers` at a time, each in a spawned process."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    threads = max(s.threads for s in specs)
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    workers = min(workers or max(1, _usable_cores() // threads), len(specs))
    pin = bool(cores) and workers * threads <= len(cores)
    report(
        f"  {workers} worker process(es), {threads} thread(s) each" + (", pinned to cores of their own" if pin else "")
    )
    pending, running, free, results = list(specs), {}, list(range(workers)), []

    def start(spec: RunSpec) -> None:
        slot = free.pop(0)
        recv, send = ctx.Pipe(duplex=False)
        mine = cores[slot * threads : (slot + 1) * threads] if pin else None
        p = ctx.Process(target=_worker, args=(spec, mine, send), name=f"gisd-sweep {spec.name}")
        p.start()
        send.close()
        running[p.sentinel] = (p, recv, spec, slot)
        report(f"  started  {spec.name} (pid {p.pid})")

    def reap(sentinel, killed: bool = False) -> None:
        p, recv, spec, slot = running.pop(sentinel)
        try:
            got = recv.recv() if recv.poll() else None
        except (EOFError, OSError):
            got = None
        recv.close()
        p.join()
        free.append(slot)
        if got is None and killed:
            got = [RunResult(name, "stopped", error="killed") for name in names(spec)]
        elif got is None:
            how = f"signal {-p.exitcode}" if p.exitcode and p.exitcode < 0 else f"exit code {p.exitcode}"
            got = [
                RunResult(name, "failed", error=f"its worker process died ({how}); see {Path(spec.folder) / LOG}")
                for name in names(spec)
            ]
        for result in got:
            report(_line(result))
        results.extend(got)

    try:
        while pending or running:
            # a run stopped by a signal means the sweep is being stopped (by a scheduler, or a Ctrl-C this
            # process ignores): start no more
            while pending and free and not any(r.status == "stopped" for r in results):
                start(pending.pop(0))
            if not running:
                break
            for sentinel in wait(list(running)):
                reap(sentinel)
    except KeyboardInterrupt:
        # The terminal's Ctrl-C reached the workers too (one process group): they checkpoint and stop.
        report("interrupted: waiting for the running runs to checkpoint (Ctrl-C again stops them at once)")
        try:
            while running:
                for sentinel in wait(list(running)):
                    reap(sentinel)
        except KeyboardInterrupt:
            for p, *_ in running.values():
                p.kill()
            for sentinel in list(running):
                reap(sentinel, killed=True)
    return results + [RunResult(name, "stopped", error="not started") for spec in pending for name in names(spec)]


# ------------------------------------------------------------------ Ray
def connect_ray(address: str, timeout: float = RAY_PROBE_TIMEOUT_S):
    """`ray` connected to the cluster at `address` (host:port of its GCS, ray://host:port, or auto).

    The address is probed first, because `ray.init` retries an address where no Ray listens for minutes.
    :raises UserError: Ray is not installed, the address does not answer as a Ray cluster within
        `timeout` seconds, or the cluster refuses this client (its authentication token).
    """
    ray = require_ray()
    probe_ray(address, timeout)
    import logging

    try:
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
    except Exception as exc:
        raise UserError(f"cannot connect to the Ray cluster at {address}: {_one_line(exc)}") from None
    return ray


def require_ray():
    try:
        import ray
    except ImportError:
        raise UserError(f"--ray needs Ray, an optional extra: {INSTALL_RAY}") from None
    return ray


def probe_ray(address: str, timeout: float = RAY_PROBE_TIMEOUT_S) -> None:
    """Connect and send the HTTP/2 preface: a Ray GCS (or Ray Client server) is a gRPC server and answers
    with a SETTINGS frame. UserError, within about `timeout` seconds, for anything else."""
    import socket

    if address == "auto":  # ray.init finds the cluster started on this machine
        return
    client = address.startswith("ray://")
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep:
        host, port = hostport, "10001" if client else "6379"
    host = host.strip("[]")
    try:
        port_number = int(port)
    except ValueError:
        raise UserError(f"--ray: expected HOST:PORT, ray://HOST:PORT or auto, got {address!r}") from None
    try:
        with socket.create_connection((host, port_number), timeout=timeout) as s:
            s.settimeout(timeout)
            s.sendall(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00")
            head = s.recv(9)
    except TimeoutError:
        raise UserError(f"cannot reach the Ray cluster at {address}: no answer within {timeout:g} s") from None
    except OSError as exc:
        raise UserError(f"cannot reach the Ray cluster at {address}: {exc.strerror or exc}") from None
    if len(head) < 4 or head[3] != 0x04:
        expected = (
            "its Ray Client server (ray://HOST:10001)"
            if client
            else "the GCS port of its head (6379 unless `ray start --port` said otherwise)"
        )
        raise UserError(f"{address} answers, but not as a Ray cluster; give {expected}")


def _run_ray(specs: list[RunSpec], workers: int | None, address: str, report: Report) -> list[RunResult]:
    ray = connect_ray(address)
    results = []
    try:
        # a fresh worker process per run (max_calls=1), as locally; a crashed one is reported, not retried:
        # running the sweep again resumes it from its checkpoint
        task = ray.remote(max_calls=1, max_retries=0)(run_item)
        report(
            f"  {ray.cluster_resources().get('CPU', 0):g} CPUs in the cluster, {max(s.threads for s in specs)} per run"
        )
        pending, running = list(specs), {}
        try:
            while pending or running:
                while pending and (workers is None or len(running) < workers):
                    spec = pending.pop(0)
                    running[task.options(name=spec.name, num_cpus=spec.threads).remote(spec)] = spec
                ready, _ = ray.wait(list(running), num_returns=1)
                for ref in ready:
                    spec = running.pop(ref)
                    try:
                        got = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        got = [RunResult(name, "failed", error=_one_line(exc)) for name in names(spec)]
                    for result in got:
                        report(_line(result))
                    results.extend(got)
        except KeyboardInterrupt:
            report("interrupted: cancelling the Ray tasks (each run keeps its last checkpoint)")
            for ref, spec in running.items():
                ray.cancel(ref)
                results += [RunResult(name, "stopped", error="cancelled") for name in names(spec)]
            results += [RunResult(name, "stopped", error="not started") for spec in pending for name in names(spec)]
    finally:
        ray.shutdown()
    return results


# ------------------------------------------------------------------ the coverage figure
def finished_folders(specs: list[RunSpec], results: list[RunResult]) -> list[Path]:
    ok = {r.name for r in results if r.status in ("done", "finished")}
    return [Path(s.folder) for s in specs if s.name in ok]


def write_coverage(runs: list[Path], out, title: str = "") -> tuple[Path, Path] | None:
    """OUT/coverage.csv (label, env_steps, mean, se, n) and OUT/coverage.png: coverage against env steps,
    mean ± standard error over the seeds of each method; None when no run has logged coverage."""
    from gisd.evaluation.plots import plot_curves
    from gisd.evaluation.report import aggregate_curves, group_runs
    from gisd.training.checkpoint import atomic_write_text

    out = Path(out)
    curves, seeds = {}, {}
    for group in group_runs(runs).values():
        for name, curve in aggregate_curves(group, column="coverage").items():
            curves[name], seeds[name] = curve, len(group)
    if not curves:
        return None
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["label", "env_steps", "mean", "se", "n"])
    for name, (x, mean, se) in curves.items():
        for xi, m, s in zip(x, mean, se):
            w.writerow([name, int(xi), f"{m:.6g}", f"{s:.6g}", seeds[name]])
    csv_path, png_path = out / "coverage.csv", out / "coverage.png"
    atomic_write_text(csv_path, buf.getvalue())
    plot_curves(
        {f"{name} ({seeds[name]} seeds)": c for name, c in curves.items()},
        png_path,
        xlabel="environment steps",
        ylabel="coverage (cells)",
        title=title or "coverage, mean ± standard error over seeds",
    )
    return csv_path, png_path
