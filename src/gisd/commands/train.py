"""`gisd train`: one skill-discovery run (METRA or GISD) into a run folder."""

from __future__ import annotations

import sys
from pathlib import Path

from gisd.commands.argtypes import positive_int as _positive_int
from gisd.commands.argtypes import seed as _seed
from gisd.errors import UserError
from gisd.training.resolve import DEFAULT_PRESET
from gisd.training.resolve import parse_override as parse_override  # `gisd downstream` types its --set with it
from gisd.training.resolve import resolve_config as resolve


def register(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train skills (METRA or GISD); plain `gisd train` runs a few-minute CPU demo",
        description="Train a skill-discovery run. Options left out come from the preset "
        f"(default {DEFAULT_PRESET}, or ENV-ALGO when --env/--algo are given).",
    )
    from gisd.agents.methods import METHODS, POLICIES
    from gisd.nn.precision import REQUESTS as PRECISIONS
    from gisd.training.config import PRESETS

    p.add_argument("--preset", help=", ".join(PRESETS))
    p.add_argument(
        "--env",
        help="environment short name (arena, maze, ant, quadruped, …), a Gymnasium id, or package.module:Class of your own",
    )
    p.add_argument("--algo", choices=list(METHODS))
    p.add_argument("--policy", choices=list(POLICIES), help="GISD's SAC variant")
    p.add_argument("--irreps", help="frequency mask of GISD skills, e.g. rot1, trivial, 'trivial,flip,trivial,flip'")
    p.add_argument("--steps", type=_positive_int, help="total environment steps")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--seed", type=_seed)
    which.add_argument(
        "--seeds",
        type=_seed,
        nargs="+",
        metavar="SEED",
        help="train these seeds of the configuration in one process, their updates batched into one "
        "step: OUT/seed<N> is each seed's ordinary run folder, with the metrics the seed has alone up to "
        "rounding (digit for digit with --set seed_identity=true) (default OUT runs/PRESET-seeds)",
    )
    p.add_argument("--out", type=_folder, help="run folder (default runs/PRESET-seedN)")
    p.add_argument("--device", help="auto (default), cpu, cuda, cuda:N")
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        help="update-step matmuls: auto (default: fp32 until bf16 is measured to learn as fp32 does; the run records which and why), fp32, or bf16 autocast (GPUs, CPUs with AMX/AVX-512 BF16)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its last usable checkpoint (starts it if --out holds no run yet)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        nargs="+",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override any config field, typed (e.g. hidden=256,256 lr=3e-4 eval_every=5)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_tracking_options(p)
    p.set_defaults(handler=run)


def add_tracking_options(p, what: str = "also log the metrics and figures to this tracker") -> None:
    from gisd.runs.trackers import BACKENDS

    p.add_argument(
        "--track",
        choices=BACKENDS,
        help=f"{what} (wandb: Weights & Biases, the wandb extra; WANDB_MODE=offline keeps it in RUN/wandb)",
    )
    p.add_argument("--project", help="the tracker's project (default gisd, or the resumed run's)")
    p.add_argument("--entity", help="the tracker's entity, a user or team (default the tracker's own)")


def check_tracking_options(args) -> None:
    """--project and --entity belong to --track; the tracker's package is there before a run starts."""
    from gisd.runs.trackers import import_backend

    if args.track is None:
        given = [f"--{k}" for k in ("project", "entity") if getattr(args, k) is not None]
        if given:
            raise UserError(f"{' and '.join(given)}: an option of --track")
        return
    import_backend(args.track)


def _folder(text: str) -> Path:
    import argparse

    if not text.strip() or "\0" in text:
        raise argparse.ArgumentTypeError(f"expected a folder path, got {text!r}")
    return Path(text)


def resolve_config(args, saved: Path | None = None):
    """The run's Config and folder from the parsed flags (`gisd.training.resolve.resolve_config`): the preset (or,
    on --resume without --preset, the run's saved config: in --out, or in `saved`), then the explicit flags."""
    if args.resume and args.out is None:
        raise UserError("--resume needs --out, the run folder to continue")
    cfg, name = resolve(
        preset=args.preset,
        saved=(saved or args.out) / "config.json" if args.resume else None,
        overrides=args.overrides,
        progress=not args.no_progress and sys.stderr.isatty(),
        **{k: getattr(args, k) for k in ("env", "algo", "policy", "irreps", "steps", "seed", "device", "precision")},
    )
    out = args.out or Path("runs") / (f"{name}-seeds" if getattr(args, "seeds", None) else f"{name}-seed{cfg.seed}")
    return cfg, out


def run(args) -> int:
    """`gisd train`: one run, or with --seeds the seeds of one configuration in one process; exit 1 where a
    seed stopped on non-finite numbers (each named), 130/143 on a stop signal."""
    from contextlib import ExitStack

    from gisd.runs.trackers import tracking
    from gisd.training.trainer import STOP_EXIT_CODES, Trainer

    check_tracking_options(args)
    seeds = getattr(args, "seeds", None)
    if seeds and args.resume and args.out is not None:
        if not (args.out / "seeds.json").exists() and (args.out / "config.json").exists():
            raise UserError(
                f"--resume --seeds: {args.out} is a single run, not a folder of seeds; resume it without --seeds"
            )
    saved = args.out / f"seed{seeds[0]}" if seeds and args.out is not None else None
    cfg, out = resolve_config(args, saved=saved)
    with Trainer(cfg, out, seeds=seeds, resume=args.resume) as trainer:
        print_start(args, cfg, trainer)
        with ExitStack() as stack:
            group = out.name if seeds else None  # a seed batch: one tracked run per seed, grouped by its folder
            for r in trainer.records:
                stack.enter_context(tracking(args.track, r.out, args.project, args.entity, group=group))
            last = trainer.run()
    if trainer.stopped_by:
        print(
            f"stopped by {trainer.stopped_by} at epoch {trainer.records[0].epoch}, checkpoint written; "
            "continue with --resume",
            flush=True,
        )
        return STOP_EXIT_CODES.get(trainer.stopped_by, 1)
    stopped = [r for r in trainer.records if r.stopped]
    for r in trainer.records:
        if r.stopped is None:
            cov = last[r.seed].get("coverage")
            where = f"seed {r.seed}, " if seeds else ""
            print(
                f"done: {where}{r.env_steps:,} env steps, coverage {cov if cov is not None else 'n/a'} cells; "
                f"skill plot {r.out / 'skills.png'}, metrics {r.out / 'metrics.csv'}",
                flush=True,
            )
    if stopped and seeds:
        print(f"gisd train: stopped: {', '.join(f'seed {r.seed}' for r in stopped)}", file=sys.stderr)
    return 1 if stopped else 0


def print_start(args, cfg, trainer) -> None:
    """Where each seed starts (on --resume: from which checkpoint) and what the run trains."""
    for r in trainer.records:
        if args.resume:
            start = (
                f"resuming from {r.resumed_from.name}, epoch {r.epoch}"
                if r.resumed_from
                else "no checkpoint yet: starting from epoch 0"
                if r.resumed
                else "no run there yet: starting it"
            )
            print(f"--resume: {r.out}: {start}" if len(trainer.records) > 1 else f"--resume: {start}", flush=True)
    precision = f" ({trainer.precision} updates{', ' + trainer.precision_reason if cfg.precision == 'auto' else ''})"
    folders = ", ".join(str(r.out) for r in trainer.records)
    buffers = sum(r.buffer.nbytes for r in trainer.records) / 2**20
    print(
        f"{'run folder' if len(trainer.records) == 1 else 'seed-batched runs'}: {folders}  ({cfg.algo} on {cfg.env}, "
        f"{cfg.steps:,} env steps{' each' if len(trainer.records) > 1 else ''}, device {trainer.device}{precision}, "
        f"replay buffer{'s' if len(trainer.records) > 1 else ''} {buffers:.0f} MiB)",
        flush=True,
    )
