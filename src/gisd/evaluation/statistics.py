"""Statistics of a comparison over seeds: interval estimates, areas under curves, tests between methods.

Skill discovery is compared over a handful of seeds, so the report follows rliable (Agarwal et al.,
2021): the interquartile mean (IQM, the mean of the middle half of the seeds, robust to one outlying
seed) beside the mean, each with a 95 % percentile-bootstrap interval, and a permutation test of the
difference of means between two methods, exact (every split of the pooled seeds) where the splits are
few enough to enumerate. The bootstrap and the Monte-Carlo test are scipy.stats'; these functions fix the
statistic and the conventions, as plain functions of arrays.

    lo, hi = bootstrap_interval(finals, iqm)             # None for fewer than 2 seeds
    test = permutation_test(gisd_finals, metra_finals)   # two-sided, independent samples: p, kind, floor
    auc = area_under_curve(env_steps, coverage)          # the curve's mean height, in cells
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
"""Level of every bootstrap interval."""
RESAMPLES = 9999
"""Bootstrap resamples, and the random splits a Monte-Carlo permutation test draws."""
EXACT_SPLITS = 1_000_000
"""The most splits of the pooled seeds a permutation test enumerates (exact); beyond it, it draws `RESAMPLES`."""

# scipy 1.15 renamed the seed argument of its resampling functions from random_state to rng
_SEED_ARG = "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"


def mean(values, axis: int = -1):
    """The arithmetic mean along `axis`."""
    return np.mean(values, axis=axis)


def iqm(values, axis: int = -1):
    """Interquartile mean: the mean after trimming 25 % of the values at each end (scipy.stats.trim_mean)."""
    return stats.trim_mean(values, 0.25, axis=axis)


def bootstrap_interval(
    values, statistic: Callable = mean, *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
) -> tuple[float, float] | None:
    """The percentile-bootstrap interval of `statistic` over seeds (scipy.stats.bootstrap); None for < 2 values.

    The percentile method, as rliable uses, rather than scipy's default BCa: BCa's jackknife acceleration is
    undefined or erratic for the 2-5 seeds typical here, and degenerate for identical values.

    :param values: one number per seed.
    :param statistic: a function of (array, axis), e.g. `mean` or `iqm`.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size < 2:
        return None
    res = stats.bootstrap(
        (v,),
        statistic,
        n_resamples=resamples,
        vectorized=True,
        confidence_level=confidence,
        method="percentile",
        **{_SEED_ARG: np.random.default_rng(seed)},
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _difference_of_means(a, b, axis: int = -1):
    return np.mean(a, axis=axis) - np.mean(b, axis=axis)


def difference_interval(
    a, b, *, confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
) -> tuple[float, float] | None:
    """The percentile-bootstrap interval of mean(a) − mean(b) over two independent sets of seeds, each resampled
    on its own (scipy.stats.bootstrap, unpaired); None when either has fewer than 2 values."""
    a, b = (np.asarray(v, dtype=np.float64).ravel() for v in (a, b))
    if a.size < 2 or b.size < 2:
        return None
    res = stats.bootstrap(
        (a, b),
        _difference_of_means,
        n_resamples=resamples,
        vectorized=True,
        paired=False,
        confidence_level=confidence,
        method="percentile",
        **{_SEED_ARG: np.random.default_rng(seed)},
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


@dataclass(frozen=True)
class PermutationTest:
    """A two-sided permutation test's p-value, how it was computed, and the smallest p it could have given.

    `floor` is 2 / C(n_a + n_b, n_a) for an exact test (the observed split alone at one extreme) and the
    resolution 2 / (draws + 1) for a Monte-Carlo one; a p-value at its floor says only that the test could not
    have said more.
    """

    p: float
    exact: bool
    splits: int
    """Splits of the pooled seeds the p-value counts over: all of them (exact) or the draws (Monte-Carlo)."""
    floor: float

    @property
    def kind(self) -> str:
        return f"exact ({self.splits:,} splits)" if self.exact else f"Monte-Carlo ({self.splits:,} draws)"

    @property
    def at_floor(self) -> bool:
        return math.isclose(self.p, self.floor, rel_tol=1e-9)


def _subset_sums(values: np.ndarray, size: int) -> np.ndarray:
    """The sum of every `size`-element subset of `values`, each subset once: C(len(values), size) sums.

    Built value by value: the subsets of size k among the first i + 1 values are those among the first i, and
    those of size k − 1 among the first i with value i added.
    """
    by_size = [np.zeros(1)] + [np.empty(0)] * size
    for x in values:
        for k in range(size, 0, -1):
            by_size[k] = np.concatenate([by_size[k], by_size[k - 1] + x])
    return by_size[size]


def _exact_p_value(a: np.ndarray, b: np.ndarray) -> float:
    """2 · min(P(T ≤ t), P(T ≥ t)) over every split of the pooled values, T the difference of means.

    With the sample sizes fixed, mean(A) − mean(B) = S/n_a − (total − S)/n_b rises with A's sum S, so the tails
    are counted on the sums of the smaller sample's subsets (two-sided, either sample may be enumerated). Sums
    that differ only by rounding count as ties.
    """
    small = a if a.size <= b.size else b
    sums = _subset_sums(np.concatenate([a, b]), small.size)
    observed = small.sum()
    tie = 1e-12 * np.abs(np.concatenate([a, b])).sum()
    below, above = np.count_nonzero(sums <= observed + tie), np.count_nonzero(sums >= observed - tie)
    return float(min(1.0, 2 * min(below, above) / sums.size))


def permutation_test(a, b, *, resamples: int = RESAMPLES, seed: int = 0) -> PermutationTest:
    """Two-sided permutation test of the difference of means of two independent samples.

    Exact, by enumerating every split of the pooled values, when the splits number at most `EXACT_SPLITS`
    (10 against 10 seeds give 184,756); beyond that Monte-Carlo, `resamples` random splits
    (scipy.stats.permutation_test). Both use scipy's two-sided p-value, twice the smaller tail.

    :raises ValueError: a sample with fewer than 2 values.
    """
    a, b = (np.asarray(x, dtype=np.float64).ravel() for x in (a, b))
    if a.size < 2 or b.size < 2:
        raise ValueError(f"a permutation test needs at least 2 values per sample, got {a.size} and {b.size}")
    splits = math.comb(a.size + b.size, a.size)
    if splits <= EXACT_SPLITS:
        return PermutationTest(_exact_p_value(a, b), True, splits, smallest_p_value(a.size, b.size))
    res = stats.permutation_test(
        (a, b),
        _difference_of_means,
        permutation_type="independent",
        vectorized=True,
        alternative="two-sided",
        n_resamples=resamples,
        **{_SEED_ARG: np.random.default_rng(seed)},
    )
    return PermutationTest(float(res.pvalue), False, resamples, smallest_p_value(a.size, b.size, resamples))


def permutation_p_value(a, b, *, resamples: int = RESAMPLES, seed: int = 0) -> float:
    """The p-value of `permutation_test(a, b)`."""
    return permutation_test(a, b, resamples=resamples, seed=seed).p


def smallest_p_value(n_a: int, n_b: int, resamples: int = RESAMPLES) -> float:
    """The smallest two-sided p-value `permutation_test` can return for samples of n_a and n_b seeds.

    Exact: 2 / C(n_a + n_b, n_a), the observed split being the most extreme of the splits; Monte-Carlo:
    2 / (resamples + 1), the observed split counted once in each tail among the draws.
    """
    splits = math.comb(n_a + n_b, n_a)
    return min(1.0, 2 / splits if splits <= EXACT_SPLITS else 2 / (resamples + 1))


def holm_adjusted(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of p-values tested together, in their order.

    The k-th smallest of m is multiplied by m − k + 1 and kept at least the adjusted value before it (capped at
    1); an adjusted p below α rejects with a family-wise error rate of at most α, like Bonferroni's m · p
    but never larger than it.
    """
    p = np.asarray(p_values, dtype=np.float64)
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, p[order] * (p.size - np.arange(p.size)))
    adjusted = np.empty_like(p)
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted.tolist()


def area_under_curve(steps, values, start: float | None = None, end: float | None = None) -> float:
    """Trapezoid area under a curve over [start, end], divided by end − start: its mean height there.

    For coverage against env steps this reads in cells: the coverage a method held on average along
    training. The curve is interpolated linearly at `start` and `end` (default its first and last step).

    :raises ValueError: fewer than 2 points, or [start, end] not inside the curve's steps.
    """
    x, y = np.asarray(steps, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if x.size < 2:
        raise ValueError(f"an area under a curve needs at least 2 points, got {x.size}")
    start = x[0] if start is None else float(start)
    end = x[-1] if end is None else float(end)
    if not x[0] <= start < end <= x[-1]:
        raise ValueError(f"[{start:g}, {end:g}] is not a range inside the curve's steps [{x[0]:g}, {x[-1]:g}]")
    inside = (x > start) & (x < end)
    xs = np.concatenate([[start], x[inside], [end]])
    ys = np.interp(xs, x, y)
    return float(np.trapezoid(ys, xs) / (end - start))


def steps_to_reach(steps, values, level: float) -> float | None:
    """The first step whose value is at or above `level` (None if none is)."""
    hit = np.flatnonzero(np.asarray(values, dtype=np.float64) >= level)
    return float(np.asarray(steps)[hit[0]]) if hit.size else None


def median_steps_to_reach(per_seed: Sequence[float | None]) -> tuple[float | None, int]:
    """(median over the seeds that reached the level, how many did); (None, 0) when none did."""
    reached = [s for s in per_seed if s is not None]
    return (float(np.median(reached)) if reached else None), len(reached)


@dataclass(frozen=True)
class Summary:
    """One measure of a method over its seeds: the values, mean and IQM with their bootstrap intervals."""

    values: tuple[float, ...]
    mean: float
    mean_interval: tuple[float, float] | None
    iqm: float
    iqm_interval: tuple[float, float] | None

    @property
    def n(self) -> int:
        return len(self.values)


def summarise(values, seed: int = 0) -> Summary | None:
    """Mean and IQM of one value per seed, each with a 95 % bootstrap interval; None for no values."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        return None
    return Summary(
        tuple(v.tolist()),
        float(v.mean()),
        bootstrap_interval(v, mean, seed=seed),
        float(iqm(v)),
        bootstrap_interval(v, iqm, seed=seed),
    )
