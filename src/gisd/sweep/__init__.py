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
process (`gisd.training.trainer`): one worker, S ordinary run folders, one batched update step. A group
whose runs stand at different epochs (one resumed further than another) trains them one by one.

The curves are those of the paper's coverage figure: coverage (cells) against environment steps, mean ±
standard error over seeds, one curve per method, in OUT/coverage.png and OUT/coverage.csv.

The parts: the runs and their configs (`plan`), what a run folder says of its run (`results`), training in
the process that runs it (`worker`), the local pool (`local`), Ray (`ray_cluster`), `run_sweep` over either
(`run`), and the figure (`coverage`).
"""

from __future__ import annotations

from gisd.sweep.coverage import write_coverage
from gisd.sweep.plan import RunSpec, SeedGroup, group_by_seed, names, plan, run_name
from gisd.sweep.ray_cluster import INSTALL_RAY, RAY_PROBE_TIMEOUT_S, connect_ray, probe_ray, require_ray
from gisd.sweep.results import DONE, LOG, Report, RunResult, finished_folders, run_state
from gisd.sweep.run import run_sweep
from gisd.sweep.worker import run_group, run_item, run_one

__all__ = [
    "DONE",
    "INSTALL_RAY",
    "LOG",
    "RAY_PROBE_TIMEOUT_S",
    "Report",
    "RunResult",
    "RunSpec",
    "SeedGroup",
    "connect_ray",
    "finished_folders",
    "group_by_seed",
    "names",
    "plan",
    "probe_ray",
    "require_ray",
    "run_group",
    "run_item",
    "run_name",
    "run_one",
    "run_state",
    "run_sweep",
    "write_coverage",
]
