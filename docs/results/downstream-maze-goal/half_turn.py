"""Two readings of the committed transfer.json files, made after summary.md had been read (post hoc):

- the equivariant high level's return on the quadrants it never saw, against standing still (which earns 0 in
  every episode): the seeds' means with a bootstrap interval, and an exact sign-flip permutation test of the
  mean over the 6 seeds (scipy.stats.permutation_test, 2^6 sign patterns, floor 2/64);
- a plain high level's gap between the trained quadrant 1 and its half-turn image, quadrant 3: |q3 − q1| by seed
  over GISD's skills and over METRA's, and an exact permutation test between the two (gisd.evaluation.statistics,
  924 splits, floor 2/924). The half turn was picked out because summary.md showed it; the test is post hoc.

    .venv/bin/python docs/results/downstream-maze-goal/half_turn.py docs/results/downstream-maze-goal \
        > docs/results/downstream-maze-goal/half-turn.txt
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from gisd.evaluation.statistics import bootstrap_interval, permutation_test


def returns(root: Path, prefix: str) -> list[dict[str, float]]:
    """Per seed, the deterministic high level's mean return on each quadrant."""
    runs = sorted(root.glob(f"{prefix}-seed*/transfer.json"))
    return [{q: v["return"] for q, v in json.loads(p.read_text())["quadrants"].items()} for p in runs]


def sign_flip_p(values: np.ndarray) -> float:
    """Two-sided exact test that the values' mean is 0, over every pattern of signs."""
    res = stats.permutation_test(
        (values,), np.mean, permutation_type="samples", n_resamples=np.inf, alternative="two-sided"
    )
    return float(res.pvalue)


def main(root: Path) -> None:
    eq = returns(root, "gisd-equivariant")
    unseen = np.array([np.mean([r[q] for q in "234"]) for r in eq])
    lo, hi = bootstrap_interval(unseen)
    print("equivariant high level over GISD's skills, mean return on the unseen quadrants 2-4, by seed:")
    print("  " + ", ".join(f"{v:.2f}" for v in unseen))
    print(f"  mean {unseen.mean():.1f} [{lo:.1f}, {hi:.1f}]; standing still earns 0 in every episode")
    patterns = 2**unseen.size
    print(
        f"  sign-flip permutation test against 0: p = {sign_flip_p(unseen):.3g} "
        f"(exact, {patterns} sign patterns, smallest attainable {2 / patterns:.2g})"
    )
    gaps = {}
    for skills, prefix in (("GISD", "gisd-plain-high-level"), ("METRA", "metra")):
        rs = returns(root, prefix)
        gaps[skills] = np.array([abs(r["3"] - r["1"]) for r in rs])
        quarter = [abs(r["4"] - r["2"]) for r in rs]
        print(f"plain high level over {skills}'s skills, by seed:")
        print("  |q3 - q1| (half turn of the trained quadrant): " + ", ".join(f"{v:.1f}" for v in gaps[skills]))
        print("  |q4 - q2| (the two quarter turns, a half turn apart): " + ", ".join(f"{v:.1f}" for v in quarter))
    test = permutation_test(gaps["GISD"], gaps["METRA"])
    reached = ", reached" if test.at_floor else ""
    print(
        f"|q3 - q1|, GISD's skills against METRA's (post hoc): difference of means "
        f"{gaps['GISD'].mean() - gaps['METRA'].mean():.1f}, p = {test.p:.2g} "
        f"({test.kind}; smallest attainable {test.floor:.2g}{reached})"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1]))
