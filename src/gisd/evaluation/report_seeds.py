"""The numbers a report computes from the runs: coverage curves averaged over seeds, each seed's final and
per-curve numbers, the seeds' mean orbit curves, and the CSV files that hold them."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gisd.evaluation import statistics as st
from gisd.evaluation.report_format import relative
from gisd.evaluation.report_runs import (
    final_value,
    group_runs,
    metric_series,
    read_config,
    read_orbit,
    read_transfer,
    run_label,
)
from gisd.runs.checkpoint import atomic_write_text
from gisd.training.config import Config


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
    transfer: dict | None = None
    """The downstream evaluations inside the run folder (`report_runs.read_transfer`)."""

    def transfer_value(self, kind: str, key: str) -> float | None:
        """`key` of the run's downstream evaluation `kind` ("everywhere" or "transfer"), None where it has none."""
        return ((self.transfer or {}).get(kind) or {}).get(key)


TRANSFER_COLUMNS = [
    ("everywhere", "return"),
    ("everywhere", "random_skill"),
    ("everywhere", "stand_still"),
    ("transfer", "return_trained"),
    ("transfer", "return_images"),
    ("transfer", "gap"),
]
"""The downstream numbers of a run that a report tables and writes per seed: (evaluation, key) of `read_transfer`."""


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
        read_transfer(run),
    )


def common_step_range(runs: list[Path]) -> tuple[float, float] | None:
    """[the latest first evaluation, the earliest last evaluation] of the coverage of the runs with at least two
    evaluations (None if none has): every area is taken over the same steps, so methods compare on equal terms."""
    series = [x for x in (metric_series(r, "coverage")[0] for r in runs) if len(x) > 1]
    if not series:
        return None
    lo, hi = max(x[0] for x in series), min(x[-1] for x in series)
    return (lo, hi) if hi > lo else None


def mean_orbit(orbits: list[dict]) -> dict | None:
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


def write_seeds_csv(numbers: dict[str, list[SeedNumbers]], levels: list[float], root: Path, path: Path) -> None:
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
        + [f"{'downstream' if kind == 'everywhere' else kind}_{key}" for kind, key in TRANSFER_COLUMNS]
        + [f"steps_to_{lv:.4g}" for lv in levels]
    )
    for name, ns in numbers.items():
        for n in ns:
            o = n.orbit or {}
            x, y = metric_series(n.run, "coverage")
            w.writerow(
                [name, relative(n.run, root), n.seed]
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
                        *(n.transfer_value(kind, key) for kind, key in TRANSFER_COLUMNS),
                        *(st.steps_to_reach(x, y, lv) for lv in levels),
                    )
                ]
            )
    atomic_write_text(path, buf.getvalue())
