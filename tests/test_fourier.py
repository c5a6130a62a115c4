"""The group Fourier transform round-trips, satisfies Parseval, and the masks select by frequency."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gisd.groups import (
    CyclicGroup,
    DihedralGroup,
    FourierSpace,
    fourier_energy,
    fourier_transform,
    frequency_mask,
    inverse_fourier_transform,
    parse_irreps,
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


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(GROUPS), st.integers(0, 2**31 - 1))
def test_fourier_round_trip_and_parseval(G, seed):
    f = torch.as_tensor(np.random.default_rng(seed).normal(size=(5, 3, G.order)))
    coeffs = fourier_transform(f, G)
    torch.testing.assert_close(inverse_fourier_transform(coeffs, G), f, atol=1e-10, rtol=0)
    torch.testing.assert_close(fourier_energy(coeffs), (f**2).mean(-1), atol=1e-10, rtol=0)


def test_fourier_of_a_shifted_function_transforms_by_the_irrep():
    """The shift (L_h f)(g) = f(h⁻¹g) multiplies every coefficient by ρ(h): (L_h f)^(ρ) = ρ(h) f̂(ρ)."""
    G = DihedralGroup(4)
    f = torch.randn(G.order, dtype=torch.float64)
    h = G.elements[5]
    shifted = torch.stack([f[((~h) * g).index] for g in G.elements])
    a, b = fourier_transform(f, G), fourier_transform(shifted, G)
    for rho in G.irreps():
        R = torch.as_tensor(rho(h))
        torch.testing.assert_close(b[rho], R @ a[rho], atol=1e-12, rtol=0)


def test_a_constant_function_lives_in_the_trivial_coefficient():
    G = CyclicGroup(8)
    coeffs = fourier_transform(torch.full((G.order,), 3.0, dtype=torch.float64), G)
    for rho, c in coeffs.items():
        expected = 3.0 if rho.kind == "trivial" else 0.0
        torch.testing.assert_close(c, torch.full_like(c, expected), atol=1e-12, rtol=0)


def test_frequency_mask_keeps_only_chosen_frequencies():
    G = CyclicGroup(8)
    f = torch.randn(4, G.order, dtype=torch.float64)
    only0 = inverse_fourier_transform(frequency_mask(fourier_transform(f, G), {0}), G)
    torch.testing.assert_close(only0, f.mean(-1, keepdim=True).expand_as(f), atol=1e-12, rtol=0)  # invariant part
    every = inverse_fourier_transform(frequency_mask(fourier_transform(f, G), range(5)), G)
    torch.testing.assert_close(every, f, atol=1e-12, rtol=0)


def test_fourier_spaces_of_the_paper():
    ant = FourierSpace.from_spec(CyclicGroup(4), "rot1")
    assert ant.dim == 2 and [r.name for r in ant.irreps] == ["rot1"]
    quad = FourierSpace.from_spec(DihedralGroup(1), "2*trivial,2*flip")
    assert quad.dim == 4 and quad.invariant_mask().tolist() == [True, True, False, False]
    quad2 = FourierSpace.from_spec(DihedralGroup(1), "trivial,flip,trivial,flip")
    assert quad2.dim == 4 and quad2.representation.is_signed_permutation
    assert [r.name for r in parse_irreps(CyclicGroup(8), "0,1")] == ["trivial", "rot1"]
    assert [r.name for r in parse_irreps(DihedralGroup(4), "0")] == ["trivial", "flip"]


@pytest.mark.parametrize("spec", ["rot2", "banana", "", "0*rot1", "x*rot1", "trivial,,rot1"])
def test_unknown_irreps_are_refused_with_the_valid_ones_listed(spec):
    with pytest.raises(ValueError, match="irrep|multiplicity"):
        parse_irreps(CyclicGroup(4), spec)


def test_fourier_input_size_is_checked():
    with pytest.raises(ValueError, match="size \\|G\\|=4, got 3"):
        fourier_transform(torch.zeros(3), CyclicGroup(4))
