"""`gisd find-symmetry`: propose a MuJoCo robot's symmetries from its model, prove them by simulation, name the
group and write its declaration."""

from __future__ import annotations

import json
import os

from gisd.commands.argtypes import positive_int, seed
from gisd.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "find-symmetry",
        help="find a MuJoCo robot's symmetry group from its model, prove it by simulation, write its declaration",
        description=(
            "Propose the turns and vertical mirrors of the ground plane that carry the robot's kinematic tree onto "
            "itself, derive their maps on qpos, qvel, actuators and observations, check each by simulation as "
            "check-symmetry does, close the passing ones under composition and name the group (C_N, D_N). "
            "Failing candidates are reported with their largest error and where it is."
        ),
    )
    p.add_argument("--env", required=True, help="environment short name, a Gymnasium id, or package.module:Class")
    p.add_argument("--json", action="store_true", help="print the finding as JSON")
    p.add_argument("--write", metavar="FILE", help="write the declaration module (FILE.py) for the group found")
    p.add_argument("--force", action="store_true", help="let --write replace an existing file")
    p.add_argument("--samples", type=positive_int, default=32, help="transitions per candidate (default 32)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the rollouts and resets (default 0)")
    p.add_argument("--tol", type=float, default=1e-6, help="largest accepted error (default 1e-6)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from gisd.envs import env_id, make
    from gisd.envs.discovery import declared_base, find_symmetry

    if not 0 < args.tol < float("inf"):
        raise UserError(f"--tol must be a finite number > 0, got {args.tol}")
    if args.write is not None:
        if not args.write.endswith(".py"):
            raise UserError(f"--write {args.write!r}: the declaration is a Python module, FILE.py")
        if os.path.exists(args.write) and not args.force:
            raise UserError(f"--write {args.write!r} exists; pass --force to replace it")
    try:
        env = make(env_id(args.env))
    except ImportError as exc:
        raise UserError(f"environment {args.env!r} cannot be built: {exc}") from None
    try:
        finding = find_symmetry(env, samples=args.samples, seed=args.seed, tol=args.tol)
        base, mixin = declared_base(env)
        horizon = int(getattr(env.spec, "max_episode_steps", None) or 1000)
    finally:
        env.close()
    written = None
    if args.write is not None and finding.group is not None and finding.group.order > 1:
        with open(args.write, "w") as f:
            f.write(finding.module(base, mixin, horizon))
        stem = os.path.splitext(os.path.basename(args.write))[0]
        written = f"{stem}:{base.__name__}{finding.group.name}"
    if args.json:
        print(json.dumps(finding.to_dict() | {"written": written}, indent=2))
    else:
        print(finding.format())
        if written:
            print(f"\nwrote {args.write}: gisd check-symmetry --env {written}")
        elif args.write is not None:
            print(f"\nnothing written to {args.write}: no symmetry beyond the identity")
    return 0
