"""The reference coverages a report draws beside the methods: a random policy's and straight-line open-loop
skills' (`gisd.evaluation.baselines`), cached by environment; and the coverage levels they set."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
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
RANDOM_LEVEL_MULTIPLES = (2.0, 4.0)
"""The default levels where there are no straight-line skills (robots whose actions are not a 2-D velocity, e.g.
the Ant): these multiples of the random policy's coverage."""


@dataclass(frozen=True)
class Level:
    """A coverage level of 'env steps to reach': `cells`, or `multiple` × the mean coverage of `reference` (a key
    of REFERENCE_NAMES), resolved per environment by `resolve_levels`."""

    cells: float | None = None
    multiple: float | None = None
    reference: str | None = None


def parse_level(text: str) -> Level:
    """`120` (cells) or `2xrandom` / `2×random` (a multiple of a reference's mean coverage)."""
    text = text.strip()
    for sep in ("x", "×"):
        head, found, name = text.partition(sep)
        if found and name:
            if name not in REFERENCE_NAMES:
                raise UserError(
                    f"--levels: unknown reference {name!r} in {text!r}; valid: {', '.join(REFERENCE_NAMES)}"
                )
            try:
                multiple = float(head)
            except ValueError:
                raise UserError(f"--levels: {text!r} needs a number before {sep!r}, e.g. 2x{name}") from None
            if not multiple > 0 or not math.isfinite(multiple):
                raise UserError(f"--levels: the multiple in {text!r} must be a positive number")
            return Level(multiple=multiple, reference=name)
    try:
        cells = float(text)
    except ValueError:
        raise UserError(
            f"--levels expects coverage levels in cells or multiples of a reference (e.g. 100,300 or "
            f"2xrandom,4xrandom), got {text!r}"
        ) from None
    if not cells > 0 or not math.isfinite(cells):
        raise UserError(f"--levels expects positive coverage levels, got {text!r}")
    return Level(cells=cells)


def resolve_levels(
    env: str, levels: list[Level] | None, references: dict | None, best_final: float
) -> list[tuple[float, str]]:
    """[(cells, the column's header)] of `levels` on `env`, sorted; without `levels`, the default ones: multiples
    LEVEL_MULTIPLES of the straight-line skills' coverage, else RANDOM_LEVEL_MULTIPLES of the random policy's,
    else 50 % and 90 % of the best final mean coverage.

    :raises UserError: a level names a reference that `references` lacks on `env`.
    """
    refs = references or {}
    if not levels:
        for name, multiples in (("straight-line", LEVEL_MULTIPLES), ("random", RANDOM_LEVEL_MULTIPLES)):
            if (refs.get(name) or {}).get("mean", 0) > 0:
                levels = [Level(multiple=m, reference=name) for m in multiples]
                break
        else:
            cells = [] if math.isnan(best_final) else sorted({max(1.0, round(best_final * q)) for q in (0.5, 0.9)})
            levels = [Level(cells=c) for c in cells]
    line = float((refs.get("straight-line") or {}).get("mean") or 0.0)
    resolved = []
    for lv in levels:
        if lv.reference is None:
            cells = float(lv.cells)
            note = f" ({cells / line:.3g}× straight-line skills)" if line > 0 else ""
        else:
            mean = float((refs.get(lv.reference) or {}).get("mean") or 0.0)
            if not mean > 0:
                raise UserError(
                    f"--levels {lv.multiple:g}x{lv.reference}: there is no {REFERENCE_NAMES[lv.reference]} "
                    f"coverage on {env} (references skipped, or not defined there); give the level in cells"
                )
            cells = lv.multiple * mean
            note = f" ({lv.multiple:g}× {REFERENCE_NAMES[lv.reference]})"
        resolved.append((cells, f"{cells:.4g} cells{note}"))
    return sorted(resolved)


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
