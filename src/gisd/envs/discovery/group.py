"""The proved candidates closed under composition, and the group they form named: C_N or D_N.

An element is its matrices on the state, the actions and the observation, and the plane's isometry. Products of
symmetries are symmetries, so the closure needs no further simulation. The group is C_N when one element
generates it (D_1 when that element is a mirror), D_N when a turn r of order N and a mirror s with s r s = r⁻¹
generate it; r is then the counter-clockwise turn by 2π/N and s the mirror nearest the x-axis, as in
`gisd.groups` (where s is y → -y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gisd.groups import CyclicGroup, DihedralGroup, PlanarGroup

MAX_GROUP_ORDER = 96


@dataclass(frozen=True)
class Element:
    state: np.ndarray
    action: np.ndarray
    obs: np.ndarray
    plane: np.ndarray

    def __mul__(self, other: "Element") -> "Element":
        return Element(*(a @ b for a, b in zip(self.parts, other.parts)))

    @property
    def parts(self) -> tuple[np.ndarray, ...]:
        return (self.state, self.action, self.obs, self.plane)

    def same(self, other: "Element") -> bool:
        """Whether both act alike on state, actions and observations (the plane may differ: a mirror in a planar
        robot's own plane acts as the identity); orthogonal maps such as a 120° turn agree up to rounding."""
        return all(np.allclose(a, b, atol=1e-9) for a, b in zip(self.parts[:3], other.parts[:3]))

    @property
    def mirror(self) -> bool:
        return bool(np.linalg.det(self.plane) < 0)

    @property
    def angle(self) -> float:
        """A turn's angle in [0, 360), or a mirror line's in [0, 180), in degrees."""
        a = np.degrees(np.arctan2(self.plane[1, 0], self.plane[0, 0]))
        return float(round((a / 2) % 180 if self.mirror else a % 360, 9) % (180 if self.mirror else 360))

    @property
    def label(self) -> str:
        return f"{'mirror' if self.mirror else 'turn'} {self.angle:g}°"


def identity_like(e: Element) -> Element:
    return Element(*(np.eye(len(m)) for m in e.parts))


def close(generators: list[Element]) -> list[Element]:
    """Every product of the generators, identity first (ValueError past MAX_GROUP_ORDER)."""
    if not generators:
        return []
    out = [identity_like(generators[0])]
    frontier = list(out)
    while frontier:
        nxt = []
        for e in frontier:
            for g in generators:
                p = e * g
                if not any(p.same(q) for q in out):
                    out.append(p)
                    nxt.append(p)
                    if len(out) > MAX_GROUP_ORDER:
                        raise ValueError(f"the proved symmetries generate more than {MAX_GROUP_ORDER} elements")
        frontier = nxt
    return out


def order(e: Element) -> int:
    """The least k with e^k the identity (ValueError past MAX_GROUP_ORDER)."""
    p, identity = e, identity_like(e)
    for k in range(1, MAX_GROUP_ORDER + 1):
        if p.same(identity):
            return k
        p = p * e
    raise ValueError(f"{e.label} has no order up to {MAX_GROUP_ORDER}")


def name_group(elements: list[Element]) -> tuple[PlanarGroup, list[Element]] | None:
    """(group, its generators as elements, in `group.generators` order), or None for a group that is neither."""
    n = len(elements)
    if n <= 1:
        return CyclicGroup(1), []
    turns = sorted((e for e in elements[1:] if not e.mirror), key=lambda e: e.angle)
    mirrors = sorted((e for e in elements if e.mirror), key=lambda e: e.angle)
    whole = [e for e in turns if order(e) == n]
    if whole:
        return CyclicGroup(n), [whole[0]]
    if n == 2 and mirrors:
        return DihedralGroup(1), [mirrors[0]]
    if n % 2:
        return None
    half = n // 2
    rs = [e for e in turns if order(e) == half] if half > 1 else [None]
    for r in rs:
        for s in mirrors:
            if r is None or (s * r * s).same(_power(r, half - 1)):
                return DihedralGroup(half), ([r] if r is not None else []) + [s]
    return None


def _power(e: Element, k: int) -> Element:
    p = identity_like(e)
    for _ in range(k):
        p = p * e
    return p
