"""`gisd check-symmetry`: measure how exactly an environment's declared symmetry holds."""

from __future__ import annotations

import json

from gisd.commands.train import _seed
from gisd.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check-symmetry",
        help="test an environment's declared symmetry (equivariant steps, observations, invariant resets)",
        description=(
            "For every group element g, compare one step from (g·s, g·a) with g applied to one step from (s, a), "
            "obs(g·s) with g·obs(s), and the reset distribution with its image under g. Prints max and median "
            "errors per element and per index group; exits 0 within tolerance, 1 otherwise."
        ),
    )
    p.add_argument(
        "--env",
        required=True,
        help="environment short name (e.g. ant, ant-multigoal), a Gymnasium id, or package.module:Class",
    )
    p.add_argument("--samples", type=int, default=64, help="transitions to test (default 64)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the rollouts, actions and resets (default 0)")
    p.add_argument("--tol", type=float, default=1e-6, help="largest accepted state/observation error (default 1e-6)")
    p.add_argument(
        "--reset-samples",
        type=int,
        default=1000,
        help="resets for the reset-invariance test; 0 skips it (default 1000)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(handler=run)


def run(args) -> int:
    from gisd.envs import env_id, make
    from gisd.envs.checker import check_symmetry

    if args.samples < 1:
        raise UserError(f"--samples must be >= 1, got {args.samples}")
    if args.reset_samples < 0:
        raise UserError(f"--reset-samples must be >= 0 (0 skips the reset test), got {args.reset_samples}")
    if not 0 <= args.tol < float("inf"):
        raise UserError(f"--tol must be a finite number >= 0, got {args.tol}")
    name = env_id(args.env)  # unknown names: ValueError listing the valid ones
    try:
        env = make(name)
    except ImportError as exc:
        raise UserError(f"environment {args.env!r} is registered but cannot be built: {exc}") from None
    try:
        report = check_symmetry(
            env, samples=args.samples, seed=args.seed, tol=args.tol, reset_samples=args.reset_samples
        )
    finally:
        env.close()
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(report.format())
    return 0 if report.ok else 1
