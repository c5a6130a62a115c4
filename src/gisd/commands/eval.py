"""`gisd eval RUN`: coverage, skill and φ plots (and optionally orbit consistency, a video) of a trained run."""

from __future__ import annotations

import json
from pathlib import Path

from gisd.commands.argtypes import positive_int as _positive_int
from gisd.commands.argtypes import seed as _seed
from gisd.commands.train import add_tracking_options, check_tracking_options
from gisd.errors import UserError


def register(sub) -> None:
    p = sub.add_parser(
        "eval",
        help="evaluate a run's newest checkpoint: coverage, skill and φ plots, orbit consistency",
        description="Roll out skills of a run's newest checkpoint (deterministic actions, z uniform on "
        "the sphere) and write skills.png, phi.png and eval.json into RUN/eval/.",
    )
    p.add_argument("run", type=Path, metavar="RUN", help="run folder (config.json and ckpt_<epoch>.pt)")
    p.add_argument(
        "--skills",
        type=_positive_int,
        help="trajectories, one skill each (default 48, METRA's); with --render the video's tiles (default 9)",
    )
    p.add_argument("--seed", type=_seed, help="evaluation seed (default: the run's, as the trainer evaluates)")
    p.add_argument("--env", help="evaluate in another environment with the same spaces (default: the run's)")
    p.add_argument("--json", action="store_true", help="print eval.json instead of a summary")
    p.add_argument("--video", action="store_true", help="also write video.gif of the (x, y) trajectories")
    p.add_argument(
        "--render",
        action="store_true",
        help="instead, render the robot itself: skills.mp4 and skills.gif, a labelled grid of skills spread over "
        "the skill space (MuJoCo's renderer, headless; a point mass's 2-D picture), and render.json",
    )
    p.add_argument("--size", type=_positive_int, default=256, help="pixels of each --render tile (default 256)")
    add_tracking_options(p, "also log the --render video to this tracker, in the run's tracked run where it has one")
    p.add_argument(
        "--orbit",
        action="store_true",
        help="also measure skill orbit consistency, rollouts of (g·s₀, g·z) against g·(rollout of "
        "(s₀, z)), and the asymmetry of the skill set, its trajectories against their image under g; with "
        "--render (GISD), render one skill z and its images g·z side by side",
    )
    p.add_argument("--horizon", type=_positive_int, help="steps compared by --orbit (default: the whole episode)")
    p.add_argument("--orbit-skills", type=_positive_int, default=8, help="skills compared by --orbit")
    p.add_argument("--out", type=Path, help="output folder (default RUN/eval)")
    p.add_argument("--device", default="cpu", help="cpu (default), auto, cuda, cuda:N")
    p.set_defaults(handler=run)


def run(args) -> int:
    from gisd.evaluation.evaluate import evaluate_run

    if args.horizon is not None and not args.orbit:
        raise UserError("--horizon is an option of --orbit")
    check_tracking_options(args)
    if args.render:
        return render(args)
    if args.size != 256 or args.track is not None:
        raise UserError(f"{'--size' if args.size != 256 else '--track'} is an option of --render")
    result = evaluate_run(
        args.run,
        skills=48 if args.skills is None else args.skills,
        seed=args.seed,
        env_name=args.env,
        video=args.video,
        orbit=args.orbit,
        horizon=args.horizon,
        orbit_skills=args.orbit_skills,
        out_dir=args.out,
        device=args.device,
    )
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(summary(result))
    return 0


def render(args) -> int:
    from gisd.evaluation.render import DEFAULT_SKILLS, render_skills

    if args.video or args.horizon is not None:
        raise UserError("--render makes its own video; --video and --horizon belong to the evaluation without it")
    if args.orbit and args.skills is not None:
        raise UserError("--render --orbit renders one skill and its images g·z; --skills does not apply")
    given = {k: getattr(args, k) for k in ("size", "orbit", "seed", "device")}
    skills = DEFAULT_SKILLS if args.skills is None else args.skills
    result = render_skills(args.run, skills=skills, env_name=args.env, out_dir=args.out, **given)
    if args.track is not None:
        from gisd.runs.trackers import tracking

        video = result["files"].get("video", result["files"]["gif"])
        with tracking(args.track, args.run, args.project, args.entity) as tracked:
            tracked.log_media("skills_video", Path(result["out"]) / video)
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    what = "one skill and its images g·z" if args.orbit else f"{len(result['skills'])} skills"
    print(
        f"{args.run}: {what} on {result['env']}, {result['frames']} frames of {result['size']} px tiles rendered "
        f"in {result['seconds']:g} s; files in {result['out']}: {', '.join(result['files'].values())}"
    )
    if "note" in result:
        print(f"note: {result['note']}")
    return 0


def summary(r: dict) -> str:
    method = r["algo"] if r["policy"] is None else f"{r['algo']} ({r['policy']} policy)"
    lines = [
        f"{r['run']}: {method} on {r['env']}, {r['checkpoint']} (epoch {r['epoch']}, {r['env_steps']:,} env steps)"
    ]
    cov = f"coverage: {r['coverage']} cells"
    if r["coverage_frac"] is not None:
        x0, x1, y0, y1 = r["coverage_region"]
        cov += f", {100 * r['coverage_frac']:.1f}% of [{x0:g}, {x1:g}]×[{y0:g}, {y1:g}]"
    lines.append(f"{cov}  ({r['skills']} skills, deterministic, seeds {r['seed']['skills']}/{r['seed']['start']})")
    o = r.get("orbit")
    if o is not None and not o.get("defined", True):
        lines.append(f"orbit: undefined ({o['reason']})")
    elif o is not None:
        xy = f", (x, y) {o['orbit_error_xy']:.2g}" if o.get("orbit_error_xy") is not None else ""
        lines.append(
            f"orbit ({o['group']}, {o['skills']} skills): error {o['orbit_error']:.2g} (scaled state{xy}) at step "
            f"{o['summary_step']} of horizon {o['horizon']}; max {o['orbit_error_max']:.2g}; "
            f"chaos horizon {o['chaos_horizon']}"
        )
    if o is not None and o.get("set_asymmetry_cells") is not None:
        lines.append(
            f"skill set ({o['set_skills']} skills) against its image under every g ≠ e: cells "
            f"{o['set_asymmetry_cells']:.2g} (1 − IoU), trajectories {o['set_asymmetry_trajectories']:.2g} "
            f"(chamfer / extent)"
        )
    lines.append(f"files in {r['out']}: " + ", ".join(r["files"].values()))
    return "\n".join(lines)
