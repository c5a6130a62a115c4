"""`gisd baseline`: the reference coverages of an environment, the levels a trained skill set must beat."""

from __future__ import annotations

import json

from gisd.commands.argtypes import positive_int as _positive_int
from gisd.commands.argtypes import seed as _seed


def register(sub) -> None:
    p = sub.add_parser(
        "baseline",
        help="coverage of random actions and of straight-line skills (and the maze's scripted skills)",
        description="Roll out skills that learnt nothing, as trained skills are evaluated (one episode "
        "each from the resets): uniformly random actions, and straight-line open-loop "
        "skills (action = z, z uniform on the unit circle; 2-D action spaces only). Prints "
        "mean ± std over draws of the visited cells and the fraction of the coverage region; "
        "where the environment declares them, also the fraction of its free cells, the "
        "dead ends reached and its scripted skill set.",
    )
    p.add_argument("--env", required=True, help="environment short name or gisd/ id (arena, maze, ant, …)")
    p.add_argument("--skills", type=_positive_int, default=48, help="trajectories per draw (METRA: 48)")
    p.add_argument(
        "--draws", type=_positive_int, default=10, help="independent draws of the skills and starts (default 10)"
    )
    p.add_argument("--seed", type=_seed, default=0, help="seed of the draws (default 0)")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.set_defaults(handler=run)


def run(args) -> int:
    from gisd.envs import declared
    from gisd.evaluation.baselines import reference_coverage, scripted_coverage

    refs = reference_coverage(args.env, skills=args.skills, draws=args.draws, seed=args.seed)
    if declared(args.env, "scripted_waypoints") is not None:
        refs["scripted"] = scripted_coverage(args.env, seed=args.seed)
    if args.json:
        print(json.dumps({"env": args.env, "seed": args.seed, "references": refs}, indent=1))
        return 0
    region = declared(args.env, "coverage_region")
    print(
        f"{args.env}: {args.skills} trajectories a draw, {args.draws} draw{'s' * (args.draws > 1)} from seed {args.seed}; "
        "mean ± std over draws"
    )
    for name, r in refs.items():
        print(f"  {name + ':':<15} " + ", ".join(_measures(r, region)))
    if "straight-line" not in refs:
        print(f"  {'straight-line:':<15} undefined: the action space is not 2-D")
    return 0


def _measures(r: dict, region) -> list[str]:
    """['277 ± 18 cells', '3.1 ± 0.2 % of [-47, 47]²', '4.0 ± 0.3 % of the 5,404 free cells', 'dead ends reached 0 ± 0 of 32'],
    as far as they are defined; one draw (the scripted skills) has no ±."""

    def spread(key: str, fmt: str, scale: float = 1.0) -> str:
        text = fmt.format(scale * r[f"{key}mean"])
        return text + (f" ± {fmt.format(scale * r[f'{key}std'])}" if r["draws"] > 1 else "")

    out = [spread("", "{:,.0f}") + " cells" + ("" if r["draws"] > 1 else f" ({r['skills']} skills)")]
    if r["frac_mean"] is not None:
        x0, x1, y0, y1 = region
        square = f"[{x0:g}, {x1:g}]²" if (x0, x1) == (y0, y1) else f"[{x0:g}, {x1:g}]×[{y0:g}, {y1:g}]"
        out.append(f"{spread('frac_', '{:.1f}', 100)} % of {square}")
    if r["free_frac_mean"] is not None:
        out.append(f"{spread('free_frac_', '{:.1f}', 100)} % of the {r['free_cells']:,} free cells")
    if r["dead_ends_mean"] is not None:
        out.append(f"dead ends reached {spread('dead_ends_', '{:.3g}')} of {r['dead_ends_total']}")
    return out
