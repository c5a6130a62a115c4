"""Finite groups, their real representations and the group Fourier transform (no RL in here)."""

from gisd.groups.constructions import regular_representation, signed_permutation_representation
from gisd.groups.fourier import (
    FourierSpace,
    fourier_energy,
    fourier_transform,
    frequency_mask,
    inverse_fourier_transform,
    parse_irreps,
)
from gisd.groups.group import CyclicGroup, DihedralGroup, GroupElement, PlanarGroup
from gisd.groups.representation import Irrep, Representation, direct_sum, irreps

__all__ = [
    "CyclicGroup",
    "DihedralGroup",
    "FourierSpace",
    "GroupElement",
    "Irrep",
    "PlanarGroup",
    "Representation",
    "direct_sum",
    "fourier_energy",
    "fourier_transform",
    "frequency_mask",
    "inverse_fourier_transform",
    "irreps",
    "parse_irreps",
    "regular_representation",
    "signed_permutation_representation",
]
