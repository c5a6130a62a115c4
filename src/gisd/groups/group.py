"""Finite groups acting on the plane: the cyclic groups C_N and the dihedral groups D_N.

Every element is written g = r^k s^f: a rotation by 2πk/N after an optional reflection s
(f ∈ {0, 1}; always 0 in C_N). The reflection is the mirror y → -y of the plane, so in D_N
the element r^k s is the mirror across the line at angle πk/N.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from gisd.groups import representation


@dataclass(frozen=True)
class GroupElement:
    """One element r^rotation s^flip of a planar group."""

    group: "PlanarGroup"
    rotation: int
    flip: int = 0

    def __mul__(self, other: "GroupElement") -> "GroupElement":
        return self.group.compose(self, other)

    def __invert__(self) -> "GroupElement":
        return self.group.inverse(self)

    @property
    def index(self) -> int:
        """Position of this element in `group.elements` (0 is the identity)."""
        return self.flip * self.group.n + self.rotation

    def __repr__(self) -> str:
        if self.rotation == 0 and self.flip == 0:
            return "e"
        parts = []
        if self.rotation:
            parts.append(f"r^{self.rotation}" if self.rotation != 1 else "r")
        if self.flip:
            parts.append("s")
        return "".join(parts)


class PlanarGroup:
    """A finite subgroup of O(2): the rotations by multiples of 2π/N, with or without mirrors."""

    def __init__(self, n: int, dihedral: bool):
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ValueError(f"a planar group needs an integer order N >= 1, got N={n!r}")
        self.n = n
        self.dihedral = dihedral

    @property
    def name(self) -> str:
        return f"{'D' if self.dihedral else 'C'}{self.n}"

    def __repr__(self) -> str:
        return f"{'DihedralGroup' if self.dihedral else 'CyclicGroup'}({self.n})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PlanarGroup) and (self.n, self.dihedral) == (other.n, other.dihedral)

    def __hash__(self) -> int:
        return hash((self.n, self.dihedral))

    @property
    def order(self) -> int:
        return self.n * (2 if self.dihedral else 1)

    def element(self, rotation: int = 0, flip: int = 0) -> GroupElement:
        if flip not in (0, 1) or (flip and not self.dihedral):
            raise ValueError(f"{self.name} has no element with flip={flip!r}")
        return GroupElement(self, rotation % self.n, flip)

    @cached_property
    def elements(self) -> tuple[GroupElement, ...]:
        """All elements, identity first, rotations before reflections."""
        flips = (0, 1) if self.dihedral else (0,)
        return tuple(GroupElement(self, k, f) for f in flips for k in range(self.n))

    @property
    def identity(self) -> GroupElement:
        return self.elements[0]

    @cached_property
    def generators(self) -> tuple[GroupElement, ...]:
        """The rotation r (omitted for N = 1) and, for D_N, the reflection s."""
        gens = [GroupElement(self, 1 % self.n, 0)] if self.n > 1 else []
        if self.dihedral:
            gens.append(GroupElement(self, 0, 1))
        return tuple(gens)

    def _check(self, g: GroupElement) -> None:
        if g.group != self:
            raise ValueError(f"element {g!r} belongs to {g.group.name}, not to {self.name}")

    def compose(self, a: GroupElement, b: GroupElement) -> GroupElement:
        """a·b, using s r^k = r^-k s."""
        self._check(a)
        self._check(b)
        sign = -1 if a.flip else 1
        return GroupElement(self, (a.rotation + sign * b.rotation) % self.n, a.flip ^ b.flip)

    def inverse(self, g: GroupElement) -> GroupElement:
        self._check(g)
        if g.flip:
            return g  # every mirror is its own inverse
        return GroupElement(self, (-g.rotation) % self.n, 0)

    def __iter__(self):
        return iter(self.elements)

    def __len__(self) -> int:
        return self.order

    def spanning_words(self) -> list[tuple[GroupElement, GroupElement, GroupElement]]:
        """A breadth-first spanning tree of the Cayley graph: (element, parent, generator), parent·generator =
        element, every element but the identity once, parents before children."""
        seen = {self.identity}
        order = []
        frontier = [self.identity]
        while frontier:
            nxt = []
            for parent in frontier:
                for gen in self.generators:
                    child = parent * gen
                    if child not in seen:
                        seen.add(child)
                        order.append((child, parent, gen))
                        nxt.append(child)
            frontier = nxt
        return order

    def per_generator(self, values, what: str) -> list:
        """One value per generator, in `generators` order, from a sequence in that order or a mapping
        generator -> value; ValueError naming `what` when a generator is missing or unknown."""
        if isinstance(values, Mapping):
            unknown = [g for g in values if g not in self.generators]
            if unknown:
                raise ValueError(
                    f"{what}: {unknown!r} are not generators of {self.name} (generators: {list(self.generators)!r})"
                )
            missing = [g for g in self.generators if g not in values]
            if missing:
                raise ValueError(f"{what}: no value for generator(s) {missing!r} of {self.name}")
            return [values[g] for g in self.generators]
        values = list(values)
        if len(values) != len(self.generators):
            raise ValueError(
                f"{what}: {self.name} has {len(self.generators)} generator(s) {list(self.generators)!r}, "
                f"got {len(values)} value(s)"
            )
        return values

    # Representations live in their own module; these are the group's entry points to them.
    def irreps(self):
        """Every real irreducible representation, trivial first, ordered by frequency."""
        return representation.irreps(self)

    def irrep(self, frequency: int, kind: str | None = None):
        """The irrep of the given frequency (see `irreps` for the names of the 1-D ones)."""
        matches = [r for r in self.irreps() if r.frequency == frequency and (kind is None or r.kind == kind)]
        if len(matches) != 1:
            valid = ", ".join(f"({r.frequency}, {r.kind!r})" for r in self.irreps())
            raise ValueError(
                f"{self.name} has {len(matches)} irreps with frequency={frequency}, kind={kind!r}; "
                f"valid (frequency, kind) pairs: {valid}"
            )
        return matches[0]

    def trivial_representation(self):
        return self.irreps()[0]

    def regular_representation(self):
        """The left regular representation on R^|G|: ρ(g) e_h = e_{gh}."""
        return representation.Representation(self, perms=self.cayley_table(), name="regular")

    def cayley_table(self) -> np.ndarray:
        """(|G|, |G|) indices: row g, column h holds the index of g·h."""
        return np.array([[(g * h).index for h in self.elements] for g in self.elements], dtype=np.int64)


def CyclicGroup(n: int) -> PlanarGroup:
    """C_N: the N rotations of the plane by multiples of 2π/N."""
    return PlanarGroup(n, dihedral=False)


def DihedralGroup(n: int) -> PlanarGroup:
    """D_N: C_N together with N mirrors; D_1 ≅ C_2 is the flip group {e, s}."""
    return PlanarGroup(n, dihedral=True)
