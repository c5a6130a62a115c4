"""`gisd downstream`: train a high-level policy over a skill run's frozen skills on a goal-reaching task.

The run checkpoints as it goes and on SIGINT/SIGTERM (exit code 130/143); `--resume` continues it from its
last usable checkpoint, with the options of its saved config, and refuses a folder made with another config."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from gisd.commands.argtypes import positive_int as _positive_int
from gisd.commands.argtypes import seed as _seed
from gisd.commands.train import add_tracking_options, check_tracking_options, parse_override
from gisd.errors import UserError

QUADRANT_CHOICES = {"all": 0, "one": 1, "1": 1, "2": 2, "3": 3, "4": 4}


def register(sub) -> None:
    from gisd.downstream.tasks import TASKS

    p = sub.add_parser(
        "downstream",
        help="train a high-level SAC that picks a skill every K steps (METRA's downstream protocol)",
        description="Train a high-level policy π^h(z | s, goal) over the frozen skill policy of RUN; "
        "equivariant over GISD skills, plain SAC over METRA's. Writes config.json, metrics.csv, "
        "tb/ and checkpoints ckpt_<epoch>.pt (every checkpoint_every epochs, at the end, and "
        "on SIGINT/SIGTERM, after which it exits with 130/143) into --out, and at the end "
        "highlevel.pt, transfer.json (per-quadrant returns beside a random-skill and a "
        "stand-still reference on the same episodes, with permutation tests) and "
        "returns.png. --resume continues a run from its last checkpoint exactly as if "
        "it had not stopped.",
    )
    p.add_argument("run", type=Path, metavar="RUN", help="a skill run folder made by `gisd train`")
    p.add_argument(
        "--task",
        required=True,
        choices=list(TASKS),
        help="ant-multigoal (needs ant skills), quadruped-goal (quadruped skills) or quadruped-state-goal "
        "(quadruped-state skills)",
    )
    p.add_argument("--out", type=Path, required=True, help="folder for the downstream run")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its last usable checkpoint (starts it if --out holds no run "
        "yet); options left out come from its config.json, and only --steps, --device, "
        "--no-progress and torch_threads may differ from it",
    )
    add_training_options(p)
    p.set_defaults(handler=run)


def add_training_options(p) -> None:
    """The options that set the downstream config's fields."""
    from gisd.downstream.run import HIGH_LEVELS

    p.add_argument("--steps", type=_positive_int, help="low-level environment steps of training (default 100,000)")
    p.add_argument("--k", type=_positive_int, help="low-level steps per high-level step (default 25)")
    p.add_argument("--seed", type=_seed)
    p.add_argument(
        "--goal-quadrant",
        "--quadrants",
        dest="goal_quadrant",
        choices=list(QUADRANT_CHOICES),
        help="train on goals in one quadrant around the start (1: x > 0, y > 0; 'one' = 1) or everywhere "
        "('all', the default); transfer.json evaluates every quadrant either way",
    )
    p.add_argument(
        "--high-level",
        dest="high_level",
        choices=HIGH_LEVELS,
        help="auto (default): equivariant over equivariant GISD skills, plain SAC otherwise",
    )
    p.add_argument("--device", help="auto (default), cpu, cuda, cuda:N")
    p.add_argument(
        "--fourier-figure",
        action="store_true",
        help="also draw fourier_skills.png, and measure the skills for 64 mirrored goal pairs "
        "(fourier_pairs.png, fourier_pairs.json) (GISD skills only)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        nargs="+",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override any downstream config field (e.g. hidden=512,512 lr=1e-4 num_envs=4 checkpoint_every=5)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_tracking_options(p)


def resolve_config(args):
    """The defaults (on --resume: the run's saved config, where --out holds one), then the explicit options."""
    from gisd.downstream.run import DownstreamConfig

    saved = args.out / "config.json"
    if args.resume and saved.is_file():
        try:
            base = DownstreamConfig.load(saved)
        except UserError as exc:
            raise UserError(f"--resume: {args.out} holds no downstream run: {exc}") from None
    else:
        base = DownstreamConfig()
    cfg = dataclasses.replace(base, run=str(args.run.resolve()), task=args.task)
    changes = {
        k: getattr(args, k) for k in ("steps", "k", "seed", "device", "high_level") if getattr(args, k) is not None
    }
    if args.goal_quadrant is not None:
        changes["goal_quadrant"] = QUADRANT_CHOICES[args.goal_quadrant]
    for item in args.overrides:
        key, value = parse_override(cfg, item)
        changes[key] = value
    changes["progress"] = not args.no_progress and sys.stderr.isatty()
    cfg = dataclasses.replace(cfg, **changes)
    cfg.validate()
    return cfg


def run(args) -> int:
    import torch

    from gisd.downstream.run import Downstream
    from gisd.runs.loop import STOP_EXIT_CODES
    from gisd.runs.trackers import tracking

    check_tracking_options(args)
    cfg = resolve_config(args)
    torch.set_num_threads(cfg.torch_threads)
    with Downstream(cfg, args.out, resume=args.resume) as ds:
        if args.fourier_figure and ds.skills.space is None:
            raise UserError(f"--fourier-figure needs GISD skills; {args.run} is a {ds.skills.config.algo} run")
        print_start(args, ds)
        with tracking(args.track, args.out, args.project, args.entity) as tracked:
            last = ds.run()[cfg.seed]
            if ds.stopped_by:
                print(
                    f"stopped by {ds.stopped_by} at epoch {ds.record.epoch}, checkpoint written; continue with --resume",
                    flush=True,
                )
                return STOP_EXIT_CODES.get(ds.stopped_by, 1)
            print(
                f"done: {ds.record.env_steps:,} env steps, return {last.get('return', float('nan')):.1f} (last epoch), "
                f"deterministic {last.get('eval_return', float('nan')):.1f}; metrics {args.out / 'metrics.csv'}",
                flush=True,
            )
            print_transfer(args, ds)
            if tracked is not None:  # the returns figure is drawn once, after training
                tracked.log_media("returns", args.out / "returns.png")
    return 0


def print_start(args, ds) -> None:
    """Where the run starts (on --resume: from which checkpoint) and what it trains."""
    cfg, r = ds.cfg, ds.record
    if args.resume:
        start = (
            f"resuming from {r.resumed_from.name}, epoch {r.epoch} of {ds.total_epochs}"
            if r.resumed_from
            else "no checkpoint yet: starting from epoch 0"
            if r.resumed
            else "no run there yet: starting it"
        )
        print(f"--resume: {start}", flush=True)
    print(
        f"downstream folder: {args.out}  ({cfg.task} over {ds.skills.config.algo} skills of {args.run}, epoch "
        f"{ds.skills.epoch}; {'equivariant' if ds.equivariant else 'plain'} high-level SAC, K = {cfg.k}, goals "
        f"{'everywhere' if not cfg.goal_quadrant else f'in quadrant {cfg.goal_quadrant}'}, {cfg.steps:,} steps, "
        f"device {ds.device})",
        flush=True,
    )


def print_transfer(args, ds) -> None:
    """The final evaluation (transfer.json), the returns figure and, with --fourier-figure, the skill figures."""
    from gisd.downstream.returns_figure import returns_figure

    result = ds.transfer()
    per = ", ".join(f"{q}: {v['return']:.1f} ± {v['stderr']:.1f}" for q, v in result["quadrants"].items())
    print(
        f"transfer (trained on {result['trained_on']}; mean return ± s.e. over {result['episodes']} episodes): {per}"
        f"; {args.out / 'transfer.json'}",
        flush=True,
    )
    print(f"references on the same episodes ({result['trained_on']}): {reference_line(result)}", flush=True)
    print(f"returns figure: {returns_figure(ds, result)}", flush=True)
    if not args.fourier_figure:
        return
    from gisd.downstream.figures import fourier_skill_figure, goal_pair_figure

    print(f"Fourier-skill figure: {fourier_skill_figure(ds)}", flush=True)
    path, pairs = goal_pair_figure(ds)
    m, u = pairs["mirrored"], pairs["unrelated"]
    print(
        f"skills for {pairs['pairs']} goal pairs (goal, g·goal), mean |z(g·goal) − ρ(g)z(goal)|: invariant "
        f"{_number(m['invariant'])} (unrelated pairs {_number(u['invariant'])}), equivariant "
        f"{_number(m['equivariant'])} (unrelated {_number(u['equivariant'])}); {path}",
        flush=True,
    )


def reference_line(result: dict) -> str:
    """The policy's return on its training goals beside its references', and the permutation tests, as one line."""
    q = result["quadrants"][result["trained_on"]]
    parts = [
        f"policy {q['return']:.1f}",
        f"random skill {q['random_skill']['return']:.1f}",
        f"stand still {q['stand_still']['return']:.1f}",
        f"p (policy vs random skill) {_number(q['p_vs_random_skill'])}",
    ]
    test = result.get("orbit_test")
    if test and test["p_value"] is not None:
        parts.append(
            f"orbit images {test['images']} {test['return_images']:.1f} vs quadrant {test['trained']} "
            f"{test['return_trained']:.1f}: p {_number(test['p_value'])}"
        )
    return ", ".join(parts)


def _number(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"
