"""`gisd report DIR`: a Markdown comparison of every run folder under DIR (DIR/report.md)."""

from __future__ import annotations

from pathlib import Path

from gisd.errors import UserError


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="compare the runs under a folder: DIR/report.md with tables and curves",
        description="Find every run folder (config.json + metrics.csv) under DIR, group the runs by "
        "environment and method, and write DIR/report.md: per-seed final coverage, mean and "
        "interquartile mean with 95%% bootstrap intervals, the area under the coverage curve, "
        "env steps to reach coverage levels, orbit errors and skill-set asymmetry, "
        "permutation tests of GISD against METRA, and coverage curves (DIR/report/*.png, "
        "*.csv) with reference lines for a random policy and straight-line skills.",
    )
    p.add_argument("dir", type=Path, metavar="DIR", help="folder holding run folders (searched recursively)")
    p.add_argument(
        "--levels",
        help="coverage levels for 'env steps to reach', in cells or as multiples of a reference's "
        "coverage, e.g. 100,300 or 2xrandom,4xrandom (references: random, straight-line, "
        "constant-action; default: 1, 1.5 and 2 times the straight-line skills' coverage per "
        "environment, where there are none 2 and 4 times the random policy's, and without "
        "references 50%% and 90%% of the best final coverage)",
    )
    p.add_argument("--out", type=Path, help="where report.md and report/ go (default DIR)")
    p.add_argument(
        "--eval",
        action="store_true",
        help="first run `gisd eval --orbit` on runs whose eval/orbit.json is missing or has no skill-set "
        "asymmetry (slow on MuJoCo)",
    )
    p.add_argument(
        "--no-references",
        dest="references",
        action="store_false",
        help="skip the reference coverages of a random policy and of straight-line skills",
    )
    p.set_defaults(handler=run)


def parse_levels(text: str | None) -> list | None:
    """The `Level`s of a comma-separated --levels, or None."""
    if text is None:
        return None
    from gisd.evaluation.report_references import parse_level

    levels = [parse_level(v) for v in text.split(",") if v.strip()]
    if not levels:
        raise UserError(f"--levels expects coverage levels separated by commas, got {text!r}")
    return levels


def run(args) -> int:
    from gisd.evaluation.report import write_report

    path = write_report(
        args.dir, out=args.out, levels=parse_levels(args.levels), evaluate=args.eval, references=args.references
    )
    print(f"report: {path}")
    return 0
