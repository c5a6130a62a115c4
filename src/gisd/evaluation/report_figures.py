"""The figures of a report, with the Markdown that shows them: coverage curves (mean ± standard error over
seeds, reference coverages as lines), the seeds' mean orbit error, and each method's skills."""

from __future__ import annotations

from pathlib import Path

from gisd.evaluation.evaluate import EVAL_DIR
from gisd.evaluation.report_format import REPORT_DIR, link, relative
from gisd.evaluation.report_references import REFERENCE_NAMES
from gisd.evaluation.report_runs import metric_series, read_orbit
from gisd.evaluation.report_seeds import aggregate_curves, mean_orbit, write_curves_csv


def curve_figures(env: str, groups: dict[str, list[Path]], refs: dict | None, figures: Path) -> list[str]:
    from gisd.evaluation import plots

    md, single = [], set()
    for column, ylabel, ref_key in (
        ("coverage", "coverage (cells)", "mean"),
        ("coverage_frac", "coverage (fraction of region)", "frac_mean"),
    ):
        curves = aggregate_curves([r for rs in groups.values() for r in rs], column)
        if not curves:
            continue
        seeds = {k: sum(len(metric_series(r, column)[0]) > 0 for r in groups[k]) for k in curves}
        single |= {k for k, n in seeds.items() if n == 1}
        # one seed has no spread to shade: its band would claim a precision it does not have
        curves = {k: (x, m, se if seeds[k] > 1 else None) for k, (x, m, se) in curves.items()}
        lines = {
            REFERENCE_NAMES.get(k, k): float(r[ref_key]) for k, r in (refs or {}).items() if r.get(ref_key) is not None
        }
        stem = f"{column}_{env}"
        plots.plot_curves(
            {k + (" (1 seed, no band)" if seeds[k] == 1 else ""): c for k, c in curves.items()},
            figures / f"{stem}.png",
            xlabel="env steps",
            ylabel=ylabel,
            references=lines,
            title=f"{env}: {ylabel}, mean ± SE over seeds",
        )
        write_curves_csv(curves, figures / f"{stem}.csv", column, seeds)
        md += [
            f"![{ylabel} on {env}]({REPORT_DIR}/{stem}.png)",
            "",
            f"Data: [{REPORT_DIR}/{stem}.csv]({REPORT_DIR}/{stem}.csv)",
            "",
        ]
    if md:
        md += [
            "Shaded: ± standard error over seeds (SE = std/√n)"
            + "".join(f"; {k}: 1 seed: no interval, no band" for k in sorted(single))
            + ("; dashed and dotted lines: the reference coverages" if refs else "")
            + ".",
            "",
        ]
    return md


def orbit_figure(env: str, groups: dict[str, list[Path]], figures: Path) -> list[str]:
    from gisd.evaluation import plots

    mean_orbits = {name: mean_orbit([read_orbit(r) for r in rs]) for name, rs in groups.items()}
    mean_orbits = {k: v for k, v in mean_orbits.items() if v is not None}
    if not mean_orbits:
        return []
    plots.plot_orbit_errors(
        mean_orbits, figures / f"orbit_{env}.png", title=f"{env}: skill orbit consistency, mean over seeds"
    )
    return [
        f"![orbit consistency on {env}]({REPORT_DIR}/orbit_{env}.png)",
        "",
        "Orbit error: rollouts of (g·s₀, g·z) against g·(rollout of (s₀, z)), every g ≠ e, state scaled by "
        "its spread, read at the last step before a 1e-10 perturbation of s₀ grows past 1e-3 (the chaos "
        "horizon) or at the horizon; 0 up to rounding for an exactly equivariant policy.",
        "",
    ]


def skill_figures(groups: dict[str, list[Path]], root: Path, out: Path) -> list[str]:
    md = ["Skills (first seed of each method):", ""]
    for name, rs in groups.items():
        png = next((p for p in (rs[0] / EVAL_DIR / "skills.png", rs[0] / "skills.png") if p.is_file()), None)
        if png is not None:
            md += [f"![{name}]({link(png, out)})", f"*{name}: {relative(rs[0], root)}*", ""]
    return md
