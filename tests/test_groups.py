"""The group machinery: groups, representations and decompositions are exact."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import block_diag

from gisd.groups import (
    CyclicGroup,
    DihedralGroup,
    Representation,
    direct_sum,
    regular_representation,
    signed_permutation_representation,
)

GROUPS = [
    CyclicGroup(1),
    CyclicGroup(2),
    CyclicGroup(4),
    CyclicGroup(8),
    CyclicGroup(5),
    DihedralGroup(1),
    DihedralGroup(4),
    DihedralGroup(3),
]
IDS = [G.name for G in GROUPS]


def ant_like_rep():
    """A signed permutation of C4 shaped like a robot's: a planar vector and four legs with a sign pattern."""
    C4 = CyclicGroup(4)
    s = [1, -1, -1, 1]
    perm = [1, 0] + [2 + (2 * k + 2) % 8 + j for k in range(4) for j in range(2)]
    signs = [-1, 1] + [v for k in range(4) for v in (1, s[k] * s[(k + 1) % 4])]
    return signed_permutation_representation(C4, [(perm, signs)], name="legs")


def all_reps(G):
    reps = list(G.irreps()) + [regular_representation(G), direct_sum(list(G.irreps())), G.regular_representation() * 3]
    if G == CyclicGroup(4):
        reps.append(ant_like_rep())
    return reps


def assert_homomorphism(rep):
    G = rep.group
    for a in G:
        m = rep(a)
        np.testing.assert_allclose(m.T @ m, np.eye(rep.size), atol=1e-12, err_msg=f"{rep.name}({a}) not orthogonal")
        for b in G:
            np.testing.assert_allclose(
                rep(a) @ rep(b), rep(a * b), atol=1e-12, err_msg=f"{rep.name}: ρ({a})ρ({b}) ≠ ρ({a * b})"
            )


@pytest.mark.parametrize("G", GROUPS, ids=IDS)
def test_group_axioms(G):
    e = G.identity
    assert len(G.elements) == G.order == len(set(G.elements))
    for a in G:
        assert a * e == a == e * a
        assert a * ~a == e == ~a * a
        for b in G:
            assert (a * b) in G.elements
            for c in G:
                assert (a * b) * c == a * (b * c)
    assert G.elements[0] == e and all(g.index == i for i, g in enumerate(G.elements))


@pytest.mark.parametrize("G", GROUPS, ids=IDS)
def test_every_representation_is_an_orthogonal_homomorphism(G):
    for rep in all_reps(G):
        assert_homomorphism(rep)


@pytest.mark.parametrize("G", GROUPS, ids=IDS)
def test_irreps_are_irreducible_and_complete(G):
    """Σ_ρ d_ρ² / c_ρ = |G| and ⟨χ_ρ, χ_ρ⟩ = c_ρ: the real irreps are distinct, irreducible and all there."""
    irr = G.irreps()
    assert sum(r.dim**2 / r.endomorphism_dim for r in irr) == G.order
    chars = np.array([[np.trace(r(g)) for g in G] for r in irr])
    gram = chars @ chars.T / G.order
    np.testing.assert_allclose(gram, np.diag([r.endomorphism_dim for r in irr]), atol=1e-12)


@pytest.mark.parametrize("G", GROUPS, ids=IDS)
def test_decomposition_reconstructs_the_representation(G):
    for rep in all_reps(G):
        irreps, Q = rep.decompose()
        np.testing.assert_allclose(Q.T @ Q, np.eye(rep.size), atol=1e-9)
        for g in G:
            np.testing.assert_allclose(Q @ block_diag(*[r(g) for r in irreps]) @ Q.T, rep(g), atol=1e-9)


def test_regular_representation_contains_each_irrep_by_its_dimension():
    for G in GROUPS:
        reg = regular_representation(G)
        for r in G.irreps():
            assert reg.multiplicity(r) == r.dim // r.endomorphism_dim


def test_ant_observation_decomposition_matches_reference_counts():
    """Ant's 29-d observation is 9 trivial + 8 frequency-1 + 4 sign irreps of C4."""
    C4 = CyclicGroup(4)
    s = [1, -1, -1, 1]
    perm, signs = [], []
    # x, y, z, quaternion (w, x, y, z), 4 × (hip, ankle); then vx, vy, vz, wx, wy, wz, 4 × (hip', ankle')
    block = lambda off: ([off + 1, off + 0], [-1, 1])  # noqa: E731

    def legs(off):
        p = [off + (2 * k + 2) % 8 + j for k in range(4) for j in range(2)]
        sg = [v for k in range(4) for v in (1, s[k] * s[(k + 1) % 4])]
        return p, sg

    parts = [
        block(0),
        ([2], [1]),
        ([3, 5, 4, 6], [1, 1, -1, 1]),
        legs(7),
        block(15),
        ([17], [1]),
        block(18),
        ([20], [1]),
        legs(21),
    ]
    for p, sg in parts:
        perm += p
        signs += sg
    rep = signed_permutation_representation(C4, [(perm, signs)])
    assert_homomorphism(rep)
    counts = {r.name: rep.multiplicity(r) for r in C4.irreps()}
    assert counts == {"trivial": 9, "rot1": 8, "sign": 4}


def test_signed_permutation_and_abs():
    rep = ant_like_rep()
    assert rep.is_signed_permutation and not rep.is_permutation
    a = rep.abs()
    assert a.is_permutation
    for g in rep.group:
        np.testing.assert_array_equal(np.abs(rep(g)), a(g))
    x = np.random.default_rng(0).normal(size=(3, rep.size))
    for g in rep.group:
        np.testing.assert_allclose(rep.apply(g, x), x @ rep(g).T, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(GROUPS), st.lists(st.integers(0, 7), min_size=1, max_size=4), st.integers(0, 2**31 - 1))
def test_direct_sums_act_blockwise(G, picks, seed):
    irr = G.irreps()
    parts = [irr[p % len(irr)] for p in picks] + [regular_representation(G)]
    rep = direct_sum(parts)
    assert_homomorphism(rep)
    x = np.random.default_rng(seed).normal(size=rep.size)
    for g in G:
        expected = np.concatenate(
            [p(g) @ chunk for p, chunk in zip(parts, np.split(x, np.cumsum([p.size for p in parts])[:-1]))]
        )
        np.testing.assert_allclose(rep.apply(g, x), expected, atol=1e-12)


def test_from_generators_extends_to_the_whole_group():
    C8 = CyclicGroup(8)
    rot = C8.irrep(1)
    rep = Representation.from_generators(C8, [rot(C8.generators[0])])
    np.testing.assert_allclose(rep.matrices, rot.matrices, atol=1e-12)


# ------------------------------------------------------------------ bad input
def test_order_below_one_is_refused():
    for bad in (0, -3):
        with pytest.raises(ValueError, match="N >= 1"):
            CyclicGroup(bad)
        with pytest.raises(ValueError, match="N >= 1"):
            DihedralGroup(bad)


def test_a_family_that_is_not_a_homomorphism_is_refused():
    C4 = CyclicGroup(4)
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)  # a 120° turn has order 3, not 4
    with pytest.raises(ValueError, match="not a homomorphism.*ρ\\("):
        Representation.from_generators(C4, [np.array([[c, -s], [s, c]])])
    # a quaternion left-multiplied by a 90° yaw has order 8: not a representation of C4
    h = np.sqrt(0.5)
    left_mult = np.array([[h, 0, 0, -h], [0, h, -h, 0], [0, h, h, 0], [h, 0, 0, h]])
    with pytest.raises(ValueError, match="not a homomorphism"):
        Representation.from_generators(C4, [left_mult])


def test_a_family_that_is_not_orthogonal_is_refused():
    with pytest.raises(ValueError, match="not orthogonal"):
        Representation.from_generators(DihedralGroup(1), [np.array([[2.0, 0], [0, 0.5]])])


def test_bad_permutations_are_refused_with_the_generator_named():
    C4 = CyclicGroup(4)
    with pytest.raises(ValueError, match="length 3 but 2 signs"):
        signed_permutation_representation(C4, [([1, 2, 0], [1, 1])])
    with pytest.raises(ValueError, match="not a permutation"):
        signed_permutation_representation(C4, [([0, 0, 1], [1, 1, 1])])
    with pytest.raises(ValueError, match="signs .* must be ±1"):
        signed_permutation_representation(C4, [([1, 0], [1, 2])])
    with pytest.raises(ValueError, match="1 generator"):
        signed_permutation_representation(C4, [([1, 0], [1, 1]), ([0, 1], [1, 1])])
    with pytest.raises(ValueError, match="not a homomorphism"):  # a 3-cycle is not of order dividing 4
        signed_permutation_representation(C4, [([1, 2, 0], [1, 1, 1])])


def test_mixing_groups_is_refused():
    with pytest.raises(ValueError, match="different groups"):
        CyclicGroup(4).irreps()[0] + CyclicGroup(2).irreps()[0]
    with pytest.raises(ValueError, match="belongs to C2"):
        CyclicGroup(4).irreps()[1](CyclicGroup(2).elements[1])


def test_applying_to_the_wrong_size_names_both_sizes():
    rep = ant_like_rep()
    with pytest.raises(ValueError, match="size 10.*last axis is 9"):
        rep.apply(rep.group.elements[1], np.zeros(9))
