"""Comparing runs: per-seed numbers, statistics over seeds and a Markdown report of every method.

A run folder is a folder with config.json and metrics.csv. Runs are grouped by method, (env, algo) for
METRA and (env, algo, policy) for GISD. For each environment the report gives every method's final
coverage per seed, its mean and interquartile mean (IQM) with 95 % bootstrap intervals, the area under
its coverage curve, the env steps it needs to reach fixed coverage levels, its symmetry (the z-indexed
orbit error beside the skill set's asymmetry) and a permutation test of each GISD method against METRA
(the statistics are `gisd.evaluation.statistics`). The figures shade ± standard error over seeds, as the
paper does, and draw the coverage of a random policy and of straight-line open-loop skills
(`gisd.evaluation.baselines`) as reference lines; the coverage levels default to multiples of the latter.

    curves = aggregate_curves(run_dirs, column="coverage")   # {label: (env_steps, mean, se)}
    write_report("runs/")                                     # runs/report.md and runs/report/*.png, *.csv
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gisd.errors import UserError
from gisd.evaluation import statistics as st
from gisd.evaluation.evaluate import EVAL_DIR, method_name
from gisd.training.checkpoint import atomic_write_text
from gisd.training.config import Config

REPORT_DIR = "report"
"""Figures and CSV files of a report, beside report.md."""
REFERENCES_FILE = "references.json"
"""The reference coverages, cached in REPORT_DIR by environment so that a second report does not recompute them."""
REFERENCE_DRAWS = 10
"""Independent draws of each reference's skills (their mean and spread are reported)."""
REFERENCE_NAMES = {"random": "random policy", "straight-line": "straight-line skills"}
LEVEL_MULTIPLES = (1.0, 1.5, 2.0)
"""Default coverage levels of 'env steps to reach': these multiples of the straight-line skills' coverage."""


# ------------------------------------------------------------------ finding and reading runs
def is_run_folder(folder: Path) -> bool:
    """config.json that reads as a skill-discovery Config, and metrics.csv."""
    return read_config(folder) is not None and (folder / "metrics.csv").is_file()


def read_config(folder: Path) -> Config | None:
    try:
        return Config.load(Path(folder) / "config.json")
    except (UserError, OSError, TypeError):
        return None


def find_runs(root) -> list[Path]:
    """Every run folder at or below `root`, sorted by path."""
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root} is not a folder" if root.exists() else f"folder {root} does not exist")
    candidates = {p.parent for p in root.glob("**/config.json")}
    runs = sorted(p for p in candidates if is_run_folder(p) and not p.name.startswith("downstream"))
    for folder in sorted(candidates - set(runs)):
        if (folder / "metrics.csv").is_file() and not folder.name.startswith("downstream"):
            # a run this version cannot read (e.g. made by networks of another shape) is left out, and said so
            try:
                Config.load(folder / "config.json")
            except UserError as exc:
                print(f"warning: left out {folder}: {exc}", file=sys.stderr)
    return runs


def read_metrics(folder: Path) -> list[dict]:
    """The rows of folder/metrics.csv (a run's or a downstream task's); a last line cut by a kill is dropped."""
    text = (Path(folder) / "metrics.csv").read_text()
    lines = text.splitlines(keepends=True)
    if lines and not text.endswith("\n"):
        lines = lines[:-1]
    return list(csv.DictReader(lines))


def metric_series(run: Path, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps, values) of the rows of metrics.csv where `column` (and env_steps) hold numbers."""
    xs, ys = [], []
    for row in read_metrics(run):
        try:
            x, y = float(row.get("env_steps") or "nan"), float(row.get(column) or "nan")
        except ValueError:
            continue
        if np.isfinite(x) and np.isfinite(y):
            xs.append(x)
            ys.append(y)
    return np.asarray(xs), np.asarray(ys)


def run_label(cfg: Config) -> str:
    """The group a run belongs to: `<env> <method>`, e.g. `ant metra`, `ant gisd-partial`."""
    return f"{cfg.env} {method_name(cfg)}"


def group_runs(run_dirs, label: Callable[[Config], str] = run_label) -> dict[str, list[Path]]:
    groups: dict[str, list[Path]] = defaultdict(list)
    for run in run_dirs:
        cfg = read_config(Path(run))
        if cfg is None:
            raise UserError(f"{run} is not a run folder (no readable config.json)")
        groups[label(cfg)].append(Path(run))
    return dict(sorted(groups.items()))


# ------------------------------------------------------------------ curves
def aggregate_curves(
    run_dirs, column: str = "coverage", label: Callable[[Config], str] = run_label
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Mean ± standard error over seeds of a metrics.csv column against env_steps, one curve per group.

    Seeds are compared at every env_steps value any of them logged, within the range all of them
    cover (each seed linearly interpolated between its own evaluations), so that a seed still training
    never shortens or shifts the others' mean at the steps they share. Groups whose runs logged no value
    of `column` are left out.

    :param run_dirs: run folders (config.json + metrics.csv).
    :param column: a metrics.csv column: coverage (cells), coverage_frac, or any logged scalar.
    :param label: the group of a run's Config (default: env and method).
    :returns: {label: (env_steps, mean, se)}.
    """
    out = {}
    for name, runs in group_runs(run_dirs, label).items():
        series = [s for s in (metric_series(r, column) for r in runs) if len(s[0])]
        if not series:
            continue
        lo, hi = max(x[0] for x, _ in series), min(x[-1] for x, _ in series)
        grid = np.unique(np.concatenate([x for x, _ in series]))
        grid = grid[(grid >= lo) & (grid <= hi)]
        values = np.stack([np.interp(grid, x, y) for x, y in series])
        se = values.std(axis=0, ddof=1) / np.sqrt(len(series)) if len(series) > 1 else np.zeros(len(grid))
        out[name] = (grid, values.mean(axis=0), se)
    return out


def write_curves_csv(curves: dict, path: Path, column: str, seeds: dict[str, int] | None = None) -> None:
    """label, env_steps, mean, SE (empty where no band is drawn) and seeds of every curve."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["label", "env_steps", f"{column}_mean", f"{column}_se", "seeds"])
    for name, (x, mean, se) in curves.items():
        for i in range(len(x)):
            w.writerow(
                [name, int(x[i]), f"{mean[i]:.6g}", "" if se is None else f"{se[i]:.6g}", (seeds or {}).get(name, "")]
            )
    atomic_write_text(path, buf.getvalue())


# ------------------------------------------------------------------ per-run numbers
def final_value(run: Path, column: str) -> tuple[float, float] | None:
    """(env_steps, value) of the last row where `column` has a value."""
    x, y = metric_series(run, column)
    return (float(x[-1]), float(y[-1])) if len(x) else None


def read_orbit(run: Path) -> dict | None:
    path = Path(run) / EVAL_DIR / "orbit.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def find_downstream(root: Path, runs: list[Path]) -> dict[str, dict[str, float]]:
    """{task folder name: {run path or the folder itself: final return}} from DIR/**/downstream*/metrics.csv.

    A downstream folder belongs to the run folder it lies in, or to the run its config.json names
    (any string value that is the path of a run folder found here); otherwise it is listed on its own.
    """
    by_path = {r.resolve(): r for r in runs}
    found: dict[str, dict[str, float]] = defaultdict(dict)
    for metrics in sorted(Path(root).glob("**/downstream*/metrics.csv")):
        folder = metrics.parent
        returns = metric_series(folder, "return")[1]
        if not returns.size:
            continue
        owner = next((by_path[p] for p in folder.resolve().parents if p in by_path), None)
        if owner is None:
            owner = _named_run(folder, by_path)
        found[folder.name][str(owner if owner is not None else folder)] = float(returns[-1])
    return dict(found)


def _named_run(folder: Path, by_path: dict) -> Path | None:
    try:
        cfg = json.loads((folder / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    for value in cfg.values() if isinstance(cfg, dict) else []:
        if isinstance(value, str):
            for base in (folder, Path.cwd()):
                p = (base / value).resolve() if not Path(value).is_absolute() else Path(value).resolve()
                if p in by_path:
                    return by_path[p]
    return None


# ------------------------------------------------------------------ step budgets
def step_budget(run: Path) -> tuple[int, float, float]:
    """(config `steps`, the last env_steps in metrics.csv, the env steps of one epoch there; 0 when unknown)."""
    steps = []
    for row in read_metrics(run):
        try:
            steps.append(float(row.get("env_steps") or "nan"))
        except ValueError:
            continue
    steps = np.unique([x for x in steps if np.isfinite(x)])
    epoch = float(np.median(np.diff(steps))) if steps.size > 1 else 0.0
    return read_config(run).steps, float(steps[-1]) if steps.size else 0.0, epoch


def check_step_budgets(groups: dict[str, list[Path]], root: Path) -> None:
    """UserError, naming the runs and their budgets, when the runs of one method on one environment were
    given different `steps` or stopped more than one epoch apart: their seeds do not estimate one quantity."""
    for label, runs in groups.items():
        budgets = [(run, *step_budget(run)) for run in runs]
        reached = [b[2] for b in budgets]
        if len({b[1] for b in budgets}) > 1 or max(reached) - min(reached) > max(b[3] for b in budgets):
            named = ", ".join(f"{_relative(r, root)} (steps {s:,}, reached {x:,.0f})" for r, s, x, _ in budgets)
            raise UserError(
                f"{label}: runs with different step budgets cannot be compared as seeds of one method: "
                f"{named}; report them from separate folders"
            )


# ------------------------------------------------------------------ reference coverages
def _reference_coverage() -> Callable | None:
    """gisd.evaluation.baselines.reference_coverage, or None where that module is not installed."""
    try:
        from gisd.evaluation.baselines import reference_coverage
    except ModuleNotFoundError as exc:
        if exc.name != "gisd.evaluation.baselines":
            raise  # the module is there but broken: that is its error, not a missing reference
        return None
    return reference_coverage


def load_references(env: str, skills: int, cache: Path) -> tuple[dict[str, dict] | None, str]:
    """({reference name: {"mean", "std", "frac_mean", …}} or None, a sentence saying where they come from).

    Read from the cache file (a JSON object keyed by environment) when it holds `env` at these `skills`;
    otherwise computed by `reference_coverage(env, skills, draws=REFERENCE_DRAWS, seed=0)` and cached.
    """
    params = {"skills": skills, "draws": REFERENCE_DRAWS, "seed": 0}
    try:
        cached = json.loads(cache.read_text())
    except (OSError, json.JSONDecodeError):
        cached = {}
    cached = cached if isinstance(cached, dict) else {}
    entry = cached.get(env)
    source = (
        f"{REFERENCE_DRAWS} draws of {skills} trajectories each (gisd.evaluation.baselines.reference_coverage, "
        f"cached in {REPORT_DIR}/{REFERENCES_FILE})"
    )
    if (
        isinstance(entry, dict)
        and isinstance(entry.get("references"), dict)
        and all(entry.get(k) == v for k, v in params.items())
    ):
        return entry["references"], source
    reference_coverage = _reference_coverage()
    if reference_coverage is None:
        return None, "No reference lines: gisd.evaluation.baselines is not available."
    try:
        refs = reference_coverage(env, **params)
    except (UserError, ValueError) as exc:
        return None, f"No reference lines on {env}: {' '.join(str(exc).split())}."
    refs = json.loads(json.dumps(refs, default=float))  # numpy scalars to plain numbers, as the cache holds them
    cached[env] = {**params, "references": refs}
    atomic_write_text(cache, json.dumps(cached, indent=1) + "\n")
    return refs, source


def default_levels(references: dict | None, best_final: float) -> list[float]:
    """LEVEL_MULTIPLES × the straight-line skills' coverage, or without it 50 % and 90 % of the best final mean."""
    line = (references or {}).get("straight-line")
    if line and line.get("mean", 0) > 0:
        return [m * float(line["mean"]) for m in LEVEL_MULTIPLES]
    return [] if math.isnan(best_final) else sorted({max(1.0, round(best_final * q)) for q in (0.5, 0.9)})


# ------------------------------------------------------------------ per-seed numbers
@dataclass
class SeedNumbers:
    """What one run contributes to its method's statistics."""

    run: Path
    seed: int
    final_steps: float | None
    final: float | None
    """Coverage (cells) at the run's last evaluation."""
    frac: float | None
    """Coverage as a fraction of the environment's region, at the last evaluation."""
    auc: float | None
    """Area under the coverage curve over the environment's common step range, over that range (cells)."""
    orbit: dict | None
    dead_ends: float | None = None
    """Dead ends the skills reach at the last evaluation, where the environment declares them (the maze)."""


def seed_numbers(run: Path, auc_range: tuple[float, float] | None) -> SeedNumbers:
    x, y = metric_series(run, "coverage")
    frac, dead_ends = final_value(run, "coverage_frac"), final_value(run, "dead_ends")
    auc = st.area_under_curve(x, y, *auc_range) if auc_range is not None and len(x) > 1 else None
    return SeedNumbers(
        run,
        read_config(run).seed,
        float(x[-1]) if len(x) else None,
        float(y[-1]) if len(y) else None,
        frac[1] if frac else None,
        auc,
        read_orbit(run),
        dead_ends[1] if dead_ends else None,
    )


def common_step_range(runs: list[Path]) -> tuple[float, float] | None:
    """[the latest first evaluation, the earliest last evaluation] of the coverage of the runs with at least two
    evaluations (None if none has): every area is taken over the same steps, so methods compare on equal terms."""
    series = [x for x in (metric_series(r, "coverage")[0] for r in runs) if len(x) > 1]
    if not series:
        return None
    lo, hi = max(x[0] for x in series), min(x[-1] for x in series)
    return (lo, hi) if hi > lo else None


# ------------------------------------------------------------------ formatting
def _num(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}"


def _estimate(values, statistic: str = "mean", digits: int = 3) -> str:
    """`mean [lo, hi]` (or the IQM), `value (1 seed: no interval)`, or – for no values."""
    s = st.summarise([v for v in values if v is not None])
    if s is None:
        return "–"
    value, interval = (s.mean, s.mean_interval) if statistic == "mean" else (s.iqm, s.iqm_interval)
    if interval is None:
        return f"{_num(value, digits)} (1 seed: no interval)"
    return f"{_num(value, digits)} [{_num(interval[0], digits)}, {_num(interval[1], digits)}]"


def _reach(per_seed: list[float | None]) -> str:
    median, reached = st.median_steps_to_reach(per_seed)
    text = "not reached" if median is None else f"{median:,.0f}"
    return f"{text} ({reached}/{len(per_seed)} seeds)"


def _row(cells) -> str:
    return "| " + " | ".join(cells) + " |"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return [_row(head), "|" + "---|" * len(head)] + [_row(r) for r in rows] + [""]


# ------------------------------------------------------------------ the report's sections
def _mean_orbit(orbits: list[dict]) -> dict | None:
    """The mean curves of several seeds' orbit results (truncated to the shortest horizon)."""
    orbits = [o for o in orbits if o and o.get("defined", True) and "steps" in o]
    if not orbits:
        return None
    h = min(len(o["steps"]) for o in orbits)
    out = {
        "steps": orbits[0]["steps"][:h],
        "horizon": h - 1,
        "chaos_horizon": min(o.get("chaos_horizon", h - 1) for o in orbits),
    }
    for key in (
        "state_error_mean",
        "state_error_max",
        "sensitivity_state_mean",
        "xy_error_mean",
        "xy_error_max",
        "sensitivity_xy_mean",
    ):
        if all(key in o for o in orbits):
            stack = np.array([o[key][:h] for o in orbits], dtype=float)
            out[key] = (stack.max(axis=0) if key.endswith("_max") else stack.mean(axis=0)).tolist()
    return out


def _coverage_table(numbers: dict[str, list[SeedNumbers]], refs: dict | None, auc_range) -> list[str]:
    span = f"{auc_range[0]:,.0f}–{auc_range[1]:,.0f} steps" if auc_range else "no common range"
    head = [
        "method",
        "seeds",
        "env steps",
        "final coverage by seed (cells)",
        "mean [95 % CI]",
        "IQM [95 % CI]",
        f"AUC (cells, {span}) [95 % CI]",
        "coverage (% of region) [95 % CI]",
    ]
    dead_ends = any(n.dead_ends is not None for ns in numbers.values() for n in ns)
    head += ["dead ends reached [95 % CI]"] if dead_ends else []
    rows = []
    for name, ns in numbers.items():
        done = [n for n in ns if n.final is not None]
        steps = sorted({int(n.final_steps) for n in done})
        rows.append(
            [
                name,
                str(len(ns)),
                "/".join(f"{s:,}" for s in steps) or "–",
                ", ".join(f"s{n.seed}: {n.final:g}" for n in done) or "–",
                _estimate([n.final for n in done]),
                _estimate([n.final for n in done], "iqm"),
                _estimate([n.auc for n in ns]),
                _estimate([100 * n.frac for n in ns if n.frac is not None]),
            ]
            + ([_estimate([n.dead_ends for n in ns if n.dead_ends is not None])] if dead_ends else [])
        )
    for key, ref in (refs or {}).items():
        frac = ref.get("frac_mean")
        rows.append(
            [
                f"*{REFERENCE_NAMES.get(key, key)} (reference)*",
                f"{REFERENCE_DRAWS} draws",
                "–",
                "–",
                f"{_num(ref['mean'])} ± {_num(ref.get('std', 0.0), 2)} (std over draws)",
                "–",
                "–",
                _num(100 * frac) if frac is not None else "–",
            ]
            + ([_num(ref["dead_ends_mean"]) if ref.get("dead_ends_mean") is not None else "–"] if dead_ends else [])
        )
    return _table(head, rows)


def _reach_table(numbers: dict[str, list[SeedNumbers]], levels: list[float], refs: dict | None) -> list[str]:
    if not levels:
        return []
    line = float(((refs or {}).get("straight-line") or {}).get("mean") or 0.0)
    head = ["method"] + [
        f"{lv:.4g} cells" + (f" ({lv / line:.3g}× straight-line)" if line > 0 else "") for lv in levels
    ]
    rows = []
    for name, ns in numbers.items():
        series = [metric_series(n.run, "coverage") for n in ns]
        rows.append([name] + [_reach([st.steps_to_reach(x, y, lv) for x, y in series]) for lv in levels])
    return [
        "Env steps to reach a coverage level: per seed the first evaluation at or above it; the median over "
        "the seeds that reached it, and how many did.",
        "",
    ] + _table(head, rows)


def _orbit_cell(orbits: list[dict | None]) -> str:
    defined = [o for o in orbits if o and o.get("defined", True) and "orbit_error" in o]
    if defined:
        steps = "/".join(map(str, sorted({o["summary_step"] for o in defined if "summary_step" in o})))
        estimate = _estimate([o["orbit_error"] for o in defined], digits=2)
        return f"{estimate}, step {steps}, {len(defined)}/{len(orbits)} seeds"
    return "undefined" if any(o and not o.get("defined", True) for o in orbits) else "–"


def _symmetry_table(numbers: dict[str, list[SeedNumbers]]) -> list[str]:
    if not any(n.orbit for ns in numbers.values() for n in ns):
        return []
    head = [
        "method",
        "orbit error, z-indexed (scaled state) [95 % CI]",
        "skill-set asymmetry: cells, 1 − IoU [95 % CI]",
        "skill-set asymmetry: trajectories, chamfer / extent [95 % CI]",
    ]
    rows = []
    for name, ns in numbers.items():
        orbits = [n.orbit for n in ns]
        rows.append(
            [name, _orbit_cell(orbits)]
            + [
                _estimate([(o or {}).get(k) for o in orbits], digits=2)
                for k in ("set_asymmetry_cells", "set_asymmetry_trajectories")
            ]
        )
    return [
        "Symmetry. The orbit error compares the rollout of (g·s₀, g·z) with g·(rollout of (s₀, z)) for every "
        "g ≠ e: it asks that skill g·z be g applied to skill z, which METRA's unindexed skills need not be even "
        "when their set is symmetric. The skill-set asymmetry compares the evaluation trajectories with their image "
        "under each g ≠ e, whichever skill is which: the Jaccard distance of the visited cells and the "
        "nearest-trajectory (chamfer) distance over the trajectories' mean extent, both 0 for a set closed "
        "under the group.",
        "",
    ] + _table(head, rows)


COMPARED = {
    "final coverage (cells)": lambda n: n.final,
    "AUC (cells)": lambda n: n.auc,
    "dead ends reached": lambda n: n.dead_ends,
    "skill-set asymmetry, cells": lambda n: (n.orbit or {}).get("set_asymmetry_cells"),
    "skill-set asymmetry, trajectories": lambda n: (n.orbit or {}).get("set_asymmetry_trajectories"),
}
"""The measures on which each GISD method is tested against METRA."""


def comparison_pairs(algos: dict[str, str]) -> list[tuple[str, str]]:
    """(first, second) method pairs to test: every GISD method against METRA, then every pair of GISD methods
    (Equivariant SAC first, where it is one of them: the variants are read against it)."""
    metra = [m for m in algos if algos[m] == "metra"]
    gisd = sorted(
        (g for g in algos if algos[g] == "gisd"),
        key=lambda g: (g != "gisd-equivariant" and not g.endswith(" gisd-equivariant"), g),
    )
    pairs = [(g, m) for g in gisd for m in metra]
    pairs += [(b, a) for i, a in enumerate(gisd) for b in gisd[i + 1 :]]
    return pairs


def _comparison_table(numbers: dict[str, list[SeedNumbers]], algos: dict[str, str]) -> list[str]:
    rows = []
    for first, second in comparison_pairs(algos):
        for measure, value in COMPARED.items():
            a = [v for v in map(value, numbers[first]) if v is not None]
            b = [v for v in map(value, numbers[second]) if v is not None]
            if not a or not b:
                continue
            enough = len(a) > 1 and len(b) > 1
            rows.append(
                [
                    f"{first} vs {second}",
                    measure,
                    _num(np.mean(a) - np.mean(b)),
                    f"{len(a)} vs {len(b)}",
                    _num(st.permutation_p_value(a, b), 2) if enough else "– (needs ≥ 2 seeds each)",
                    _num(st.smallest_p_value(len(a), len(b)), 2) if enough else "–",
                ]
            )
    if not rows:
        return []
    head = [
        "comparison (A vs B)",
        "measure",
        "difference of means (A − B)",
        "seeds",
        "p (permutation test)",
        "smallest attainable p",
    ]
    return [
        "Each GISD method against METRA, and the GISD methods against each other: two-sided permutation test of "
        "the difference of means over independent seeds (scipy.stats.permutation_test; exact over every partition "
        f"of the pooled seeds when they number at most {st.RESAMPLES:,}). With n and m seeds no p-value can fall "
        "below 2 / C(n + m, n), the last column. Several comparisons are made, and no p-value is corrected for "
        "that: read one below 0.05 among a dozen as a lead, not as a finding.",
        "",
    ] + _table(head, rows)


def _downstream_table(numbers: dict[str, list[SeedNumbers]], downstream: dict) -> list[str]:
    names = {str(n.run) for ns in numbers.values() for n in ns}
    tasks = sorted(t for t, owners in downstream.items() if names & set(owners))
    if not tasks:
        return []
    rows = []
    for name, ns in numbers.items():
        row = [name]
        for t in tasks:
            vals = [downstream[t][str(n.run)] for n in ns if str(n.run) in downstream[t]]
            row.append(_estimate(vals) + (f", {len(vals)}/{len(ns)} seeds" if vals else ""))
        rows.append(row)
    return ["Downstream: the final return of each high-level run over the frozen skills.", ""] + _table(
        ["method"] + [f"downstream return ({t}) [95 % CI]" for t in tasks], rows
    )


def _curve_figures(env: str, groups: dict[str, list[Path]], refs: dict | None, figures: Path) -> list[str]:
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


def _orbit_figure(env: str, groups: dict[str, list[Path]], figures: Path) -> list[str]:
    from gisd.evaluation import plots

    mean_orbits = {name: _mean_orbit([read_orbit(r) for r in rs]) for name, rs in groups.items()}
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


def _skill_figures(groups: dict[str, list[Path]], root: Path, out: Path) -> list[str]:
    md = ["Skills (first seed of each method):", ""]
    for name, rs in groups.items():
        png = next((p for p in (rs[0] / EVAL_DIR / "skills.png", rs[0] / "skills.png") if p.is_file()), None)
        if png is not None:
            md += [f"![{name}]({_link(png, out)})", f"*{name}: {_relative(rs[0], root)}*", ""]
    return md


def _seeds_csv(numbers: dict[str, list[SeedNumbers]], levels: list[float], root: Path, path: Path) -> None:
    """One row per run: the per-seed numbers behind every table, for analyses of one's own."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(
        [
            "method",
            "run",
            "seed",
            "env_steps",
            "coverage",
            "coverage_frac",
            "dead_ends",
            "auc",
            "orbit_error",
            "set_asymmetry_cells",
            "set_asymmetry_trajectories",
        ]
        + [f"steps_to_{lv:.4g}" for lv in levels]
    )
    for name, ns in numbers.items():
        for n in ns:
            o = n.orbit or {}
            x, y = metric_series(n.run, "coverage")
            w.writerow(
                [name, _relative(n.run, root), n.seed]
                + [
                    "" if v is None else v
                    for v in (
                        n.final_steps,
                        n.final,
                        n.frac,
                        n.dead_ends,
                        n.auc,
                        o.get("orbit_error"),
                        o.get("set_asymmetry_cells"),
                        o.get("set_asymmetry_trajectories"),
                        *(st.steps_to_reach(x, y, lv) for lv in levels),
                    )
                ]
            )
    atomic_write_text(path, buf.getvalue())


def _env_section(
    env: str,
    env_runs: list[Path],
    *,
    root: Path,
    out: Path,
    levels: list[float] | None,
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
        skills = Counter(read_config(r).eval_skills for r in env_runs).most_common(1)[0][0]
        refs, source = load_references(env, skills, figures / REFERENCES_FILE)
        if refs:
            source = (
                "Reference coverages: "
                + "; ".join(
                    f"{REFERENCE_NAMES.get(k, k)} {_num(r['mean'])} ± {_num(r.get('std', 0.0), 2)} cells"
                    for k, r in refs.items()
                )
                + f", mean ± std over {source}."
            )
    best = max(
        (
            np.mean([n.final for n in ns if n.final is not None])
            for ns in numbers.values()
            if any(n.final is not None for n in ns)
        ),
        default=math.nan,
    )
    env_levels = levels if levels else default_levels(refs, best)
    _seeds_csv(numbers, env_levels, root, figures / f"seeds_{env}.csv")
    md = [f"## {env}", "", source, ""]
    md += _coverage_table(numbers, refs, auc_range)
    md += _reach_table(numbers, env_levels, refs)
    md += _symmetry_table(numbers)
    md += _comparison_table(numbers, algos)
    md += _downstream_table(numbers, downstream)
    md += [f"Per-seed numbers: [{REPORT_DIR}/seeds_{env}.csv]({REPORT_DIR}/seeds_{env}.csv)", ""]
    md += _curve_figures(env, groups, refs, figures)
    md += _orbit_figure(env, groups, figures)
    return md + _skill_figures(groups, root, out)


def write_report(
    root,
    *,
    out=None,
    levels: list[float] | None = None,
    evaluate: bool = False,
    skills: int = 48,
    references: bool = True,
) -> Path:
    """Write OUT/report.md (with OUT/report/*.png, *.csv; OUT defaults to ROOT) comparing every run folder under ROOT.

    :param levels: coverage levels (cells) for the "env steps to reach" table; default `LEVEL_MULTIPLES` × the
        straight-line skills' coverage, or without references 50 % and 90 % of the best final mean coverage.
    :param evaluate: first run `evaluate_run` (orbit consistency and skill-set asymmetry) on runs whose
        RUN/eval/orbit.json is missing or predates the skill-set asymmetry.
    :param skills: trajectories per evaluation when `evaluate` is set.
    :param references: compute (or read from OUT/report/references.json) the reference coverages.
    :raises UserError: no runs, or runs of one method and environment with different step budgets.
    :returns: the path of report.md.
    """
    root = Path(root)
    runs = find_runs(root)
    if not runs:
        raise UserError(f"no run folders (config.json and metrics.csv) under {root}")
    check_step_budgets(group_runs(runs), root)
    if evaluate:
        from gisd.evaluation.evaluate import evaluate_run

        for run in runs:
            orbit = read_orbit(run)
            if (orbit is None or "set_asymmetry_cells" not in orbit) and any(run.glob("ckpt_*.pt")):
                evaluate_run(run, skills=skills, orbit=True)
    out = Path(out) if out is not None else root
    try:
        (out / REPORT_DIR).mkdir(parents=True, exist_ok=True)
        probe = out / REPORT_DIR / ".write-probe"  # a full disk is found before the references are computed
        with open(probe, "wb") as f:
            f.write(b"\0" * 4096)
            f.flush()
            os.fsync(f.fileno())
        probe.unlink()
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
    downstream = find_downstream(root, runs)
    by_env: dict[str, list[Path]] = defaultdict(list)
    for run in runs:
        by_env[read_config(run).env].append(run)

    md = [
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
    for env, env_runs in sorted(by_env.items()):
        md += _env_section(
            env, env_runs, root=root, out=out, levels=levels, references=references, downstream=downstream
        )
    md += _unowned_downstream(downstream, runs, root)
    md += ["## Runs", ""] + [
        f"- {_relative(r, root)}: {run_label(read_config(r))}, seed {read_config(r).seed}" for r in runs
    ]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(md) + "\n")
    return path


def _unowned_downstream(downstream: dict, runs: list[Path], root: Path) -> list[str]:
    unowned = {t: [o for o in owners if Path(o) not in runs] for t, owners in downstream.items()}
    unowned = {t: o for t, o in unowned.items() if o}
    if not unowned:
        return []
    md = ["## Downstream runs not attributed to a skill run", ""]
    for t, owners in sorted(unowned.items()):
        md += [f"- {_relative(Path(o), root)}: final return {downstream[t][o]:.3g}" for o in owners]
    return md + [""]


def _link(path: Path, out: Path) -> str:
    """A Markdown link target for `path` from a file in `out`."""
    return Path(os.path.relpath(Path(path).resolve(), Path(out).resolve())).as_posix()


def _relative(path: Path, root: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve())) or "."
    except ValueError:
        return str(path)
