"""The tables of a report: coverage, env steps to reach coverage levels, symmetry, permutation tests of the
methods against each other, and downstream returns; each a list of Markdown lines."""

from __future__ import annotations

import numpy as np

from gisd.agents.methods import method_named
from gisd.evaluation import statistics as st
from gisd.evaluation.report_format import estimate, md_table, num, reach_cell
from gisd.evaluation.report_references import REFERENCE_DRAWS, REFERENCE_NAMES
from gisd.evaluation.report_runs import metric_series
from gisd.evaluation.report_seeds import TRANSFER_COLUMNS, SeedNumbers


def coverage_table(numbers: dict[str, list[SeedNumbers]], refs: dict | None, auc_range) -> list[str]:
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
                estimate([n.final for n in done]),
                estimate([n.final for n in done], "iqm"),
                estimate([n.auc for n in ns]),
                estimate([100 * n.frac for n in ns if n.frac is not None]),
            ]
            + ([estimate([n.dead_ends for n in ns if n.dead_ends is not None])] if dead_ends else [])
        )
    for key, ref in (refs or {}).items():
        frac = ref.get("frac_mean")
        rows.append(
            [
                f"*{REFERENCE_NAMES.get(key, key)} (reference)*",
                f"{REFERENCE_DRAWS} draws",
                "–",
                "–",
                f"{num(ref['mean'])} ± {num(ref.get('std', 0.0), 2)} (std over draws)",
                "–",
                "–",
                num(100 * frac) if frac is not None else "–",
            ]
            + ([num(ref["dead_ends_mean"]) if ref.get("dead_ends_mean") is not None else "–"] if dead_ends else [])
        )
    return md_table(head, rows)


def reach_table(numbers: dict[str, list[SeedNumbers]], levels: list[tuple[float, str]]) -> list[str]:
    """The env steps each method needs to reach each level, `levels` being [(cells, its column header)]."""
    if not levels:
        return []
    head = ["method"] + [header for _, header in levels]
    rows = []
    for name, ns in numbers.items():
        series = [metric_series(n.run, "coverage") for n in ns]
        rows.append([name] + [reach_cell([st.steps_to_reach(x, y, lv) for x, y in series]) for lv, _ in levels])
    return [
        "Env steps to reach a coverage level: per seed the first evaluation at or above it; the median over "
        "the seeds that reached it, and how many did.",
        "",
    ] + md_table(head, rows)


def orbit_cell(orbits: list[dict | None]) -> str:
    defined = [o for o in orbits if o and o.get("defined", True) and "orbit_error" in o]
    if defined:
        steps = "/".join(map(str, sorted({o["summary_step"] for o in defined if "summary_step" in o})))
        error = estimate([o["orbit_error"] for o in defined], digits=2)
        return f"{error}, step {steps}, {len(defined)}/{len(orbits)} seeds"
    return "undefined" if any(o and not o.get("defined", True) for o in orbits) else "–"


def symmetry_table(numbers: dict[str, list[SeedNumbers]]) -> list[str]:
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
            [name, orbit_cell(orbits)]
            + [
                estimate([(o or {}).get(k) for o in orbits], digits=2)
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
    ] + md_table(head, rows)


COMPARED = {
    "final coverage (cells)": lambda n: n.final,
    "AUC (cells)": lambda n: n.auc,
    "dead ends reached": lambda n: n.dead_ends,
    "skill-set asymmetry, cells": lambda n: (n.orbit or {}).get("set_asymmetry_cells"),
    "skill-set asymmetry, trajectories": lambda n: (n.orbit or {}).get("set_asymmetry_trajectories"),
    "downstream return, goals everywhere": lambda n: n.transfer_value("everywhere", "return"),
    "downstream return minus a random skill's": lambda n: n.transfer_value("everywhere", "over_random_skill"),
    "transfer: images − trained quadrant return": lambda n: n.transfer_value("transfer", "gap"),
}
"""The measures on which each GISD method is tested against METRA."""


def is_baseline_method(name: str) -> bool:
    """Whether `name`, the `algo` of a run's config, is the baseline every GISD method is tested against."""
    return method_named(name).baseline


def comparison_pairs(algos: dict[str, str]) -> list[tuple[str, str]]:
    """(first, second) method pairs to test: every GISD method against METRA, then every pair of GISD methods
    (Equivariant SAC first, where it is one of them: the variants are read against it)."""
    metra = [m for m in algos if is_baseline_method(algos[m])]
    gisd = sorted(
        (g for g in algos if not is_baseline_method(algos[g])),
        key=lambda g: (g != "gisd-equivariant" and not g.endswith(" gisd-equivariant"), g),
    )
    pairs = [(g, m) for g in gisd for m in metra]
    pairs += [(b, a) for i, a in enumerate(gisd) for b in gisd[i + 1 :]]
    return pairs


def p_cell(test: st.PermutationTest) -> str:
    """The p-value to 2 digits, marked where it is the smallest its test can give."""
    return num(test.p, 2) + (" (the floor)" if test.at_floor else "")


def comparison_table(numbers: dict[str, list[SeedNumbers]], algos: dict[str, str]) -> list[str]:
    rows, tests = [], []
    for first, second in comparison_pairs(algos):
        for measure, value in COMPARED.items():
            a = [v for v in map(value, numbers[first]) if v is not None]
            b = [v for v in map(value, numbers[second]) if v is not None]
            if not a or not b:
                continue
            test = st.permutation_test(a, b) if len(a) > 1 and len(b) > 1 else None
            tests.append(test)
            cells = [p_cell(test), test.kind, num(test.floor, 2)] if test else ["– (needs ≥ 2 seeds each)", "–", "–"]
            rows.append(
                [f"{first} vs {second}", measure, num(np.mean(a) - np.mean(b)), f"{len(a)} vs {len(b)}", *cells]
            )
    if not rows:
        return []
    done = [t for t in tests if t is not None]
    holm = iter(st.holm_adjusted([t.p for t in done]))
    measures = [row[1] for row, test in zip(rows, tests, strict=True) if test is not None]
    within = {m: iter(st.holm_adjusted([t.p for t, n in zip(done, measures) if n == m])) for m in set(measures)}
    for row, test in zip(rows, tests, strict=True):
        row.append(num(next(holm), 2) if test else "–")
        k = measures.count(row[1])
        row.append(f"{num(next(within[row[1]]), 2)} ({k} test{'s' if k > 1 else ''})" if test else "–")
    head = [
        "comparison (A vs B)",
        "measure",
        "difference of means (A − B)",
        "seeds",
        "p (permutation test)",
        "test",
        "smallest attainable p",
        f"Holm-adjusted p (over the {len(done)} tests)",
        "Holm-adjusted p within its measure",
    ]
    return [
        "Each GISD method against METRA, and the GISD methods against each other: two-sided permutation test of "
        "the difference of means over independent seeds, twice the smaller tail. It is exact, over every split "
        f"of the pooled seeds, when the splits number at most {st.EXACT_SPLITS:,}, and Monte-Carlo over "
        f"{st.RESAMPLES:,} random splits (scipy.stats.permutation_test) beyond. The smallest attainable p is "
        "2 / C(n + m, n) for an exact test with n and m seeds and the resolution 2 / (draws + 1) for a "
        "Monte-Carlo one; a p marked (the floor) is that smallest value. The last column corrects for the "
        "table's tests together (Holm's step-down method, family-wise error rate): read an uncorrected p below "
        "0.05 whose adjusted p is not as a lead, not as a finding. The last corrects within each measure only, "
        "over its comparisons: the family for a protocol that names one measure per claim in advance (with n "
        "tests the smallest adjusted p is n times the floor, so a table of many measures over few seeds can "
        "reject nothing as a whole).",
        "",
    ] + md_table(head, rows)


def transfer_table(numbers: dict[str, list[SeedNumbers]]) -> list[str]:
    """The downstream evaluations (transfer.json) over seeds: the return on unrestricted goals beside the random
    skill's and standing still's on the same episodes, and the return of a high level trained on one quadrant
    there and on its images under the group."""
    if not any(n.transfer for ns in numbers.values() for n in ns):
        return []
    rows = []
    for name, ns in numbers.items():
        cells = []
        for kind, key in TRANSFER_COLUMNS:
            vals = [v for v in (n.transfer_value(kind, key) for n in ns) if v is not None]
            cells.append(estimate(vals) + (f", {len(vals)}/{len(ns)} seeds" if vals else ""))
        rows.append([name, *cells])
    trained_on = sorted(
        {q for ns in numbers.values() for n in ns if (q := n.transfer_value("transfer", "trained_on")) is not None}
    )
    quadrant = f"quadrant {'/'.join(trained_on)}" if trained_on else "one quadrant"
    head = [
        "method",
        "goals everywhere: return [95 % CI]",
        "random skill [95 % CI]",
        "stand still [95 % CI]",
        f"trained on {quadrant}: return there [95 % CI]",
        "on its images under the group [95 % CI]",
        "images − trained [95 % CI]",
    ]
    return [
        "Downstream evaluation (each run's downstream*/transfer.json): the deterministic high level's mean return "
        "over its evaluation episodes, one number per seed, and on the same episodes a random skill's and "
        "standing still's; then the high level trained on one quadrant's goals only, on that quadrant and on "
        "its images under the group, which it never saw.",
        "",
    ] + md_table(head, rows)


def downstream_table(numbers: dict[str, list[SeedNumbers]], downstream: dict) -> list[str]:
    names = {str(n.run) for ns in numbers.values() for n in ns}
    tasks = sorted(t for t, owners in downstream.items() if names & set(owners))
    if not tasks:
        return []
    rows = []
    for name, ns in numbers.items():
        row = [name]
        for t in tasks:
            vals = [downstream[t][str(n.run)] for n in ns if str(n.run) in downstream[t]]
            row.append(estimate(vals) + (f", {len(vals)}/{len(ns)} seeds" if vals else ""))
        rows.append(row)
    return ["Downstream: the last return each high-level run logged in training (its metrics.csv).", ""] + md_table(
        ["method"] + [f"downstream return ({t}) [95 % CI]" for t in tasks], rows
    )
