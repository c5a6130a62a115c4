"""The commutant basis of an equivariant linear map: which entries of W share a parameter, with which sign
(the index and sign matrices of `gisd.nn.linear`), and the scale each row's parameters are drawn at.

Signed permutations on both sides give one parameter per orbit of index pairs; otherwise the irrep
decompositions and Schur's lemma give a block-sparse middle matrix (see `gisd.nn.linear`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gisd.groups import Irrep, Representation

_QUARTER_TURN = np.array([[0.0, -1.0], [1.0, 0.0]])


def _pair_orbits(out_perms, out_signs, in_perms, in_signs) -> tuple[np.ndarray, np.ndarray, int]:
    """(index, sign, n_params) with W[i, j] = sign[i, j] θ[index[i, j]] spanning the commutant.

    The orbit of a pair p = (i, j) is keyed by its smallest flat position r = g*·p; then
    W[r] = σ_{g*}(p) W[p], so W[p] = σ_{g*}(p) θ_r (signs are ±1).
    """
    n_out, n_in = out_perms.shape[1], in_perms.shape[1]
    flat = np.arange(n_out * n_in, dtype=np.int64).reshape(n_out, n_in)
    best, best_sign = flat.copy(), np.ones((n_out, n_in))
    killed = np.zeros((n_out, n_in), dtype=bool)
    for g in range(out_perms.shape[0]):
        target = out_perms[g][:, None] * n_in + in_perms[g][None, :]
        sign = out_signs[g][:, None] * in_signs[g][None, :]
        # g fixes p but flips its sign: W[p] = -W[p]. Conjugate stabilisers make this hold orbit-wide.
        killed |= (target == flat) & (sign < 0)
        better = target < best
        best = np.where(better, target, best)
        best_sign = np.where(better, sign, best_sign)
    index = np.zeros((n_out, n_in), dtype=np.int64)
    keys, inverse = np.unique(best[~killed], return_inverse=True)
    index[~killed] = inverse
    return index, best_sign * ~killed, len(keys)


def _endomorphism_basis(irrep: Irrep) -> list[np.ndarray]:
    """A basis of End_G(ρ_k) with disjoint supports: {I}, or {I, J} for the rotation irreps of C_N."""
    basis = [np.eye(irrep.dim)]
    if irrep.endomorphism_dim == 2:
        basis.append(_QUARTER_TURN)
    for E in basis:
        err = max(np.abs(m @ E - E @ m).max() for m in irrep.matrices)
        if err > 1e-9:
            raise ValueError(f"End_G({irrep.name}) basis element does not commute with the irrep (error {err:.3g})")
    return basis


def _schur_blocks(irreps_out, irreps_in) -> tuple[np.ndarray, np.ndarray, int]:
    """(index, sign, n_params) for the block-sparse map between two lists of irreps (Schur's lemma)."""

    def offsets(irreps):
        return np.cumsum([0] + [r.dim for r in irreps])

    off_out, off_in = offsets(irreps_out), offsets(irreps_in)
    index = np.zeros((off_out[-1], off_in[-1]), dtype=np.int64)
    sign = np.zeros((off_out[-1], off_in[-1]))
    n_params = 0
    for irrep in dict.fromkeys(irreps_out):  # each irrep type once, in order
        rows = np.array([off_out[k] for k, r in enumerate(irreps_out) if r == irrep], dtype=np.int64)
        cols = np.array([off_in[k] for k, r in enumerate(irreps_in) if r == irrep], dtype=np.int64)
        if not len(cols):
            continue
        for E in _endomorphism_basis(irrep):
            ids = n_params + np.arange(len(rows) * len(cols)).reshape(len(rows), len(cols))
            n_params += ids.size
            for a, b in zip(*np.nonzero(E)):
                index[rows[:, None] + a, cols[None, :] + b] = ids
                sign[rows[:, None] + a, cols[None, :] + b] = E[a, b]
    return index, sign, n_params


def row_scales(index: np.ndarray, sign: np.ndarray, n_params: int, relu_input: bool = False) -> np.ndarray:
    """Per-parameter scale: 1/√nnz_i, nnz_i the nonzero entries of a row the parameter sits in.

    A row's output is Σ_j W_ij x_j over its nnz_i nonzero entries, each ±one parameter, so parameters of
    variance v/nnz_i give every output the variance v E[x²], as an unconstrained layer whose entries have
    variance v/n_in (all rows a parameter touches have the same nnz: the group permutes them).

    That holds for zero-mean inputs. After a ReLU (units of mean μ, second moment s²/2 with μ² = s²/2π),
    a parameter that appears k times in a row with signs summing to c sees E[(Σ ±x)²] = k (s²/2 − μ²) + c² μ²
    instead of the k s²/2 of k independent weights (c = 0 where the group pairs an entry with its negative,
    and the mean cancels), so `relu_input` rescales its variance by that ratio.
    """
    nnz = np.abs(sign).sum(axis=1)
    rows, cols = np.nonzero(sign)
    params = index[rows, cols]
    scales = np.zeros(n_params)
    scales[params] = 1.0 / np.sqrt(nnz[rows])
    if relu_input and len(params):
        pairs, where = np.unique(rows * n_params + params, return_inverse=True)
        k = np.bincount(where)
        c = np.bincount(where, weights=sign[rows, cols])
        mean_sq = 1 / (2 * np.pi)
        factor = np.ones(n_params)
        factor[pairs % n_params] = np.sqrt(0.5 * k / (k * (0.5 - mean_sq) + c**2 * mean_sq))
        scales *= factor
    return scales


INITS = ("torch", "xavier_uniform", "xavier_normal")
"""Initialisations of a layer's weights, each with the output variance of its nn.Linear counterpart:
`torch` (nn.Linear's default, bias U(±1/√n_in)), `xavier_uniform` and `xavier_normal` (gain 1, zero bias:
METRA's networks)."""


def _perms_and_signs(rep: Representation) -> tuple[np.ndarray, np.ndarray]:
    pairs = [rep.signed_permutation(g) for g in rep.group.elements]
    return np.stack([p for p, _ in pairs]), np.stack([s for _, s in pairs])


@dataclass(frozen=True)
class Commutant:
    """W = Q_out (S ⊙ θ[I]) Q_inᵀ and the invariant bias, for one pair of representations.

    `index`, `sign`: I and S of the weights (`n_params` parameters); `q_out`, `q_in`: the change of basis
    (None for signed permutations); the bias is either gathered (`b_index`, `b_sign`) or spanned by the
    columns of `b_basis`, with `n_bias` parameters."""

    signed_permutation: bool
    index: np.ndarray
    sign: np.ndarray
    n_params: int
    q_out: np.ndarray | None
    q_in: np.ndarray | None
    b_index: np.ndarray | None
    b_sign: np.ndarray | None
    b_basis: np.ndarray | None
    n_bias: int


def commutant(rep_in: Representation, rep_out: Representation) -> Commutant:
    """The parameterisation of every W with ρ_out(g) W = W ρ_in(g), and of the invariant biases."""
    G = rep_in.group
    if rep_in.is_signed_permutation and rep_out.is_signed_permutation:
        out_perms, out_signs = _perms_and_signs(rep_out)
        index, sign, n_params = _pair_orbits(out_perms, out_signs, *_perms_and_signs(rep_in))
        b_index, b_sign, n_bias = _pair_orbits(
            out_perms, out_signs, np.zeros((G.order, 1), np.int64), np.ones((G.order, 1))
        )
        return Commutant(True, index, sign, n_params, None, None, b_index, b_sign, None, n_bias)
    irreps_out, Q_out = rep_out.decompose()
    irreps_in, Q_in = rep_in.decompose()
    index, sign, n_params = _schur_blocks(irreps_out, irreps_in)
    # only irrep copies that meet a partner on the other side carry weights
    rows, cols = np.abs(sign).sum(1) > 0, np.abs(sign).sum(0) > 0
    index, sign = index[rows][:, cols], sign[rows][:, cols]
    trivial = np.array([r.kind == "trivial" for r in irreps_out for _ in range(r.dim)], dtype=bool)
    b_basis = Q_out[:, trivial]
    return Commutant(False, index, sign, n_params, Q_out[:, rows], Q_in[:, cols], None, None, b_basis, b_basis.shape[1])
