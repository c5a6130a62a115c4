"""`gisd sweep`: every (algorithm, seed) of an environment as its own run, locally or on Ray, then the
coverage curves averaged over seeds."""

from __future__ import annotations

from pathlib import Path

from gisd.commands.argtypes import positive_int as _positive_int
from gisd.commands.argtypes import seed as _seed
from gisd.errors import UserError


def register(sub) -> None:
    from gisd.agents.methods import METHODS, POLICIES
    from gisd.nn.precision import REQUESTS as PRECISIONS

    p = sub.add_parser(
        "sweep",
        help="train every (algorithm, seed) of an environment, locally or on a Ray cluster, and plot "
        "coverage as mean ± standard error over seeds",
        description="Train one run per (algorithm, seed) into OUT/<env>-<algo>-seed<seed>, each in a process of its "
        "own, then write OUT/coverage.csv and OUT/coverage.png. Running the same sweep again skips the "
        "finished runs and resumes the others from their checkpoints. Exit code 1 if any run failed.",
    )
    p.add_argument("--env", required=True, help="environment short name (arena, ant, quadruped, …)")
    p.add_argument("--algos", nargs="+", choices=list(METHODS), default=list(METHODS))
    p.add_argument("--seeds", nargs="+", type=_seed, default=[0, 1, 2, 3], metavar="SEED")
    p.add_argument("--steps", type=_positive_int, help="total environment steps of each run (default: the preset's)")
    p.add_argument("--out", type=Path, required=True, help="the sweep's folder")
    p.add_argument("--policy", choices=list(POLICIES), help="GISD's SAC variant")
    p.add_argument("--irreps", help="frequency mask of GISD skills, e.g. rot1")
    p.add_argument("--device", help="auto (default), cpu, cuda, cuda:N")
    p.add_argument("--precision", choices=PRECISIONS, help="update-step matmuls of every run (default auto)")
    p.add_argument(
        "--set",
        dest="overrides",
        nargs="+",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field of every run, as in `gisd train --set`",
    )
    p.add_argument(
        "--workers", type=_positive_int, help="runs at a time (local default: usable cores / --threads; on Ray: no cap)"
    )
    p.add_argument(
        "--threads",
        type=_positive_int,
        default=1,
        help="cores per run: its torch threads (and locally the cores its process is pinned to)",
    )
    p.add_argument(
        "--batch-seeds",
        type=_positive_int,
        default=1,
        metavar="S",
        help="train the seeds of each method S at a time in one process, their updates batched into one "
        "step (each seed still an ordinary run folder); default 1: a process per run",
    )
    p.add_argument(
        "--ray",
        metavar="ADDR",
        help="run on the Ray cluster at ADDR (HOST:PORT of the head's GCS, ray://HOST:PORT, or auto); "
        "needs `pip install 'gisd[ray]'`, gisd on every node and OUT on a filesystem they share",
    )
    p.set_defaults(handler=run)


def run(args) -> int:
    from gisd import sweep

    if args.ray:  # a missing Ray or a wrong address fails at once, before any run is planned
        sweep.require_ray()
        sweep.probe_ray(args.ray)
    specs = sweep.plan(
        args.env,
        args.algos,
        args.seeds,
        args.out,
        steps=args.steps,
        policy=args.policy,
        irreps=args.irreps,
        device=args.device,
        precision=args.precision,
        overrides=args.overrides,
        threads=args.threads,
    )
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create {args.out}: {exc.strerror or exc}") from None
    results = sweep.run_sweep(
        specs,
        workers=args.workers,
        ray_address=args.ray,
        batch_seeds=args.batch_seeds,
        report=lambda line: print(line, flush=True),
    )
    written = sweep.write_coverage(
        sweep.finished_folders(specs, results),
        args.out,
        title=f"{args.env}: coverage, mean ± standard error over seeds",
    )
    if written:
        print(f"coverage curves: {written[1]}, {written[0]}", flush=True)
    failed = [r for r in results if r.status == "failed"]
    stopped = [r for r in results if r.status == "stopped"]
    ok = len(results) - len(failed) - len(stopped)
    print(
        f"sweep: {ok} of {len(results)} runs finished"
        + (f", {len(stopped)} stopped (run the sweep again to resume them)" if stopped else "")
        + (f", {len(failed)} failed:" if failed else ""),
        flush=True,
    )
    for r in failed:
        print(f"  {r.name}: {r.error}", flush=True)
    return 1 if failed else 130 if stopped else 0
