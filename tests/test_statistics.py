"""The statistics of a comparison over seeds and the set-level symmetry measure, as the report states them:
a permutation test cannot tell a method from itself and separates clearly different ones; a bootstrap
interval holds its estimate and narrows with seeds; IQM, AUC and steps-to-reach are the hand-computed
numbers; a skill set closed under C4 has no set asymmetry whatever its indexing, a one-sided set a large one."""

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from gisd.envs.arena import arena_symmetry
from gisd.evaluation import statistics as st
from gisd.evaluation.set_symmetry import (
    cell_set_asymmetry,
    set_asymmetry,
    skill_set_asymmetry,
    trajectory_set_asymmetry,
)
from gisd.groups import CyclicGroup, DihedralGroup, signed_permutation_representation

C4 = CyclicGroup(4)
QUARTER_TURN = signed_permutation_representation(C4, [([1, 0], [1, -1])])  # (x, y) -> (-y, x)


# ------------------------------------------------------------------ permutation test
def test_a_permutation_test_cannot_tell_a_set_of_runs_from_itself():
    finals = np.array([410.0, 203.0, 198.0, 316.0])
    assert st.permutation_p_value(finals, finals.copy()) == pytest.approx(1.0)


def test_a_permutation_test_separates_clearly_different_methods():
    rng = np.random.default_rng(0)
    gisd, metra = 300 + 10 * rng.standard_normal(10), 200 + 10 * rng.standard_normal(10)
    assert st.permutation_p_value(gisd, metra) < 0.01
    assert st.permutation_p_value(metra, gisd) < 0.01  # two-sided


def test_four_seeds_against_four_cannot_reach_below_two_in_seventy():
    assert st.smallest_p_value(4, 4) == pytest.approx(2 / 70)
    # fully separated 4 against 4: the exact test over all 70 splits gives exactly that bound
    assert st.permutation_p_value([10, 11, 12, 13], [0, 1, 2, 3]) == pytest.approx(2 / 70)
    assert st.smallest_p_value(20, 20) == pytest.approx(2 / (st.RESAMPLES + 1))


def brute_force_p_value(a, b) -> float:
    """Twice the smaller tail of mean(A) − mean(B) over every split of the pooled values, written out."""
    pooled, n = list(a) + list(b), len(a)
    observed = np.mean(a) - np.mean(b)
    diffs = []
    for chosen in itertools.combinations(range(len(pooled)), n):
        rest = [pooled[i] for i in range(len(pooled)) if i not in chosen]
        diffs.append(np.mean([pooled[i] for i in chosen]) - np.mean(rest))
    diffs = np.array(diffs)
    below = np.count_nonzero(diffs <= observed + 1e-9)
    above = np.count_nonzero(diffs >= observed - 1e-9)
    return min(1.0, 2 * min(below, above) / len(diffs))


SMALL_SAMPLES = [
    ([3.1, 0.4, 2.2], [1.0, 5.3, 4.4, 2.9]),
    ([0.0, 0.0, 2.0, 5.0, 1.0], [2.0, 2.0, 5.0, 3.0]),  # integers with ties, as dead ends
    ([7.0, 9.5], [1.0, 2.0, 8.0, 3.5, 4.0, 0.5]),
    ([1.0, 2.0, 3.0, 4.0], [1.5, 2.5, 3.5, 4.5]),
    ([0.3, 0.6, 0.1], [0.7, 0.2, 0.5, 0.4]),  # ties that rounding splits: 0.3 + 0.6 + 0.1 gives 0.9999999999999999
]


@pytest.mark.parametrize("a, b", SMALL_SAMPLES)
def test_the_exact_p_value_is_the_count_over_every_split(a, b):
    test = st.permutation_test(a, b)
    assert test.exact and test.splits == math.comb(len(a) + len(b), len(a))
    assert test.p == pytest.approx(brute_force_p_value(a, b), rel=1e-12)
    assert st.permutation_test(b, a).p == pytest.approx(test.p, rel=1e-12)  # two-sided: either order


@pytest.mark.parametrize("n_a, n_b, integers", [(5, 7, False), (6, 6, True), (3, 9, False)])
def test_the_exact_p_value_is_scipys_exact_permutation_test(n_a, n_b, integers):
    rng = np.random.default_rng(n_a * n_b)
    a, b = rng.normal(0.5, 1.0, n_a), rng.normal(0.0, 1.0, n_b)
    if integers:
        a, b = np.round(3 * a), np.round(3 * b)
    ref = stats.permutation_test(
        (a, b),
        lambda x, y, axis=-1: np.mean(x, axis=axis) - np.mean(y, axis=axis),
        permutation_type="independent",
        vectorized=True,
        n_resamples=np.inf,
    )
    assert st.permutation_p_value(a, b) == pytest.approx(ref.pvalue, rel=1e-12)


def test_ten_seeds_against_ten_are_tested_exactly_down_to_two_in_184756():
    assert math.comb(20, 10) == 184_756 <= st.EXACT_SPLITS
    assert st.smallest_p_value(10, 10) == pytest.approx(2 / 184_756)
    test = st.permutation_test(np.arange(10.0) + 100, np.arange(10.0))  # every A above every B
    assert (test.exact, test.splits, test.kind) == (True, 184_756, "exact (184,756 splits)")
    assert test.p == pytest.approx(2 / 184_756) and test.floor == pytest.approx(2 / 184_756) and test.at_floor
    # A's smallest and B's largest swapped: only the fully separated split lies further out, on each side
    moved = st.permutation_test([9.0, *range(101, 110)], [100.0, *range(9)])
    assert moved.p == pytest.approx(4 / 184_756) and not moved.at_floor


def test_unequal_samples_have_the_floor_of_their_splits():
    test = st.permutation_test([10.0, 11.0, 12.0], [0.0, 1.0, 2.0, 3.0, 4.0])
    assert test.p == pytest.approx(2 / 56) == st.smallest_p_value(3, 5) and test.at_floor


def test_beyond_the_enumeration_limit_the_test_draws_and_its_floor_is_its_resolution():
    assert math.comb(24, 12) > st.EXACT_SPLITS
    test = st.permutation_test(np.arange(12.0) + 100, np.arange(12.0))
    assert (test.exact, test.splits, test.kind) == (False, st.RESAMPLES, "Monte-Carlo (9,999 draws)")
    assert test.p == pytest.approx(2 / (st.RESAMPLES + 1)) == test.floor and test.at_floor


def test_holm_multiplies_the_kth_smallest_of_m_by_m_minus_k_plus_one_and_keeps_the_order():
    # sorted: 0.005·4 = 0.02, 0.01·3 = 0.03, 0.03·2 = 0.06, 0.04·1 = 0.04 -> kept at 0.06
    assert st.holm_adjusted([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert st.holm_adjusted([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # capped at 1
    assert st.holm_adjusted([0.048]) == pytest.approx([0.048])  # one test: nothing to correct


def test_a_permutation_test_refuses_a_single_seed():
    with pytest.raises(ValueError, match="at least 2"):
        st.permutation_p_value([1.0], [2.0, 3.0])


# ------------------------------------------------------------------ bootstrap, IQM
@pytest.mark.parametrize("statistic", [st.mean, st.iqm])
def test_the_bootstrap_interval_holds_its_estimate_and_narrows_with_more_seeds(statistic):
    rng = np.random.default_rng(1)
    widths = []
    for n in (4, 16, 64):
        values = 250 + 50 * rng.standard_normal(n)
        lo, hi = st.bootstrap_interval(values, statistic)
        assert lo <= float(statistic(values)) <= hi
        widths.append(hi - lo)
    assert widths[0] > widths[1] > widths[2]


def test_no_interval_from_one_seed():
    assert st.bootstrap_interval([410.0]) is None
    s = st.summarise([410.0])
    assert (s.n, s.mean, s.iqm, s.mean_interval, s.iqm_interval) == (1, 410.0, 410.0, None, None)


def test_identical_seeds_give_a_point_interval():
    assert st.bootstrap_interval([3.0, 3.0, 3.0]) == (3.0, 3.0)


def test_iqm_is_the_mean_of_the_middle_half():
    values = np.array([100.0, 1, 7, 2, 6, 3, 5, 4])  # sorted 1..7, 100: the middle half is 3, 4, 5, 6
    assert st.iqm(values) == pytest.approx(4.5)
    assert st.mean(values) == pytest.approx(16.0)  # the outlier moves the mean, not the IQM


# ------------------------------------------------------------------ curves
def test_the_area_under_a_curve_is_the_trapezoid_over_the_step_range():
    steps, cells = [0, 10, 30], [0, 10, 10]
    assert st.area_under_curve(steps, cells) == pytest.approx((0.5 * 10 * 10 + 20 * 10) / 30)
    # a sub-range is interpolated at its ends: 5 cells at step 5
    assert st.area_under_curve(steps, cells, 5, 30) == pytest.approx((0.5 * (5 + 10) * 5 + 20 * 10) / 25)
    assert st.area_under_curve([0, 100], [7, 7]) == pytest.approx(7.0)  # a flat curve reads as its height
    with pytest.raises(ValueError, match="inside"):
        st.area_under_curve(steps, cells, 0, 40)


def test_steps_to_reach_is_the_first_evaluation_at_or_above_the_level():
    steps, cells = [0, 800, 1600, 2400], [0, 5, 12, 9]
    assert st.steps_to_reach(steps, cells, 10) == 1600
    assert st.steps_to_reach(steps, cells, 12) == 1600  # at, not only above
    assert st.steps_to_reach(steps, cells, 0) == 0  # an epoch-0 evaluation counts
    assert st.steps_to_reach(steps, cells, 13) is None
    assert st.median_steps_to_reach([1600, None, 800, 2400]) == (1600, 3)
    assert st.median_steps_to_reach([None, None]) == (None, 0)


# ------------------------------------------------------------------ set-level symmetry
def base_trajectories(steps: int = 40) -> np.ndarray:
    """Three skills from near the origin: a curve, a straight dash and a hook (3, T+1, 2), off the cell edges."""
    t = np.linspace(0, 1, steps + 1)[:, None]
    start = np.array([0.03, 0.07])
    curve = start + np.hstack([12 * t, 5 * t**2])
    dash = start + np.hstack([3 * t, 9 * t])
    hook = start + np.hstack([7 * np.sin(3 * t), -4 * t])
    return np.stack([curve, dash, hook])


def orbit_of(xy: np.ndarray) -> np.ndarray:
    """The trajectories and their four quarter turns (12 for three)."""
    return np.concatenate([QUARTER_TURN.apply(g, xy) for g in C4.elements])


def test_a_skill_set_closed_under_quarter_turns_has_no_set_asymmetry():
    xy = orbit_of(base_trajectories())
    assert xy.shape == (12, 41, 2)
    m = set_asymmetry(xy, QUARTER_TURN)
    assert m["set_asymmetry_cells"] == 0.0 and m["set_asymmetry_trajectories"] == pytest.approx(0.0, abs=1e-12)
    assert set(m["set_asymmetry_by_element"]) == {repr(g) for g in C4.elements[1:]} and m["set_skills"] == 12


def test_the_set_measure_ignores_which_skill_is_which():
    """METRA's skills are not indexed equivariantly; a shuffled symmetric set is still symmetric."""
    xy = orbit_of(base_trajectories())[np.random.default_rng(0).permutation(12)]
    m = set_asymmetry(xy, QUARTER_TURN)
    assert m["set_asymmetry_cells"] == 0.0 and m["set_asymmetry_trajectories"] == pytest.approx(0.0, abs=1e-12)


def test_a_one_sided_skill_set_has_a_large_set_asymmetry():
    t = np.linspace(0, 10, 41)
    angles = np.linspace(-0.3, 0.3, 12)  # all twelve skills go to +x
    xy = np.stack([np.stack([0.05 + t * np.cos(a), 0.05 + t * np.sin(a)], axis=-1) for a in angles])
    m = set_asymmetry(xy, QUARTER_TURN)
    assert m["set_asymmetry_cells"] > 0.9
    assert m["set_asymmetry_trajectories"] > 0.5
    quarter, half = (trajectory_set_asymmetry(xy, QUARTER_TURN, C4.element(k)) for k in (1, 2))
    assert half > quarter  # the half turn sends the set furthest from itself


def test_a_set_symmetric_under_rotations_is_not_symmetric_under_mirrors():
    D4 = DihedralGroup(4)
    rep = signed_permutation_representation(D4, [([1, 0], [1, -1]), ([0, 1], [1, -1])])  # turn; mirror y -> -y
    xy = orbit_of(base_trajectories())  # the C4 orbit of a chiral set
    by = set_asymmetry(xy, rep)["set_asymmetry_by_element"]
    rotations = [repr(g) for g in D4.elements[1:4]]
    mirrors = [repr(g) for g in D4.elements[4:]]
    assert all(by[g]["cells"] == 0.0 for g in rotations)
    assert all(by[g]["cells"] > 0.1 and by[g]["trajectories"] > 0.05 for g in mirrors)
    assert cell_set_asymmetry(xy, rep, D4.element(0, 1)) == by[mirrors[0]]["cells"]


def test_the_arena_declares_the_action_the_set_measure_uses_and_without_one_it_is_undefined():
    xy = orbit_of(base_trajectories())
    assert skill_set_asymmetry(xy, arena_symmetry())["set_asymmetry_cells"] == 0.0
    assert skill_set_asymmetry(xy, None) == {"set_asymmetry_cells": None, "set_asymmetry_trajectories": None}


def test_the_report_tests_every_gisd_method_against_metra_and_the_gisd_variants_against_equivariant_sac():
    from gisd.evaluation.report import comparison_pairs

    algos = {
        "maze metra": "metra",
        "maze gisd-partial": "gisd",
        "maze gisd-equivariant": "gisd",
        "maze gisd-equivariant[trivial,rot1]": "gisd",
    }
    pairs = comparison_pairs(algos)
    assert pairs[:3] == [
        ("maze gisd-equivariant", "maze metra"),
        ("maze gisd-equivariant[trivial,rot1]", "maze metra"),
        ("maze gisd-partial", "maze metra"),
    ]
    assert ("maze gisd-partial", "maze gisd-equivariant") in pairs
    assert ("maze gisd-equivariant[trivial,rot1]", "maze gisd-equivariant") in pairs
    assert len(pairs) == 3 + 3 and all(a != b for a, b in pairs)
    assert comparison_pairs({"arena metra": "metra"}) == []


def test_difference_interval_brackets_the_difference_of_means_and_resamples_each_side_alone():
    a, b = [10.0, 11.0, 12.0, 13.0], [0.0, 1.0, 2.0]
    lo, hi = st.difference_interval(a, b)
    assert lo < 10.5 < hi  # mean(a) − mean(b), inside: a − b, not b − a
    # the extremes of resampling each side alone: all of a's lowest minus all of b's highest, and the reverse
    assert 10.0 - 2.0 <= lo and hi <= 13.0 - 0.0
    assert st.difference_interval([5.0, 5.0], [1.0, 1.0]) == (4.0, 4.0)
    # unpaired: b's spread widens the interval though a has none (a paired bootstrap would need equal sizes)
    lo, hi = st.difference_interval([5.0, 5.0], [0.0, 2.0, 4.0])
    assert lo < 3.0 < hi and hi - lo > 1.0
    assert st.difference_interval([1.0], [1.0, 2.0]) is None
