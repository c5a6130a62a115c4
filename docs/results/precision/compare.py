"""bf16 against fp32 updates, from the runs of precision.sh: compare.md and curves.png in DIR.

    python docs/results/precision/compare.py DIR

DIR holds maze-gisd-fp32/seed<N>, maze-gisd-bf16/seed<N>, maze-metra-…, ant-metra-fp32 and ant-metra-bf16 (any
that exist). For each maze method: each seed's final coverage and area under its coverage curve (AUC, in
cells), the mean over seeds with its 95 % percentile-bootstrap interval, the bf16 − fp32 difference of means
with its unpaired bootstrap interval, and the exact two-sided permutation test of that difference (the test
fixed in README.md before the runs were made). The Ant's single seed of each is shown, not tested.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from gisd.evaluation import plots
from gisd.evaluation import statistics as st
from gisd.evaluation.report_runs import metric_series
from gisd.evaluation.report_seeds import aggregate_curves


def seed_dirs(folder: Path) -> list[Path]:
    """A batch's seed folders, or the folder itself for a single run."""
    seeds = sorted(p for p in folder.glob("seed*") if (p / "metrics.csv").is_file())
    return seeds or ([folder] if (folder / "metrics.csv").is_file() else [])


def numbers(run: Path) -> tuple[float, float]:
    x, y = metric_series(run, "coverage")
    return float(y[-1]), st.area_under_curve(x, y)


def interval(iv) -> str:
    return "–" if iv is None else f"[{iv[0]:.4g}, {iv[1]:.4g}]"


def main(root: Path) -> None:
    md = [
        "# bf16 against fp32 updates (compare.py)",
        "",
        "| runs | precision | seeds | final coverage by seed | mean final [95 % CI] | mean AUC [95 % CI] |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    tests = []
    curves = {}
    for part in ("maze-gisd", "maze-metra", "ant-metra"):
        got = {p: seed_dirs(root / f"{part}-{p}") for p in ("fp32", "bf16")}
        if not all(got.values()):
            continue
        values = {p: np.array([numbers(r) for r in runs]) for p, runs in got.items()}
        for p, v in values.items():
            finals = ", ".join(f"{f:.0f}" for f in v[:, 0])
            md.append(
                f"| {part} | {p} | {len(v)} | {finals} | {v[:, 0].mean():.4g} {interval(st.bootstrap_interval(v[:, 0]))}"
                f" | {v[:, 1].mean():.4g} {interval(st.bootstrap_interval(v[:, 1]))} |"
            )
            curves.update(aggregate_curves(got[p], label=lambda cfg, name=f"{part} {p}": name))
        if min(len(v) for v in values.values()) >= 2:
            for j, measure in enumerate(("final coverage", "AUC")):
                a, b = values["bf16"][:, j], values["fp32"][:, j]
                test = st.permutation_test(a, b)
                tests.append((part, measure, a.mean() - b.mean(), st.difference_interval(a, b), test))
    md += [
        "",
        "bf16 − fp32, difference of means over seeds, its unpaired bootstrap interval, and the exact two-sided",
        "permutation test (twice the smaller tail over every split of the pooled seeds; its floor is the smallest",
        "p it can give).",
        "",
        "| runs | measure | bf16 − fp32 | 95 % CI | p | test | floor |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for part, measure, diff, iv, test in tests:
        md.append(
            f"| {part} | {measure} | {diff:.4g} | {interval(iv)} | {test.p:.2g}{' (the floor)' if test.at_floor else ''}"
            f" | {test.kind} | {test.floor:.2g} |"
        )
    (root / "compare.md").write_text("\n".join(md) + "\n")
    maze = {k: v for k, v in curves.items() if k.startswith("maze")}
    if maze:
        plots.plot_curves(
            maze,
            root / "curves_maze.png",
            xlabel="env steps",
            ylabel="coverage (cells)",
            title="maze, mean ± SE over seeds",
        )
    ant = {k: v for k, v in curves.items() if k.startswith("ant")}
    if ant:
        plots.plot_curves(
            ant, root / "curves_ant.png", xlabel="env steps", ylabel="coverage (cells)", title="ant-cpu-metra, seed 1"
        )
    print("\n".join(md))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    main(Path(sys.argv[1]))
