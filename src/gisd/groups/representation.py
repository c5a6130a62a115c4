"""Real orthogonal representations of planar groups, their irreps and decompositions.

A `Representation` maps every group element to an orthogonal matrix and is checked to be a
homomorphism when it is built. Representations that act by signed permutations (how a robot's
joints, a regular representation or a 90° rotation of the plane transform) are stored as index
arrays, so a hidden layer of width 1024 costs no dense matrices until one is asked for; the
equivariant layers use that structure to stay as cheap as plain ones.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the group module builds its representations from this one
    from gisd.groups.group import GroupElement, PlanarGroup

ATOL = 1e-9


class Representation:
    """ρ: G → O(n). Call it on an element to get the matrix ρ(g).

    :param group: the group that acts.
    :param matrices: array (|G|, n, n) with ρ(g) at `g.index`; or None when `perms`/`signs` are given.
    :param perms, signs: for signed-permutation representations, arrays (|G|, n): ρ(g) e_j = signs[g, j] e_{perms[g, j]}.
    :param name: a label for messages.
    """

    def __init__(
        self,
        group: PlanarGroup,
        matrices: np.ndarray | None = None,
        *,
        perms: np.ndarray | None = None,
        signs: np.ndarray | None = None,
        name: str = "rep",
        _irreps: tuple["Irrep", ...] | None = None,
        _basis: np.ndarray | None = None,
        _parts: tuple["Representation", ...] | None = None,
        _checked: bool = False,
    ):
        self.group = group
        self.name = name
        if matrices is None:
            if perms is None:
                raise ValueError("a representation needs either matrices or perms")
            perms = np.asarray(perms, dtype=np.int64)
            signs = np.ones(perms.shape, dtype=np.float64) if signs is None else np.asarray(signs, dtype=np.float64)
            if perms.shape != signs.shape or perms.ndim != 2 or perms.shape[0] != group.order:
                raise ValueError(
                    f"{name}: perms and signs must both have shape (|G|={group.order}, n); got {perms.shape} and {signs.shape}"
                )
            self.size = perms.shape[1]
            self._perms, self._signs, self._matrices = perms, signs, None
        else:
            matrices = np.asarray(matrices, dtype=np.float64)
            if matrices.ndim != 3 or matrices.shape[0] != group.order or matrices.shape[1] != matrices.shape[2]:
                raise ValueError(f"{name}: matrices must have shape (|G|={group.order}, n, n); got {matrices.shape}")
            self.size = matrices.shape[1]
            self._matrices = matrices
            self._perms, self._signs = _as_signed_permutations(matrices)
        self._irreps, self._basis, self._parts = _irreps, _basis, _parts
        if not _checked:
            self._validate()

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_generators(cls, group: PlanarGroup, generator_matrices, name: str = "rep") -> "Representation":
        """Extend matrices for `group.generators` (a sequence in that order, or a mapping) to all of G.

        Raises ValueError when the matrices are not orthogonal or do not satisfy the group's relations.
        """
        mats = [np.asarray(m, dtype=np.float64) for m in group.per_generator(generator_matrices, name)]
        n = mats[0].shape[0] if mats else 1
        for gen, m in zip(group.generators, mats):
            if m.shape != (n, n):
                raise ValueError(f"{name}: matrix for generator {gen!r} has shape {m.shape}, expected ({n}, {n})")
        out = np.zeros((group.order, n, n))
        out[0] = np.eye(n)
        by_gen = dict(zip(group.generators, mats))
        for child, parent, gen in group.spanning_words():
            out[child.index] = out[parent.index] @ by_gen[gen]
        return cls(group, out, name=name)

    @classmethod
    def from_function(
        cls, group: PlanarGroup, fn: Callable[[GroupElement], np.ndarray], name: str = "rep"
    ) -> "Representation":
        return cls(group, np.stack([np.asarray(fn(g), dtype=np.float64) for g in group.elements]), name=name)

    def _validate(self) -> None:
        G = self.group
        if self._perms is not None:
            for g in G.elements:
                p = self._perms[g.index]
                if sorted(p.tolist()) != list(range(self.size)):
                    raise ValueError(
                        f"{self.name}: the map for {g!r} is not a permutation of 0..{self.size - 1}: {p.tolist()}"
                    )
                if not np.all(np.abs(self._signs[g.index]) == 1):
                    raise ValueError(f"{self.name}: signs for {g!r} must be ±1, got {self._signs[g.index].tolist()}")
        else:
            eye = np.eye(self.size)
            for g in G.elements:
                m = self._matrices[g.index]
                err = np.abs(m.T @ m - eye).max()
                if err > 1e-6:
                    raise ValueError(f"{self.name}: ρ({g!r}) is not orthogonal (max |ρᵀρ - I| = {err:.3g})")
        if self.size and not self._is_identity(G.identity):
            raise ValueError(f"{self.name}: ρ(e) is not the identity")
        for a in G.elements:
            for b in G.elements:
                err = self._composition_error(a, b)
                if err > 1e-6:
                    raise ValueError(
                        f"{self.name} is not a homomorphism: ρ({a!r})ρ({b!r}) ≠ ρ({(a * b)!r}) (max error {err:.3g})"
                    )

    def _is_identity(self, g: GroupElement) -> bool:
        if self._perms is not None:
            return bool(np.all(self._perms[g.index] == np.arange(self.size)) and np.all(self._signs[g.index] == 1))
        return bool(np.abs(self._matrices[g.index] - np.eye(self.size)).max() < 1e-6)

    def _composition_error(self, a: GroupElement, b: GroupElement) -> float:
        ab = a * b
        if self._perms is not None:
            pa, sa = self._perms[a.index], self._signs[a.index]
            pb, sb = self._perms[b.index], self._signs[b.index]
            # ρ(a)ρ(b) e_j = sb_j ρ(a) e_{pb_j} = sb_j sa_{pb_j} e_{pa_{pb_j}}
            same = np.array_equal(pa[pb], self._perms[ab.index]) and np.array_equal(sb * sa[pb], self._signs[ab.index])
            return 0.0 if same else 1.0
        return float(np.abs(self._matrices[a.index] @ self._matrices[b.index] - self._matrices[ab.index]).max())

    # ---------------------------------------------------------------- evaluation
    def __call__(self, g: GroupElement) -> np.ndarray:
        self.group._check(g)
        return self.matrices[g.index]

    @cached_property
    def matrices(self) -> np.ndarray:
        """ρ(g) for every element, stacked as (|G|, n, n) in `group.elements` order."""
        if self._matrices is None:
            out = np.zeros((self.group.order, self.size, self.size))
            cols = np.arange(self.size)
            for i in range(self.group.order):
                out[i, self._perms[i], cols] = self._signs[i]
            self._matrices = out
        return self._matrices

    @property
    def is_signed_permutation(self) -> bool:
        return self._perms is not None

    @property
    def is_permutation(self) -> bool:
        """True when every ρ(g) permutes coordinates without sign flips: pointwise nonlinearities commute with it."""
        return self._perms is not None and bool(np.all(self._signs == 1))

    def signed_permutation(self, g: GroupElement) -> tuple[np.ndarray, np.ndarray]:
        """(perm, signs) with (ρ(g) x)[perm[j]] = signs[j] x[j]; ValueError if ρ is not a signed permutation."""
        if self._perms is None:
            raise ValueError(f"{self.name} does not act by signed permutations")
        self.group._check(g)
        return self._perms[g.index], self._signs[g.index]

    def apply(self, g: GroupElement, x: np.ndarray) -> np.ndarray:
        """ρ(g) applied to the last axis of x (numpy arrays)."""
        x = np.asarray(x)
        if x.shape[-1] != self.size:
            raise ValueError(
                f"{self.name} acts on vectors of size {self.size}, got an array whose last axis is {x.shape[-1]}"
            )
        if self._perms is not None:
            p, s = self.signed_permutation(g)
            out = np.empty_like(x, dtype=np.result_type(x, np.float64) if x.dtype.kind != "f" else x.dtype)
            out[..., p] = x * s
            return out
        return x @ self(g).T

    def abs(self) -> "Representation":
        """|ρ|: the same permutation without the signs (how a log-std moves with a signed-permutation action)."""
        if self._perms is None:
            raise ValueError(f"|ρ| is defined only for signed-permutation representations; {self.name} is not one")
        return Representation(
            self.group, perms=self._perms, signs=np.ones_like(self._signs), name=f"|{self.name}|", _checked=True
        )

    # ---------------------------------------------------------------- algebra
    def __add__(self, other: "Representation") -> "Representation":
        return direct_sum([self, other])

    def __mul__(self, copies: int) -> "Representation":
        return direct_sum([self] * copies)

    __rmul__ = __mul__

    def __repr__(self) -> str:
        return f"Representation({self.name}, group={self.group.name}, size={self.size})"

    # ---------------------------------------------------------------- decomposition
    def decompose(self) -> tuple[tuple["Irrep", ...], np.ndarray]:
        """Irreps ρ_k and an orthogonal Q with ρ(g) = Q (⊕_k ρ_k(g)) Qᵀ for every g."""
        if self._irreps is None:
            if self._parts is not None:  # a direct sum decomposes part by part
                done = {}
                for p in self._parts:
                    done.setdefault(id(p), p.decompose())
                self._irreps = tuple(i for p in self._parts for i in done[id(p)][0])
                self._basis = _block_diag([done[id(p)][1] for p in self._parts])
            else:
                self._irreps, self._basis = _decompose(self)
        return self._irreps, self._basis

    @property
    def irreps(self) -> tuple["Irrep", ...]:
        return self.decompose()[0]

    @property
    def change_of_basis(self) -> np.ndarray:
        return self.decompose()[1]

    def multiplicity(self, irrep: "Irrep") -> int:
        return sum(1 for r in self.irreps if r == irrep)


class Irrep(Representation):
    """An irreducible real representation, labelled by its frequency and kind.

    `endomorphism_dim` is dim End_G(ρ): 1 for irreps of real type, 2 for the 2-D rotation irreps of C_N
    (which commute with all rotations of their plane); it weighs the Peter–Weyl expansion.
    """

    def __init__(self, group: PlanarGroup, matrices: np.ndarray, frequency: int, kind: str, endomorphism_dim: int):
        self.frequency = frequency
        self.kind = kind
        self.endomorphism_dim = endomorphism_dim
        d = matrices.shape[1]
        super().__init__(
            group,
            matrices,
            name=self.label_for(kind, frequency),
            _irreps=None,
            _basis=None,
        )
        self._irreps, self._basis = (self,), np.eye(d)

    @staticmethod
    def label_for(kind: str, frequency: int) -> str:
        return f"rot{frequency}" if kind == "rotation" else kind

    @property
    def dim(self) -> int:
        return self.size

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Irrep) and (self.group, self.frequency, self.kind) == (
            other.group,
            other.frequency,
            other.kind,
        )

    def __hash__(self) -> int:
        return hash((self.group, self.frequency, self.kind))

    def __repr__(self) -> str:
        return f"Irrep({self.name}, group={self.group.name}, dim={self.dim})"


def _rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


_IRREP_CACHE: dict[PlanarGroup, tuple[Irrep, ...]] = {}


def irreps(group: PlanarGroup) -> tuple[Irrep, ...]:
    """All real irreps of C_N or D_N.

    C_N: trivial; rot_k (2-D, rotation by 2πk/N per step) for 0 < k < N/2; sign ((-1)^k) for even N.
    D_N: trivial; flip (-1 on mirrors); rot_k for 0 < k < N/2 (mirror acts as diag(1, -1));
    for even N also sign ((-1)^k) and sign_flip ((-1)^(k+f)).
    """
    if group in _IRREP_CACHE:
        return _IRREP_CACHE[group]
    N, els = group.n, group.elements

    def one_d(fn):
        return np.array([[[fn(g)]] for g in els], dtype=np.float64)

    out = [Irrep(group, one_d(lambda g: 1.0), 0, "trivial", 1)]
    if group.dihedral:
        out.append(Irrep(group, one_d(lambda g: (-1.0) ** g.flip), 0, "flip", 1))
    flip = np.diag([1.0, -1.0])
    for k in range(1, (N + 1) // 2):
        mats = np.stack([_rotation(2 * np.pi * k * g.rotation / N) @ (flip if g.flip else np.eye(2)) for g in els])
        out.append(Irrep(group, mats, k, "rotation", 1 if group.dihedral else 2))
    if N % 2 == 0 and N > 1:
        out.append(Irrep(group, one_d(lambda g: (-1.0) ** g.rotation), N // 2, "sign", 1))
        if group.dihedral:
            out.append(Irrep(group, one_d(lambda g: (-1.0) ** (g.rotation + g.flip)), N // 2, "sign_flip", 1))
    _IRREP_CACHE[group] = tuple(out)
    return _IRREP_CACHE[group]


def _as_signed_permutations(matrices: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    nz = np.abs(matrices) > ATOL
    if not (np.all(nz.sum(axis=1) == 1) and np.all(np.abs(np.abs(matrices[nz]) - 1) < ATOL)):
        return None, None
    perms = nz.argmax(axis=1)  # row index of the nonzero in each column
    signs = np.take_along_axis(matrices, perms[:, None, :], axis=1)[:, 0, :]
    return perms.astype(np.int64), np.sign(signs)


def direct_sum(reps: Sequence[Representation], name: str | None = None) -> Representation:
    """ρ_1 ⊕ ρ_2 ⊕ …: block-diagonal, keeping signed-permutation structure and known decompositions."""
    if not reps:
        raise ValueError("direct_sum needs at least one representation")
    group = reps[0].group
    for r in reps:
        if r.group != group:
            raise ValueError(
                f"cannot add representations of different groups: {group.name} and {r.group.name} ({r.name})"
            )
    name = name or " ⊕ ".join(_collapse([r.name for r in reps]))
    parts = tuple(p for r in reps for p in (r._parts or (r,)))
    if all(r.is_signed_permutation for r in reps):
        offsets = np.cumsum([0] + [r.size for r in reps])
        perms = np.concatenate([r._perms + o for r, o in zip(reps, offsets[:-1])], axis=1)
        signs = np.concatenate([r._signs for r in reps], axis=1)
        return Representation(group, perms=perms, signs=signs, name=name, _parts=parts, _checked=True)
    mats = np.stack([_block_diag([r.matrices[i] for r in reps]) for i in range(group.order)])
    return Representation(group, mats, name=name, _parts=parts, _checked=True)


def _collapse(names: list[str]) -> list[str]:
    out: list[str] = []
    for n in names:
        if out and out[-1].split("×", 1)[-1] == n:
            head = out[-1].split("×", 1)
            count = int(head[0]) + 1 if len(head) == 2 else 2
            out[-1] = f"{count}×{n}"
        else:
            out.append(n)
    return out


def _block_diag(blocks: Sequence[np.ndarray]) -> np.ndarray:
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        out[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    return out


# -------------------------------------------------------------------- decomposition
def _intertwiners(rep: Representation, irrep: Irrep) -> np.ndarray:
    """A basis (k, n, d) of Hom_G(irrep, rep): matrices X with ρ(g) X = X ρ_k(g)."""
    n, d = rep.size, irrep.dim
    rows = []
    for gen in rep.group.generators:
        A, B = rep(gen), irrep(gen)
        # vec(A X - X B) with row-major vec(X): (A ⊗ I_d - I_n ⊗ Bᵀ) vec(X)
        rows.append(np.kron(A, np.eye(d)) - np.kron(np.eye(n), B.T))
    if not rows:  # the trivial group: every vector is an intertwiner
        return np.eye(n * d).reshape(n * d, n, d)
    M = np.concatenate(rows)
    _, s, vt = np.linalg.svd(M, full_matrices=True)
    rank = int((s > 1e-8 * max(1.0, s.max(initial=0.0))).sum())
    return vt[rank:].reshape(-1, n, d)


def _decompose(rep: Representation) -> tuple[tuple[Irrep, ...], np.ndarray]:
    if rep.size > 2048:
        raise ValueError(
            f"{rep.name} has size {rep.size}; decompose its summands instead (direct sums keep their parts' decompositions)"
        )
    found: list[Irrep] = []
    columns: list[np.ndarray] = []
    for irrep in irreps(rep.group):
        space = _intertwiners(rep, irrep)
        copies: list[np.ndarray] = []
        while space.shape[0]:
            # project what is left of the space off the copies found so far, keep the largest remainder
            for X in copies:
                space = space - np.einsum("ij,kjd->kid", X @ X.T, space)
            norms = np.linalg.norm(space.reshape(space.shape[0], -1), axis=1)
            if norms.max(initial=0.0) < 1e-6:
                break
            X = space[int(norms.argmax())]
            gram = X.T @ X  # commutes with the irrep, hence a multiple of the identity
            X = X / np.sqrt(np.trace(gram) / irrep.dim)
            copies.append(X)
            space = space[norms > 1e-6]
        found += [irrep] * len(copies)
        columns += copies
    Q = np.concatenate(columns, axis=1) if columns else np.zeros((rep.size, 0))
    if Q.shape[1] != rep.size:
        raise ValueError(f"decomposition of {rep.name} found {Q.shape[1]} of {rep.size} dimensions")
    return tuple(found), Q
