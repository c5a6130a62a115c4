"""A sweep on this machine: its runs trained `workers` at a time, each in a spawned process of its own (not
forked: a worker inherits no threads, locks or CUDA state from the parent, and a run that crashes its process
takes no other run with it), pinned to cores of its own where the machine has enough."""

from __future__ import annotations

import fcntl
import multiprocessing as mp
import os
import signal
import tempfile
from multiprocessing.connection import wait
from pathlib import Path

from gisd.sweep.plan import names
from gisd.sweep.results import LOG, Report, RunResult, result_line
from gisd.sweep.worker import run_item


def usable_cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def core_claims_folder() -> Path:
    """Where the sweeps of this user mark the cores they pin runs to (one lock file per core)."""
    return Path(tempfile.gettempdir()) / f"gisd-cores-{os.getuid()}"


def claim_cores(wanted: int, cores: list[int], folder: Path | None = None) -> tuple[list[int], list]:
    """The first `wanted` of `cores` that no other sweep on this machine has claimed, claimed for this process
    (an exclusive lock on a file per core, released when the process ends or the files close); ([], []) when
    fewer are free, so that two sweeps side by side never pin their runs to the same cores."""
    folder = folder or core_claims_folder()
    folder.mkdir(parents=True, exist_ok=True)
    mine, held = [], []
    for core in cores:
        if len(mine) == wanted:
            break
        f = open(folder / f"core{core}.lock", "w")  # held open for the sweep's lifetime
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        mine.append(core)
        held.append(f)
    if len(mine) < wanted:
        for f in held:
            f.close()
        return [], []
    return mine, held


def _worker(item, cores: list[int] | None, conn) -> None:
    if cores:  # the run's own cores: MuJoCo's and torch's threads stay off the other runs'
        os.sched_setaffinity(0, cores)
    results = run_item(item)
    try:
        conn.send(results)
        conn.close()
    except (BrokenPipeError, EOFError, OSError):  # the sweep has gone; the run folders hold what the runs did
        pass


def run_local(items: list, workers: int | None, report: Report) -> list[RunResult]:
    """Train the items (`RunSpec`s and `SeedGroup`s) `workers` at a time, each in a spawned process.

    :param workers: processes at a time; default the usable cores divided by the threads per run.
    """
    return LocalPool(items, workers, report).run()


class LocalPool:
    """Spawned worker processes, each training one item and sending back its results through a pipe."""

    def __init__(self, items: list, workers: int | None, report: Report):
        self.ctx = mp.get_context("spawn")
        self.report = report
        self.threads = max(s.threads for s in items)
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        workers = min(workers or max(1, usable_cores() // self.threads), len(items))
        wanted = workers * self.threads
        self.cores, self._claims = claim_cores(wanted, cores) if cores and wanted <= len(cores) else ([], [])
        self.cores = self.cores or None
        self.pending = list(items)
        self.running: dict = {}  # process sentinel -> (process, pipe end, item, slot)
        self.free = list(range(workers))
        self.results: list[RunResult] = []
        pinned = ", pinned to cores of their own" if self.cores else ""
        if cores and wanted <= len(cores) and not self.cores:
            pinned = ", not pinned (other sweeps on this machine hold the cores)"
        report(f"  {workers} worker process(es), {self.threads} thread(s) each{pinned}")

    def run(self) -> list[RunResult]:
        # a SIGTERM to the sweep (a scheduler's, or `kill`) goes on to the running runs, which checkpoint and
        # stop; the sweep waits for them as after a Ctrl-C
        previous = signal.signal(signal.SIGTERM, self._forward_term)
        try:
            return self._run()
        finally:
            signal.signal(signal.SIGTERM, previous)

    def _forward_term(self, signum, frame) -> None:
        for p, *_ in self.running.values():
            if p.is_alive():
                os.kill(p.pid, signal.SIGTERM)
        raise KeyboardInterrupt

    def _run(self) -> list[RunResult]:
        try:
            while self.pending or self.running:
                # a run stopped by a signal means the sweep is being stopped (by a scheduler, or a Ctrl-C this
                # process ignores): start no more
                while self.pending and self.free and not any(r.status == "stopped" for r in self.results):
                    self.start(self.pending.pop(0))
                if not self.running:
                    break
                self.reap_ready()
        except KeyboardInterrupt:
            # The terminal's Ctrl-C reached the workers too (one process group): they checkpoint and stop.
            self.report("interrupted: waiting for the running runs to checkpoint (Ctrl-C again stops them at once)")
            try:
                while self.running:
                    self.reap_ready()
            except KeyboardInterrupt:
                for p, *_ in self.running.values():
                    p.kill()
                for sentinel in list(self.running):
                    self.reap(sentinel, killed=True)
        not_started = [RunResult(name, "stopped", error="not started") for item in self.pending for name in names(item)]
        return self.results + not_started

    def start(self, item) -> None:
        slot = self.free.pop(0)
        recv, send = self.ctx.Pipe(duplex=False)
        mine = self.cores[slot * self.threads : (slot + 1) * self.threads] if self.cores else None
        p = self.ctx.Process(target=_worker, args=(item, mine, send), name=f"gisd-sweep {item.name}")
        p.start()
        send.close()
        self.running[p.sentinel] = (p, recv, item, slot)
        self.report(f"  started  {item.name} (pid {p.pid})")

    def reap_ready(self) -> None:
        for sentinel in wait(list(self.running)):
            self.reap(sentinel)

    def reap(self, sentinel, killed: bool = False) -> None:
        p, recv, item, slot = self.running.pop(sentinel)
        try:
            got = recv.recv() if recv.poll() else None
        except (EOFError, OSError):
            got = None
        recv.close()
        p.join()
        self.free.append(slot)
        if got is None and killed:
            got = [RunResult(name, "stopped", error="killed") for name in names(item)]
        elif got is None:
            how = f"signal {-p.exitcode}" if p.exitcode and p.exitcode < 0 else f"exit code {p.exitcode}"
            got = [
                RunResult(name, "failed", error=f"its worker process died ({how}); see {Path(item.folder) / LOG}")
                for name in names(item)
            ]
        for result in got:
            self.report(result_line(result))
        self.results.extend(got)
