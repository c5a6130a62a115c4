"""Linear maps confined to the commutant: ρ_out(g) W = W ρ_in(g) for every g ∈ G.

Every such W is written as a gather from a flat parameter vector θ,

    W = Q_out (S ⊙ θ[I]) Q_inᵀ,

with an integer index matrix I and a sign matrix S ∈ {-1, 0, 1}, fixed at construction:

- both representations signed permutations (regular hidden layers, robot joints): Q = identity and
  each orbit of index pairs (i, j) under g·(i, j) = (perm_out(i), perm_in(j)) owns one entry of θ;
  W[g·(i, j)] = s_out(i) s_in(j) W[i, j] fixes the signs, and an orbit whose stabiliser would
  force W[i, j] = -W[i, j] is zero (S = 0);
- otherwise (e.g. the 45° rotation irrep of C8): Q are the change-of-basis matrices of the
  irrep decompositions and the middle matrix is block-sparse by Schur's lemma: a block between
  two copies of the same irrep is a combination of a basis of End_G(ρ_k), {I} or, for the 2-D
  rotation irreps of C_N, {I, J} with J the quarter turn. I and J have disjoint supports, so here
  too every entry is ±one parameter or zero.

The bias lies in the invariant subspace of ρ_out (fixed vectors), parameterised the same way.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gisd.groups import Irrep, Representation
from gisd.nn.cache import AssembledModule
from gisd.nn.members import member_linear
from gisd.nn.precision import no_autocast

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


def _orbit_members(index: np.ndarray, sign: np.ndarray, n_params: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(members, member_sign), both (m, n_params): the flat positions where each parameter appears.

    Column p lists the m_p ≤ m entries of W that equal ±θ_p (padded with weight 0), so that the
    gradient dL/dθ_p = Σ_k member_sign[k, p] dL/dW[members[k, p]] is a gather and a sum; member_sign
    is None when every entry is +θ_p and every parameter appears equally often (regular → regular).
    """
    flat_index, flat_sign = index.reshape(-1), sign.reshape(-1)
    used = np.flatnonzero(flat_sign)
    order = used[np.argsort(flat_index[used], kind="stable")]
    counts = np.bincount(flat_index[order], minlength=n_params)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(len(order)) - starts[flat_index[order]]
    m = int(counts.max(initial=0))
    members = np.zeros((m, n_params), dtype=np.int64)
    member_sign = np.zeros((m, n_params))
    members[rank, flat_index[order]] = order
    member_sign[rank, flat_index[order]] = flat_sign[order]
    uniform = bool(np.all(counts == m) and np.all(member_sign == 1))
    return members, None if uniform else member_sign


class _OrbitGather(torch.autograd.Function):
    """S ⊙ θ[I] (flat), whose backward gathers each parameter's entries instead of scattering into θ.

    Autograd's backward of index_select is a scatter-add (index_add_), several times slower on CPU
    than the gather-and-sum over the precomputed member table; this is most of the training cost of
    equivariance at width 1024.
    """

    @staticmethod
    def forward(ctx, theta, index, sign, members, member_sign):
        ctx.save_for_backward(members, member_sign)
        W = theta.index_select(-1, index)
        return W if sign is None else W * sign.to(W.dtype)

    @staticmethod
    def backward(ctx, grad):
        return _orbit_sum(grad, *ctx.saved_tensors), None, None, None, None


def _orbit_sum(grad: torch.Tensor, members: torch.Tensor, member_sign: torch.Tensor | None) -> torch.Tensor:
    """dL/dθ (E, n_params) from dL/d(S ⊙ θ[I]) (E, ...): each parameter's entries gathered, signed and summed."""
    E = grad.shape[0]
    g = grad.reshape(E, -1).index_select(1, members.view(-1)).view(E, *members.shape)
    if member_sign is not None:
        g = g * member_sign.to(g.dtype)
    return g.sum(1)


class _Reattached(torch.autograd.Function):
    """An assembled W, already computed from θ, as a function of θ: the forward pass returns W itself (no
    second assembly), the backward pass maps dL/dW to dL/dθ (`EquivariantLinear.theta_grad`)."""

    @staticmethod
    def forward(ctx, theta, W, layer):
        ctx.layer = layer
        return W.view_as(W)

    @staticmethod
    def backward(ctx, grad):  # (a low-precision W's gradient is summed in θ's precision)
        return ctx.layer.theta_grad(grad.to(ctx.layer.theta.dtype)), None, None


def _row_scales(index: np.ndarray, sign: np.ndarray, n_params: int, relu_input: bool = False) -> np.ndarray:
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


class EquivariantLinear(AssembledModule):
    """y = W x + b with ρ_out(g) W = W ρ_in(g) and ρ_out(g) b = b, exactly, for every g ∈ G.

    The free parameters are `theta` (coordinates of W in a basis of the commutant, see the module
    docstring) and `beta` (coordinates of b in the invariant subspace of ρ_out), so any values of
    them, including after an optimizer step, give an equivariant layer.

    The assembled (W, b) is cached (see `AssembledModule`) and assembled once per parameter change:
    inference costs one plain matmul, and a training pass reuses the cached W too, its backward mapping
    dL/dW to dL/dθ (`theta_grad`). After writing parameters through `.data` call `clear_cache()`.

    :param rep_in: ρ_in, the representation of the input (its size is the input width).
    :param rep_out: ρ_out, the representation of the output.
    :param bias: whether to add an invariant bias.
    :param full_precision: compute in float32 even inside an autocast region (a network's output layer,
        see `gisd.nn.precision`).
    :param init: one of `INITS`, expressed in the commutant basis (`_row_scales`).
    :param relu_input: the input is a ReLU layer's output (its mean enters the init's scale, `_row_scales`).
    :param members: E independent layers in one (`gisd.nn.members`): θ is (E, n_params), W (E, out, in).
    """

    def __init__(
        self,
        rep_in: Representation,
        rep_out: Representation,
        bias: bool = True,
        full_precision: bool = False,
        init: str = "torch",
        relu_input: bool = False,
        members: int = 1,
    ):
        super().__init__()
        self.members = members
        if init not in INITS:
            raise ValueError(f"unknown init {init!r}; valid: {', '.join(INITS)}")
        self.init = init
        if rep_in.group != rep_out.group:
            raise ValueError(
                f"EquivariantLinear: rep_in {rep_in.name} is a representation of {rep_in.group.name}, "
                f"rep_out {rep_out.name} one of {rep_out.group.name}"
            )
        self.rep_in, self.rep_out = rep_in, rep_out
        self.in_features, self.out_features = rep_in.size, rep_out.size
        self.full_precision = full_precision
        G = rep_in.group
        self.signed_permutation = rep_in.is_signed_permutation and rep_out.is_signed_permutation
        if self.signed_permutation:
            out_perms, out_signs = _perms_and_signs(rep_out)
            index, sign, n_params = _pair_orbits(out_perms, out_signs, *_perms_and_signs(rep_in))
            q_out = q_in = None
            b_index, b_sign, n_bias = _pair_orbits(
                out_perms, out_signs, np.zeros((G.order, 1), np.int64), np.ones((G.order, 1))
            )
        else:
            irreps_out, Q_out = rep_out.decompose()
            irreps_in, Q_in = rep_in.decompose()
            index, sign, n_params = _schur_blocks(irreps_out, irreps_in)
            # only irrep copies that meet a partner on the other side carry weights
            rows, cols = np.abs(sign).sum(1) > 0, np.abs(sign).sum(0) > 0
            index, sign = index[rows][:, cols], sign[rows][:, cols]
            q_out, q_in = Q_out[:, rows], Q_in[:, cols]
            trivial = np.array([r.kind == "trivial" for r in irreps_out for _ in range(r.dim)], dtype=bool)
            b_basis = Q_out[:, trivial]
            n_bias = b_basis.shape[1]
        self.n_params = n_params
        self.theta = nn.Parameter(torch.empty(self.members, n_params))
        # int32 indices: half the memory of int64, and index_select is as fast
        self.register_buffer("_index", torch.as_tensor(index.reshape(-1), dtype=torch.int32), persistent=False)
        table, member_sign = _orbit_members(index, sign, n_params)
        self.register_buffer("_members", torch.as_tensor(table, dtype=torch.int32), persistent=False)
        self.register_buffer(
            "_member_sign",
            None if member_sign is None else torch.as_tensor(member_sign, dtype=torch.float32),
            persistent=False,
        )
        # a permutation-only commutant (regular → regular) needs no sign multiply
        all_plus = bool(np.all(sign == 1))
        self.register_buffer(
            "_sign", None if all_plus else torch.as_tensor(sign.reshape(-1), dtype=torch.float32), persistent=False
        )
        self.register_buffer(
            "_q_out", None if q_out is None else torch.as_tensor(q_out, dtype=torch.float32), persistent=False
        )
        self.register_buffer(
            "_q_in", None if q_in is None else torch.as_tensor(q_in, dtype=torch.float32), persistent=False
        )
        self._middle_shape = index.shape
        self._scales = torch.as_tensor(
            _row_scales(index, sign, n_params, relu_input and init != "torch"), dtype=torch.float32
        )

        self.beta = nn.Parameter(torch.empty(self.members, n_bias)) if bias and n_bias else None
        if self.beta is not None and self.signed_permutation:
            self.register_buffer("_b_index", torch.as_tensor(b_index.reshape(-1)), persistent=False)
            self.register_buffer("_b_sign", torch.as_tensor(b_sign.reshape(-1), dtype=torch.float32), persistent=False)
        elif self.beta is not None:
            self.register_buffer("_b_basis", torch.as_tensor(b_basis, dtype=torch.float32), persistent=False)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Every output gets the variance of the unconstrained layer's init: E[x²]/3 for `torch` (nn.Linear),
        2 n_in/(n_in + n_out) · E[x²] for the xavier inits (Var W_ij = 2/(n_in + n_out))."""
        n_in, n_out = max(self.in_features, 1), self.out_features
        with torch.no_grad():
            for e in range(self.members):  # each member drawn as a layer alone: weights, then bias
                if self.init == "torch":
                    self.theta[e].copy_((torch.rand(self.n_params) * 2 - 1) * self._scales)
                else:
                    std = self._scales * np.sqrt(2.0 * n_in / (n_in + n_out))
                    draw = (
                        torch.randn(self.n_params)
                        if self.init == "xavier_normal"
                        else (torch.rand(self.n_params) * 2 - 1) * np.sqrt(3.0)
                    )
                    self.theta[e].copy_(draw * std)
                if self.beta is not None:
                    if self.init == "torch":
                        self.beta[e].uniform_(-1 / np.sqrt(n_in), 1 / np.sqrt(n_in))
                    else:
                        self.beta[e].zero_()

    # ------------------------------------------------------------------ assembly
    def assemble(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(W, b) freshly built from (theta, beta), differentiable: W = Q_out (S ⊙ θ[I]) Q_inᵀ, (E, out, in)."""
        E = self.theta.shape[0]
        if self.n_params:
            W = _OrbitGather.apply(self.theta, self._index, self._sign, self._members, self._member_sign).view(
                E, *self._middle_shape
            )
            if self._q_out is not None:
                W = self._q_out.to(W.dtype) @ W @ self._q_in.to(W.dtype).T
        else:
            W = self.theta.new_zeros(E, self.out_features, self.in_features)
        return W, self.assemble_bias()

    def assemble_bias(self) -> torch.Tensor | None:
        if self.beta is None:
            return None
        if self.signed_permutation:
            return self.beta.index_select(-1, self._b_index) * self._b_sign.to(self.beta.dtype)
        return self.beta @ self._b_basis.to(self.beta.dtype).T

    def theta_grad(self, grad_W: torch.Tensor) -> torch.Tensor:
        """dL/dθ from dL/dW, the adjoint of the assembly W = Q_out (S ⊙ θ[I]) Q_inᵀ."""
        if self._q_out is not None:
            grad_W = self._q_out.to(grad_W.dtype).T @ grad_W @ self._q_in.to(grad_W.dtype)
        return _orbit_sum(grad_W, self._members, self._member_sign)

    can_reattach = True

    def reattach(self, assembled):
        """The cached W made differentiable in θ (one assembly per parameter change, however many forward
        passes need a gradient); the bias, a few numbers, is assembled afresh."""
        W, _ = assembled
        if self.n_params and self.theta.requires_grad:
            W = _Reattached.apply(self.theta, W, self)
        b = None
        if self.beta is not None:
            b = self.assemble_bias() if self.beta.requires_grad else assembled[1]
        return W, b

    @property
    def weight(self) -> torch.Tensor:
        """The assembled W: (out_features, in_features), or (E, out_features, in_features) with E > 1 members."""
        W = self.weights()[0]
        return W[0] if self.members == 1 else W

    @property
    def bias(self) -> torch.Tensor | None:
        b = self.weights()[1]
        return b[0] if b is not None and self.members == 1 else b

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] != self.in_features:
            raise ValueError(
                f"EquivariantLinear expects inputs of size {self.in_features} (rep_in {self.rep_in.name}), "
                f"got a last axis of size {x.shape[-1]}"
            )
        device = x.device.type
        if torch.is_autocast_enabled(device) and not self.full_precision:
            W, b = self.low_precision_weights(torch.get_autocast_dtype(device))
            return member_linear(x, W, b)
        W, b = self.weights()
        if self.full_precision and torch.is_autocast_enabled(device):
            with no_autocast(device):
                return member_linear(x.to(W.dtype), W, b)
        return member_linear(x, W, b)

    def low_precision_weights(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(W, b) in `dtype` for an autocast pass: W cast once per parameter change (autocast itself would
        cast the assembled W on every pass), reattached to θ when a gradient is needed. Ties survive the
        cast exactly (equal entries round equally, and rounding commutes with a sign)."""
        with no_autocast(self.theta.device.type):
            W, b = self._cached()
            key = self._cache[0]
            if self._low is None or self._low[0] != (key, dtype):
                self._low = ((key, dtype), W.to(dtype))
            W_low = self._low[1]
            if torch.is_grad_enabled():
                if self.n_params and self.theta.requires_grad:
                    W_low = _Reattached.apply(self.theta, W_low, self)
                if self.beta is not None and self.beta.requires_grad:
                    b = self.assemble_bias()
            return W_low, None if b is None else b.to(dtype)

    def extra_repr(self) -> str:
        return (
            f"{self.rep_in.name} ({self.in_features}) → {self.rep_out.name} ({self.out_features}), "
            f"{self.n_params} weight parameters, bias={self.beta is not None}, members={self.members}"
        )


def _perms_and_signs(rep: Representation) -> tuple[np.ndarray, np.ndarray]:
    pairs = [rep.signed_permutation(g) for g in rep.group.elements]
    return np.stack([p for p, _ in pairs]), np.stack([s for _, s in pairs])
