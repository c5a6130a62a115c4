"""Comparing runs: coverage curves aggregated over seeds and a Markdown report of every method.

A run folder is a folder with config.json and metrics.csv. Runs are grouped by method, (env, algo) for
METRA and (env, algo, policy) for GISD; each group's numbers are mean ± standard error over its seeds
(SE = sample standard deviation / √n, 0 for one seed), as the paper shades its curves.

    curves = aggregate_curves(run_dirs, column="coverage")   # {label: (env_steps, mean, se)}
    write_report("runs/")                                     # runs/report.md and runs/report/*.png, *.csv
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Callable

import numpy as np

from gisd.errors import UserError
from gisd.evaluation.evaluate import EVAL_DIR, method_name
from gisd.training.checkpoint import atomic_write_text
from gisd.training.config import Config

REPORT_DIR = "report"
"""Figures and CSV files of a report, beside report.md."""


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
    return sorted(p for p in candidates if is_run_folder(p) and not p.name.startswith("downstream"))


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


def mean_se(values) -> tuple[float, float]:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0


# ------------------------------------------------------------------ curves
def aggregate_curves(run_dirs, column: str = "coverage", label: Callable[[Config], str] = run_label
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


def write_curves_csv(curves: dict, path: Path, column: str) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["label", "env_steps", f"{column}_mean", f"{column}_se"])
    for name, (x, mean, se) in curves.items():
        for row in zip(x, mean, se):
            w.writerow([name, int(row[0]), f"{row[1]:.6g}", f"{row[2]:.6g}"])
    atomic_write_text(path, buf.getvalue())


# ------------------------------------------------------------------ per-run numbers
def steps_to_reach(run: Path, level: float, column: str = "coverage") -> float | None:
    """The first env_steps at which `column` reached `level` (None if it never did)."""
    x, y = metric_series(run, column)
    hit = np.flatnonzero(y >= level)
    return float(x[hit[0]]) if hit.size else None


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
    for value in (cfg.values() if isinstance(cfg, dict) else []):
        if isinstance(value, str):
            for base in (folder, Path.cwd()):
                p = (base / value).resolve() if not Path(value).is_absolute() else Path(value).resolve()
                if p in by_path:
                    return by_path[p]
    return None


# ------------------------------------------------------------------ the report
def _fmt(mean: float, se: float, n: int, digits: int = 3) -> str:
    if math.isnan(mean):
        return "–"
    text = f"{mean:.{digits}g}"
    return text if n < 2 else f"{text} ± {se:.2g}"


def _fmt_steps(values: list[float | None]) -> str:
    reached = [v for v in values if v is not None]
    if not reached:
        return "not reached"
    m, s = mean_se(reached)
    text = f"{m:,.0f}" + (f" ± {s:,.0f}" if s > 0 else "")
    return text if len(reached) == len(values) else f"{text} ({len(reached)}/{len(values)} seeds)"


def _mean_orbit(orbits: list[dict]) -> dict | None:
    """The mean curves of several seeds' orbit results (truncated to the shortest horizon)."""
    orbits = [o for o in orbits if o and o.get("defined", True) and "steps" in o]
    if not orbits:
        return None
    h = min(len(o["steps"]) for o in orbits)
    out = {"steps": orbits[0]["steps"][:h], "horizon": h - 1,
           "chaos_horizon": min(o.get("chaos_horizon", h - 1) for o in orbits)}
    for key in ("state_error_mean", "state_error_max", "sensitivity_state_mean", "xy_error_mean", "xy_error_max",
                "sensitivity_xy_mean"):
        if all(key in o for o in orbits):
            stack = np.array([o[key][:h] for o in orbits], dtype=float)
            out[key] = (stack.max(axis=0) if key.endswith("_max") else stack.mean(axis=0)).tolist()
    return out


def write_report(root, *, out=None, levels: list[float] | None = None, evaluate: bool = False, skills: int = 48) -> Path:
    """Write OUT/report.md (with OUT/report/*.png and *.csv; OUT defaults to ROOT) comparing every run folder under ROOT.

    :param levels: coverage levels (cells) for the "env steps to reach" columns; default 50 % and 90 % of
        the best method's final mean coverage on each environment.
    :param evaluate: first run `evaluate_run` (with orbit consistency) on runs without RUN/eval/orbit.json.
    :param skills: trajectories per evaluation when `evaluate` is set.
    :returns: the path of report.md.
    """
    from gisd.evaluation import plots

    root = Path(root)
    runs = find_runs(root)
    if not runs:
        raise UserError(f"no run folders (config.json and metrics.csv) under {root}")
    if evaluate:
        from gisd.evaluation.evaluate import evaluate_run

        for run in runs:
            if read_orbit(run) is None and any((run).glob("ckpt_*.pt")):
                evaluate_run(run, skills=skills, orbit=True)
    out = Path(out) if out is not None else root
    figures = out / REPORT_DIR
    try:
        figures.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
    downstream = find_downstream(root, runs)
    by_env: dict[str, list[Path]] = defaultdict(list)
    for run in runs:
        by_env[read_config(run).env].append(run)

    md = [f"# Skill discovery report: {root}", "",
          f"{len(runs)} run(s). Numbers are mean ± standard error over seeds (SE = std/√n). Coverage as METRA "
          "counts it (distinct 1×1 (x, y) cells visited by the evaluation trajectories, deterministic actions, z "
          "uniform on the sphere) and as GISD reports it (fraction of the cells of the environment's coverage "
          "region); both from the last evaluation in each run's metrics.csv.", ""]
    for env, env_runs in sorted(by_env.items()):
        groups = group_runs(env_runs)
        finals = {name: [final_value(r, "coverage") for r in rs] for name, rs in groups.items()}
        best = max((mean_se([f[1] for f in fs if f])[0] for fs in finals.values() if any(fs)), default=math.nan)
        env_levels = levels if levels else ([] if math.isnan(best) else sorted({max(1.0, round(best * q)) for q in (0.5, 0.9)}))
        md += [f"## {env}", ""]
        head = ["method", "seeds", "env steps", "coverage (cells)", "coverage (% of region)"]
        head += [f"env steps to {lv:g} cells" for lv in env_levels]
        names = {str(r) for r in env_runs}
        tasks = sorted(t for t, owners in downstream.items() if names & set(owners))
        head += [f"downstream return ({t})" for t in tasks]
        head += ["orbit error (scaled state)"]
        md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for name, rs in groups.items():
            cov = [f for f in finals[name] if f]
            frac = [f[1] for f in (final_value(r, "coverage_frac") for r in rs) if f]
            orbits = [read_orbit(r) for r in rs]
            defined = [o["orbit_error"] for o in orbits if o and o.get("defined", True) and "orbit_error" in o]
            if defined:
                steps = sorted({o["summary_step"] for o in orbits if o and "summary_step" in o})
                orbit_cell = f"{_fmt(*mean_se(defined), len(defined), 2)} (step {'/'.join(map(str, steps))}, {len(defined)}/{len(rs)} seeds)"
            elif any(o and not o.get("defined", True) for o in orbits):
                orbit_cell = "undefined"
            else:
                orbit_cell = "–"
            row = [name, str(len(rs)), _fmt_steps([c[0] for c in cov]) if cov else "–",
                   _fmt(*mean_se([c[1] for c in cov]), len(cov)) if cov else "–",
                   _fmt(*mean_se([100 * f for f in frac]), len(frac)) if frac else "–"]
            row += [_fmt_steps([steps_to_reach(r, lv) for r in rs]) for lv in env_levels]
            for t in tasks:
                vals = [downstream[t][str(r)] for r in rs if str(r) in downstream[t]]
                row.append(_fmt(*mean_se(vals), len(vals)) + (f" ({len(vals)}/{len(rs)} seeds)" if 0 < len(vals) < len(rs) else "")
                           if vals else "–")
            row.append(orbit_cell)
            md.append("| " + " | ".join(row) + " |")
        md.append("")
        for column, ylabel in (("coverage", "coverage (cells)"), ("coverage_frac", "coverage (fraction of region)")):
            curves = aggregate_curves(env_runs, column)
            if not curves:
                continue
            stem = f"{column}_{env}"
            plots.plot_curves(curves, figures / f"{stem}.png", xlabel="env steps", ylabel=ylabel,
                              title=f"{env}: {ylabel}, mean ± SE over seeds")
            write_curves_csv(curves, figures / f"{stem}.csv", column)
            md += [f"![{ylabel} on {env}]({REPORT_DIR}/{stem}.png)", "", f"Data: [{REPORT_DIR}/{stem}.csv]({REPORT_DIR}/{stem}.csv)", ""]
        mean_orbits = {name: _mean_orbit([read_orbit(r) for r in rs]) for name, rs in groups.items()}
        mean_orbits = {k: v for k, v in mean_orbits.items() if v is not None}
        if mean_orbits:
            plots.plot_orbit_errors(mean_orbits, figures / f"orbit_{env}.png",
                                    title=f"{env}: skill orbit consistency, mean over seeds")
            md += [f"![orbit consistency on {env}]({REPORT_DIR}/orbit_{env}.png)", "",
                   "Orbit error: rollouts of (g·s₀, g·z) against g·(rollout of (s₀, z)), every g ≠ e, state scaled by "
                   "its spread, read at the last step before a 1e-10 perturbation of s₀ grows past 1e-3 (the chaos "
                   "horizon) or at the horizon; 0 up to rounding for an exactly equivariant policy.", ""]
        md += ["Skills (first seed of each method):", ""]
        for name, rs in groups.items():
            png = next((p for p in (rs[0] / EVAL_DIR / "skills.png", rs[0] / "skills.png") if p.is_file()), None)
            if png is not None:
                md += [f"![{name}]({_link(png, out)})", f"*{name}: {_relative(rs[0], root)}*", ""]
    unowned = {t: [o for o in owners if Path(o) not in runs] for t, owners in downstream.items()}
    unowned = {t: o for t, o in unowned.items() if o}
    if unowned:
        md += ["## Downstream runs not attributed to a skill run", ""]
        for t, owners in sorted(unowned.items()):
            for o in owners:
                md.append(f"- {_relative(Path(o), root)}: final return {downstream[t][o]:.3g}")
        md.append("")
    md += ["## Runs", ""] + [f"- {_relative(r, root)}: {run_label(read_config(r))}, seed {read_config(r).seed}" for r in runs]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(md) + "\n")
    return path


def _link(path: Path, out: Path) -> str:
    """A Markdown link target for `path` from a file in `out`."""
    return Path(os.path.relpath(Path(path).resolve(), Path(out).resolve())).as_posix()


def _relative(path: Path, root: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve())) or "."
    except ValueError:
        return str(path)
