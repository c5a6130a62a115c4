"""`gisd report DIR`: a Markdown comparison of every run folder under DIR (DIR/report.md)."""

from __future__ import annotations

from pathlib import Path

from gisd.errors import UserError


def register(sub) -> None:
    p = sub.add_parser("report", help="compare the runs under a folder: DIR/report.md with tables and curves",
                       description="Find every run folder (config.json + metrics.csv) under DIR, group the runs by "
                                   "environment and method, and write DIR/report.md with mean ± standard error over "
                                   "seeds, coverage curves (DIR/report/*.png, *.csv) and orbit errors.")
    p.add_argument("dir", type=Path, metavar="DIR", help="folder holding run folders (searched recursively)")
    p.add_argument("--levels", help="coverage levels in cells for 'env steps to reach', e.g. 100,300 "
                                    "(default: 50%% and 90%% of the best final coverage per environment)")
    p.add_argument("--out", type=Path, help="where report.md and report/ go (default DIR)")
    p.add_argument("--eval", action="store_true",
                   help="first run `gisd eval --orbit` on runs that have no eval/orbit.json (slow on MuJoCo)")
    p.set_defaults(handler=run)


def parse_levels(text: str | None) -> list[float] | None:
    if text is None:
        return None
    try:
        levels = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UserError(f"--levels expects numbers separated by commas, got {text!r}") from None
    if not levels or any(v <= 0 for v in levels):
        raise UserError(f"--levels expects positive coverage levels, got {text!r}")
    return sorted(levels)


def run(args) -> int:
    from gisd.evaluation.report import write_report

    path = write_report(args.dir, out=args.out, levels=parse_levels(args.levels), evaluate=args.eval)
    print(f"report: {path}")
    return 0
