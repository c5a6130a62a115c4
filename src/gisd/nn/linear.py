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

from gisd.groups import Representation
from gisd.nn.cache import AssembledModule
from gisd.nn.commutant import INITS, commutant, row_scales
from gisd.nn.members import member_linear
from gisd.nn.precision import no_autocast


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
    :param init: one of `INITS`, expressed in the commutant basis (`gisd.nn.commutant.row_scales`).
    :param relu_input: the input is a ReLU layer's output (its mean enters the init's scale, `gisd.nn.commutant.row_scales`).
    :param members: E independent layers in one (`gisd.nn.members`): θ is (E, n_params), W (E, out, in).
    """

    exact_members = True
    """Each member bit for bit the layer alone (`gisd.nn.members.member_linear`'s `exact`)."""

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
        basis = commutant(rep_in, rep_out)
        self.signed_permutation, self.n_params = basis.signed_permutation, basis.n_params
        self.theta = nn.Parameter(torch.empty(self.members, basis.n_params))
        self._weight_buffers(basis)
        self._scales = torch.as_tensor(
            row_scales(basis.index, basis.sign, basis.n_params, relu_input and init != "torch"), dtype=torch.float32
        )
        self.beta = nn.Parameter(torch.empty(self.members, basis.n_bias)) if bias and basis.n_bias else None
        if self.beta is not None and self.signed_permutation:
            self._buffer("_b_index", basis.b_index.reshape(-1), torch.int64)
            self._buffer("_b_sign", basis.b_sign.reshape(-1))
        elif self.beta is not None:
            self._buffer("_b_basis", basis.b_basis)
        self.reset_parameters()

    def _buffer(self, name: str, value, dtype=torch.float32) -> None:
        self.register_buffer(name, None if value is None else torch.as_tensor(value, dtype=dtype), persistent=False)

    def _weight_buffers(self, basis) -> None:
        """The gather of W from θ: indices I, the orbit table of θ's gradient, signs S and the change of basis."""
        index, sign = basis.index, basis.sign
        self._buffer("_index", index.reshape(-1), torch.int32)  # half the memory of int64, as fast to index
        table, member_sign = _orbit_members(index, sign, basis.n_params)
        self._buffer("_members", table, torch.int32)
        self._buffer("_member_sign", member_sign)
        # a permutation-only commutant (regular → regular) needs no sign multiply
        self._buffer("_sign", None if bool(np.all(sign == 1)) else sign.reshape(-1))
        self._buffer("_q_out", basis.q_out)
        self._buffer("_q_in", basis.q_in)
        self._middle_shape = index.shape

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
        device, exact = x.device.type, self.exact_members
        if torch.is_autocast_enabled(device) and not self.full_precision:
            W, b = self.low_precision_weights(torch.get_autocast_dtype(device))
            return member_linear(x, W, b, exact)
        W, b = self.weights()
        if self.full_precision and torch.is_autocast_enabled(device):
            with no_autocast(device):
                return member_linear(x.to(W.dtype), W, b, exact)
        return member_linear(x, W, b, exact)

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
