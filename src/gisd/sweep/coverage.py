"""The sweep's figure, the paper's coverage figure: coverage (cells) against environment steps, mean ±
standard error over seeds, one curve per method, in OUT/coverage.png and OUT/coverage.csv."""

from __future__ import annotations

import csv
import io
from pathlib import Path


def write_coverage(runs: list[Path], out, title: str = "") -> tuple[Path, Path] | None:
    """OUT/coverage.csv (label, env_steps, mean, se, n) and OUT/coverage.png: coverage against env steps,
    mean ± standard error over the seeds of each method; None when no run has logged coverage."""
    from gisd.evaluation.plots import plot_curves
    from gisd.evaluation.report import aggregate_curves, group_runs
    from gisd.runs.checkpoint import atomic_write_text

    out = Path(out)
    curves, seeds = {}, {}
    for group in group_runs(runs).values():
        for name, curve in aggregate_curves(group, column="coverage").items():
            curves[name], seeds[name] = curve, len(group)
    if not curves:
        return None
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["label", "env_steps", "mean", "se", "n"])
    for name, (x, mean, se) in curves.items():
        for xi, m, s in zip(x, mean, se):
            w.writerow([name, int(xi), f"{m:.6g}", f"{s:.6g}", seeds[name]])
    csv_path, png_path = out / "coverage.csv", out / "coverage.png"
    atomic_write_text(csv_path, buf.getvalue())
    plot_curves(
        {f"{name} ({seeds[name]} seeds)": c for name, c in curves.items()},
        png_path,
        xlabel="environment steps",
        ylabel="coverage (cells)",
        title=title or "coverage, mean ± standard error over seeds",
    )
    return csv_path, png_path
