"""How a report writes: its folder, numbers, estimates with their intervals, Markdown tables and paths."""

from __future__ import annotations

import os
from pathlib import Path

from gisd.evaluation import statistics as st

REPORT_DIR = "report"
"""Figures and CSV files of a report, beside report.md."""


def num(value: float, digits: int = 3) -> str:
    """`value` to `digits` significant digits."""
    return f"{value:.{digits}g}"


def estimate(values, statistic: str = "mean", digits: int = 3) -> str:
    """`mean [lo, hi]` (or the IQM), `value (1 seed: no interval)`, or – for no values."""
    s = st.summarise([v for v in values if v is not None])
    if s is None:
        return "–"
    value, interval = (s.mean, s.mean_interval) if statistic == "mean" else (s.iqm, s.iqm_interval)
    if interval is None:
        return f"{num(value, digits)} (1 seed: no interval)"
    return f"{num(value, digits)} [{num(interval[0], digits)}, {num(interval[1], digits)}]"


def reach_cell(per_seed: list[float | None]) -> str:
    """`median (reached/seeds seeds)`: the median env steps to a level over the seeds that reached it."""
    median, reached = st.median_steps_to_reach(per_seed)
    text = "not reached" if median is None else f"{median:,.0f}"
    return f"{text} ({reached}/{len(per_seed)} seeds)"


def md_row(cells) -> str:
    return "| " + " | ".join(cells) + " |"


def md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    return [md_row(head), "|" + "---|" * len(head)] + [md_row(r) for r in rows] + [""]


def link(path: Path, out: Path) -> str:
    """A Markdown link target for `path` from a file in `out`."""
    return Path(os.path.relpath(Path(path).resolve(), Path(out).resolve())).as_posix()


def relative(path: Path, root: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve())) or "."
    except ValueError:
        return str(path)
