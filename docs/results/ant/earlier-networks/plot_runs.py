"""One column of the runs' metrics.csv files against env steps (one seed each: no error band).

    python docs/results/ant/plot_runs.py RUN_DIR [RUN_DIR ...] --out coverage.png
    python docs/results/ant/plot_runs.py RUN_DIR ... --metrics downstream-multigoal/metrics.csv --column return --out downstream_multigoal.png
"""

import argparse
import csv
from pathlib import Path

import numpy as np

from gisd.evaluation.plots import plot_curves


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--metrics", default="metrics.csv", help="the CSV inside each run folder")
    p.add_argument("--column", default="coverage")
    p.add_argument("--ylabel", help="(default: the column's name)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    curves = {}
    for run in args.runs:
        with open(run / args.metrics, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get(args.column)]
        x = np.array([float(r["env_steps"]) for r in rows])
        y = np.array([float(r[args.column]) for r in rows])
        curves[run.name] = (x, y, np.zeros_like(y))
    ylabel = args.ylabel or ("coverage (cells of 48 skills)" if args.column == "coverage" else args.column)
    plot_curves(curves, args.out, "env steps", ylabel, f"Ant, one seed each: {args.metrics}")


if __name__ == "__main__":
    main()
