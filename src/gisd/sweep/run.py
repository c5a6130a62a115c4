"""Running a sweep: every run that is not finished, on local worker processes or on a Ray cluster."""

from __future__ import annotations

import time

from gisd.errors import UserError
from gisd.sweep.local import run_local
from gisd.sweep.plan import RunSpec, group_by_seed
from gisd.sweep.results import Report, RunResult, one_line, result_line, run_state, summary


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
            results[spec.name] = RunResult(spec.name, "failed", error=one_line(exc))
            report(result_line(results[spec.name]))
            continue
        if state == "finished":
            results[spec.name] = summary(spec, "finished", time.monotonic())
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
        items = group_by_seed(todo, batch_seeds)
        if ray_address:
            from gisd.sweep.ray_cluster import run_ray

            trained = run_ray(items, workers, ray_address, report)
        else:
            trained = run_local(items, workers, report)
        for result in trained:
            results[result.name] = result
    return [results[s.name] for s in specs]
