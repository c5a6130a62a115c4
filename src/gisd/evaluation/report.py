"""Comparing runs: per-seed numbers, statistics over seeds and a Markdown report of every method.

A run folder is a folder with config.json and metrics.csv. Runs are grouped by method, (env, algo) for
METRA and (env, algo, policy) for GISD. For each environment the report gives every method's final
coverage per seed, its mean and interquartile mean (IQM) with 95 % bootstrap intervals, the area under
its coverage curve, the env steps it needs to reach fixed coverage levels, its symmetry (the z-indexed
orbit error beside the skill set's asymmetry), its downstream returns and transfer (transfer.json of the
downstream runs in its run folders) and a permutation test of each GISD method against METRA
(the statistics are `gisd.evaluation.statistics`). The figures shade ± standard error over seeds, as the
paper does, and draw the coverage of a random policy and of straight-line open-loop skills
(`gisd.evaluation.baselines`) as reference lines; the coverage levels default to multiples of the latter.

    curves = aggregate_curves(run_dirs, column="coverage")   # {label: (env_steps, mean, se)}
    write_report("runs/")                                     # runs/report.md and runs/report/*.png, *.csv

The parts live beside this module: reading runs (`report_runs`), the reference coverages
(`report_references`), the numbers over seeds (`report_seeds`), the tables (`report_tables`), the figures
(`report_figures`) and the Markdown formatting (`report_format`); their public names are importable from here.
"""

from __future__ import annotations

import math
import os
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from gisd.errors import UserError
from gisd.evaluation import statistics as st
from gisd.evaluation.report_figures import curve_figures, orbit_figure, skill_figures
from gisd.evaluation.report_format import REPORT_DIR, num, relative
from gisd.evaluation.report_references import (
    LEVEL_MULTIPLES,
    RANDOM_LEVEL_MULTIPLES,
    REFERENCE_DRAWS,
    REFERENCE_NAMES,
    REFERENCES_FILE,
    Level,
    load_references,
    parse_level,
    resolve_levels,
)
from gisd.evaluation.report_runs import (
    check_step_budgets,
    final_value,
    find_downstream,
    find_runs,
    group_runs,
    is_run_folder,
    metric_series,
    read_config,
    read_metrics,
    read_orbit,
    read_transfer,
    run_label,
    step_budget,
)
from gisd.evaluation.report_seeds import (
    SeedNumbers,
    aggregate_curves,
    common_step_range,
    seed_numbers,
    write_curves_csv,
    write_seeds_csv,
)
from gisd.evaluation.report_tables import (
    COMPARED,
    comparison_pairs,
    comparison_table,
    coverage_table,
    downstream_table,
    is_baseline_method,
    reach_table,
    symmetry_table,
    transfer_table,
)
from gisd.runs.checkpoint import atomic_write_text

__all__ = [
    "COMPARED",
    "LEVEL_MULTIPLES",
    "RANDOM_LEVEL_MULTIPLES",
    "Level",
    "REFERENCES_FILE",
    "REFERENCE_DRAWS",
    "REFERENCE_NAMES",
    "REPORT_DIR",
    "SeedNumbers",
    "aggregate_curves",
    "check_step_budgets",
    "common_step_range",
    "comparison_pairs",
    "final_value",
    "find_downstream",
    "find_runs",
    "group_runs",
    "is_baseline_method",
    "is_run_folder",
    "load_references",
    "parse_level",
    "resolve_levels",
    "metric_series",
    "read_config",
    "read_metrics",
    "read_orbit",
    "read_transfer",
    "run_label",
    "seed_numbers",
    "step_budget",
    "write_curves_csv",
    "write_report",
]


def write_report(
    root,
    *,
    out=None,
    levels: list[Level | float] | None = None,
    evaluate: bool = False,
    skills: int = 48,
    references: bool = True,
) -> Path:
    """Write OUT/report.md (with OUT/report/*.png, *.csv; OUT defaults to ROOT) comparing every run folder under ROOT.

    :param levels: coverage levels for the "env steps to reach" table, in cells (numbers or `Level(cells=…)`) or
        as multiples of a reference (`Level(multiple=2, reference="random")`); default `LEVEL_MULTIPLES` × the
        straight-line skills' coverage, else `RANDOM_LEVEL_MULTIPLES` × the random policy's, or without
        references 50 % and 90 % of the best final mean coverage.
    :param evaluate: first run `evaluate_run` (orbit consistency and skill-set asymmetry) on runs whose
        RUN/eval/orbit.json is missing or predates the skill-set asymmetry.
    :param skills: trajectories per evaluation when `evaluate` is set.
    :param references: compute (or read from OUT/report/references.json) the reference coverages.
    :raises UserError: no runs, or runs of one method and environment with different step budgets.
    :returns: the path of report.md.
    """
    root = Path(root)
    levels = [lv if isinstance(lv, Level) else Level(cells=float(lv)) for lv in levels or []]
    if not references and any(lv.reference for lv in levels):
        raise UserError("levels given as multiples of a reference need the references: drop --no-references")
    runs = find_runs(root)
    if not runs:
        raise UserError(f"no run folders (config.json and metrics.csv) under {root}")
    check_step_budgets(group_runs(runs), root)
    if evaluate:
        _evaluate_missing(runs, skills)
    out = Path(out) if out is not None else root
    _check_writable(out)
    downstream = find_downstream(root, runs)
    by_env: dict[str, list[Path]] = defaultdict(list)
    for run in runs:
        by_env[read_config(run).env].append(run)

    md = _introduction(root, runs)
    for env, env_runs in sorted(by_env.items()):
        md += _env_section(
            env, env_runs, root=root, out=out, levels=levels, references=references, downstream=downstream
        )
    md += _unowned_downstream(downstream, runs, root)
    md += ["## Runs", ""] + [
        f"- {relative(r, root)}: {run_label(read_config(r))}, seed {read_config(r).seed}" for r in runs
    ]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(md) + "\n")
    return path


def _evaluate_missing(runs: list[Path], skills: int) -> None:
    """`evaluate_run` with the orbit on every run with checkpoints whose orbit.json is missing or predates the
    skill-set asymmetry."""
    from gisd.evaluation.evaluate import evaluate_run

    for run in runs:
        orbit = read_orbit(run)
        if (orbit is None or "set_asymmetry_cells" not in orbit) and any(run.glob("ckpt_*.pt")):
            evaluate_run(run, skills=skills, orbit=True)


def _check_writable(out: Path) -> None:
    """UserError unless OUT/report can be created and written: a full disk is found before the references are
    computed."""
    try:
        (out / REPORT_DIR).mkdir(parents=True, exist_ok=True)
        probe = out / REPORT_DIR / ".write-probe"
        with open(probe, "wb") as f:
            f.write(b"\0" * 4096)
            f.flush()
            os.fsync(f.fileno())
        probe.unlink()
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None


def _introduction(root: Path, runs: list[Path]) -> list[str]:
    return [
        f"# Skill discovery report: {root}",
        "",
        f"{len(runs)} run(s). Coverage as METRA counts it (distinct 1×1 (x, y) cells visited by the evaluation "
        "trajectories, deterministic actions, z uniform on the sphere) and as GISD reports it (fraction of the cells "
        "of the environment's coverage region), from the last evaluation in each run's metrics.csv. Intervals are "
        f"{100 * st.CONFIDENCE:g} % percentile-bootstrap intervals over seeds ({st.RESAMPLES:,} resamples, "
        "scipy.stats.bootstrap) of the mean and of the interquartile mean (IQM, the mean of the middle 50 % of the "
        "seeds, scipy.stats.trim_mean(x, 0.25); below 4 seeds it trims nothing and equals the mean); AUC is "
        "the area under a run's coverage curve over env steps divided by the step range, so it reads "
        "in cells.",
        "",
    ]


def _env_section(
    env: str,
    env_runs: list[Path],
    *,
    root: Path,
    out: Path,
    levels: list[Level],
    references: bool,
    downstream: dict,
) -> list[str]:
    figures = out / REPORT_DIR
    groups = {name: sorted(rs, key=lambda r: read_config(r).seed) for name, rs in group_runs(env_runs).items()}
    algos = {name: read_config(rs[0]).algo for name, rs in groups.items()}
    auc_range = common_step_range(env_runs)
    numbers = {name: [seed_numbers(r, auc_range) for r in rs] for name, rs in groups.items()}
    refs, source = None, "References skipped (--no-references)."
    if references:
        refs, source = _references(env, env_runs, figures)
    env_levels = resolve_levels(env, levels, refs, _best_final_mean(numbers))
    write_seeds_csv(numbers, [cells for cells, _ in env_levels], root, figures / f"seeds_{env}.csv")
    md = [f"## {env}", "", source, ""]
    md += coverage_table(numbers, refs, auc_range)
    md += reach_table(numbers, env_levels)
    md += symmetry_table(numbers)
    md += comparison_table(numbers, algos)
    md += downstream_table(numbers, downstream)
    md += transfer_table(numbers)
    md += [f"Per-seed numbers: [{REPORT_DIR}/seeds_{env}.csv]({REPORT_DIR}/seeds_{env}.csv)", ""]
    md += curve_figures(env, groups, refs, figures)
    md += orbit_figure(env, groups, figures)
    return md + skill_figures(groups, root, out)


def _references(env: str, env_runs: list[Path], figures: Path) -> tuple[dict | None, str]:
    """The reference coverages at the runs' most common `eval_skills`, and the sentence that reports them."""
    skills = Counter(read_config(r).eval_skills for r in env_runs).most_common(1)[0][0]
    refs, source = load_references(env, skills, figures / REFERENCES_FILE)
    if refs:
        source = (
            "Reference coverages: "
            + "; ".join(
                f"{REFERENCE_NAMES.get(k, k)} {num(r['mean'])} ± {num(r.get('std', 0.0), 2)} cells"
                for k, r in refs.items()
            )
            + f", mean ± std over {source}."
        )
    return refs, source


def _best_final_mean(numbers: dict[str, list[SeedNumbers]]) -> float:
    """The highest mean final coverage of any method (NaN where none has one)."""
    return max(
        (
            np.mean([n.final for n in ns if n.final is not None])
            for ns in numbers.values()
            if any(n.final is not None for n in ns)
        ),
        default=math.nan,
    )


def _unowned_downstream(downstream: dict, runs: list[Path], root: Path) -> list[str]:
    unowned = {t: [o for o in owners if Path(o) not in runs] for t, owners in downstream.items()}
    unowned = {t: o for t, o in unowned.items() if o}
    if not unowned:
        return []
    md = ["## Downstream runs not attributed to a skill run", ""]
    for t, owners in sorted(unowned.items()):
        md += [f"- {relative(Path(o), root)}: final return {downstream[t][o]:.3g}" for o in owners]
    return md + [""]
