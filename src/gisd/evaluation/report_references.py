"""The reference coverages a report draws beside the methods: a random policy's and straight-line open-loop
skills' (`gisd.evaluation.baselines`), cached by environment; and the coverage levels they set."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

from gisd.errors import UserError
from gisd.evaluation.report_format import REPORT_DIR
from gisd.runs.checkpoint import atomic_write_text

REFERENCES_FILE = "references.json"
"""The reference coverages, cached in REPORT_DIR by environment so that a second report does not recompute them."""
REFERENCE_DRAWS = 10
"""Independent draws of each reference's skills (their mean and spread are reported)."""
REFERENCE_NAMES = {
    "random": "random policy",
    "straight-line": "straight-line skills",
    "constant-action": "constant-action skills",
}
LEVEL_MULTIPLES = (1.0, 1.5, 2.0)
"""Default coverage levels of 'env steps to reach': these multiples of the straight-line skills' coverage."""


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
