"""Representations built from a group's structure: the regular representation, and signed permutations
given on the generators (how a robot's joints move under the group)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from gisd.groups.group import GroupElement, PlanarGroup
from gisd.groups.representation import Representation


def regular_representation(group: PlanarGroup) -> Representation:
    """The left regular representation on R^|G|: ρ(g) e_h = e_{gh}."""
    return group.regular_representation()


def signed_permutation_representation(
    group: PlanarGroup,
    generators: Mapping[GroupElement, tuple[Sequence[int], Sequence[float]]]
    | Sequence[tuple[Sequence[int], Sequence[float]]],
    name: str = "signed_perm",
) -> Representation:
    """A representation given, for each generator, by (perm, signs): ρ(gen) e_j = signs[j] e_{perm[j]}.

    This is how a robot's joints transform: coordinate j moves to perm[j], multiplied by signs[j].
    """
    pairs = group.per_generator(generators, name)
    sizes = set()
    mats = []
    for gen, (perm, signs) in zip(group.generators, pairs):
        perm, signs = list(perm), list(signs)
        if len(perm) != len(signs):
            raise ValueError(
                f"{name}: generator {gen!r} has a permutation of length {len(perm)} but {len(signs)} signs"
            )
        if sorted(perm) != list(range(len(perm))):
            raise ValueError(f"{name}: for generator {gen!r}, {perm} is not a permutation of 0..{len(perm) - 1}")
        if any(s not in (1, -1) for s in signs):
            raise ValueError(f"{name}: signs for generator {gen!r} must be ±1, got {signs}")
        sizes.add(len(perm))
        m = np.zeros((len(perm), len(perm)))
        m[perm, np.arange(len(perm))] = signs
        mats.append(m)
    if len(sizes) > 1:
        raise ValueError(f"{name}: the generators' permutations have different lengths {sorted(sizes)}")
    return Representation.from_generators(group, mats, name=name)
