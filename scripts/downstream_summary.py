"""A Markdown summary of downstream runs (folders holding transfer.json), seeds side by side.

    .venv/bin/python scripts/downstream_summary.py docs/results/downstream-maze-goal > docs/results/downstream-maze-goal/summary.md

Per run: the deterministic high-level policy's mean return over the 64 transfer episodes of every quadrant,
beside the random-skill and stand-still references on the same episodes, with transfer.json's permutation
p-values (episode level). Per method (the runs' `method` and `high_level`), over seeds: the mean and its 95 %
bootstrap interval of policy − random skill, and, for runs trained on one quadrant, of the returns on the
other quadrants minus those on the trained one. Between methods: a permutation test over seeds
(`gisd.evaluation.statistics`, scipy.stats underneath); with 3 seeds a side no p-value falls below 0.1.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from gisd.evaluation.statistics import bootstrap_interval, permutation_p_value, smallest_p_value


def runs(root: Path) -> list[tuple[str, dict]]:
    return [(p.parent.name, json.loads(p.read_text())) for p in sorted(root.glob("*/transfer.json"))]


def fmt(x) -> str:
    return "–" if x is None else f"{x:.3g}"


def per_run_table(items: list[tuple[str, dict]]) -> list[str]:
    quadrants = [q for q in ("all", "1", "2", "3", "4") if q in items[0][1]["quadrants"]]
    head = "| run | high level | trained on | " + " | ".join(
        f"quadrant {q}: policy / random skill / still (p)" for q in quadrants
    )
    lines = [head + " | orbit test p |", "|" + "---|" * (4 + len(quadrants))]
    for name, d in items:
        cells = []
        for q in quadrants:
            r = d["quadrants"][q]
            cells.append(
                f"{r['return']:.1f} / {r['random_skill']['return']:.1f} / {r['stand_still']['return']:.1f} "
                f"({fmt(r.get('p_vs_random_skill'))})"
            )
        orbit = d.get("orbit_test", {}).get("p_value")
        lines.append(f"| {name} | {d['high_level']} | {d['trained_on']} | " + " | ".join(cells) + f" | {fmt(orbit)} |")
    return lines


def per_method(items: list[tuple[str, dict]]) -> dict[str, dict[str, list[float]]]:
    out: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for _, d in items:
        m = out[f"{d['method']} ({d['high_level']} high level)"]
        q = d["quadrants"]
        m["policy − random skill (all quadrants)"].append(q["all"]["return"] - q["all"]["random_skill"]["return"])
        m["policy (all quadrants)"].append(q["all"]["return"])
        if d["trained_on"] != "all":
            t = d["trained_on"]
            others = [q[k]["return"] for k in ("1", "2", "3", "4") if k != t]
            m["trained quadrant"].append(q[t]["return"])
            m["other quadrants − trained quadrant"].append(float(np.mean(others)) - q[t]["return"])
    return out


def method_table(methods: dict[str, dict[str, list[float]]]) -> list[str]:
    lines = ["| method | measure | seeds | by seed | mean [95 % CI] |", "|---|---|---|---|---|"]
    for name, measures in methods.items():
        for measure, values in measures.items():
            lo, hi = bootstrap_interval(values) if len(values) > 1 else (None, None)
            by_seed = ", ".join(f"{v:.1f}" for v in values)
            lines.append(
                f"| {name} | {measure} | {len(values)} | {by_seed} | {np.mean(values):.1f} [{fmt(lo)}, {fmt(hi)}] |"
            )
    return lines


def comparison_table(methods: dict[str, dict[str, list[float]]]) -> list[str]:
    names = list(methods)
    lines = ["| A vs B | measure | A − B | p (permutation, seeds) | smallest attainable p |", "|---|---|---|---|---|"]
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            for measure in methods[a]:
                if measure not in methods[b]:
                    continue
                x, y = methods[a][measure], methods[b][measure]
                p = permutation_p_value(x, y)
                lines.append(
                    f"| {a} vs {b} | {measure} | {np.mean(x) - np.mean(y):.1f} | {fmt(p)} | "
                    f"{fmt(smallest_p_value(len(x), len(y)))} |"
                )
    return lines


def main(root: Path) -> None:
    items = runs(root)
    if not items:
        sys.exit(f"no transfer.json under {root}")
    methods = per_method(items)
    md = [f"# Downstream runs in {root}", "", *per_run_table(items), "", *method_table(methods), ""]
    md += comparison_table(methods)
    print("\n".join(md))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
