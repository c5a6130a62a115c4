"""Ensembles of independent networks computed in one batched pass: the twin critics, and many seeds at once.

Every layer holds E members: a weight (E, out, in) and a bias (E, out). An input (E, B, in) gives member e
the rows x[e]; a 2-D input (B, in) is shared by every member. A member's output, and its gradients, are bit
for bit what the same layer alone would give, so an ensemble of E networks is E networks, computed together.
That holds where one batched matmul sums each member's product as a single matmul does; where CPU kernels
sum otherwise (a single output, a few rows, and on AVX2 the weight gradient of a layer with few inputs or
few outputs), `member_linear` computes member by member instead. tests/test_members.py and tests/test_seeds.py check it on
the machine they run on. A layer whose `exact_members` is False (`set_exact_members`; a seed batch's networks
unless `seed_identity` is set) always takes the one batched product: faster, each member the layer alone up to
rounding.

A 2-D input to a one-member layer gives a 2-D output, so a single network reads as an ordinary one.
Networks with members are built by building each member as a one-member network (its own initialisation,
from its own random stream) and stacking them with `stack_members`.
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn import functional as F

from gisd.nn.precision import no_autocast

FEW_ROWS = 64
"""Below this many rows per member, a layer of members computes member by member (see `member_linear`)."""
FEW_INPUTS = 64
"""Below this many input features, a layer of members computes member by member (see `member_linear`)."""
FEW_OUTPUTS = 16
"""Below this many output features, a layer of members computes member by member (see `member_linear`)."""


def member_linear(x: torch.Tensor, W: torch.Tensor, b: torch.Tensor | None, exact: bool = True) -> torch.Tensor:
    """y[e] = x[e] W[e]ᵀ + b[e] for W (E, out, in); x is (E, B, in), or (B, in) shared by all members.

    :param exact: keep each member bit for bit the layer alone (member by member where a batched product would
        sum otherwise); False: always one batched product."""
    E = W.shape[0]
    if x.dim() == 2:
        if E == 1:  # (squeeze, not W[0]: the backward of a select fills a zero tensor of W's shape, then copies)
            return F.linear(x, W.squeeze(0), None if b is None else b.squeeze(0))
        x = x.expand(E, *x.shape)
    if x.shape[0] != E:
        raise ValueError(f"an input of {x.shape[0]} members for a layer of {E}")
    if exact and (W.shape[1] < FEW_OUTPUTS or x.shape[1] < FEW_ROWS or W.shape[2] < FEW_INPUTS):
        # A single output (a critic's value) is a matrix-vector product, and a few rows (acting on a handful of
        # environments) a small one, which BLAS sums in another order than a batched matrix product. So, on
        # AVX2 CPUs, is the weight gradient of a layer with few inputs (a network's first layer: an observation
        # and a skill) or with 4 to 11 outputs (an actor's means and log-stds, a skill's coordinates): one
        # product per member keeps each member bit for bit the layer alone
        # (unbind, not indexing: the backward of E selects would fill E zero tensors of the whole input)
        bs = b.unbind(0) if b is not None else [None] * E
        return torch.stack([F.linear(xe, We, be) for xe, We, be in zip(x.unbind(0), W.unbind(0), bs)])
    return _MemberProduct.apply(x, W, b)


class _MemberProduct(torch.autograd.Function):
    """y = x Wᵀ + b per member, batched (x (E, B, in), W (E, out, in), b (E, out) or None), as autograd's
    baddbmm computes it, but with dL/dW formed as dyᵀ x in W's own layout: autograd forms (xᵀ dy)ᵀ, a
    transposed view that the gradient's accumulation then copies into W's layout, 26 ms a step for the twin
    critics' 1024×1024 layer on a CPU, a tenth of METRA's update."""

    @staticmethod
    def forward(ctx, x, W, b):
        device = x.device.type
        if torch.is_autocast_enabled(device):  # as autocast runs baddbmm: every operand in its dtype
            dtype = torch.get_autocast_dtype(device)
            x, W, b = x.to(dtype), W.to(dtype), None if b is None else b.to(dtype)
        ctx.save_for_backward(x, W)
        ctx.has_bias = b is not None
        with no_autocast(device):
            if b is None:
                return torch.bmm(x, W.transpose(1, 2))
            return torch.baddbmm(b.unsqueeze(1), x, W.transpose(1, 2))

    @staticmethod
    def backward(ctx, dy):
        x, W = ctx.saved_tensors
        dy = dy.to(x.dtype)  # (the engine casts each gradient back to its input's dtype)
        dx = torch.bmm(dy, W) if ctx.needs_input_grad[0] else None
        dW = torch.bmm(dy.transpose(1, 2), x) if ctx.needs_input_grad[1] else None
        db = dy.sum(1) if ctx.has_bias and ctx.needs_input_grad[2] else None
        return dx, dW, db


class MemberLinear(nn.Module):
    """E independent linear layers y[e] = W[e] x[e] + b[e], initialised like nn.Linear (each member alone).

    :param full_precision: compute in float32 even inside an autocast region (a network's input and output
        layers, see `gisd.nn.precision`).
    """

    exact_members = True
    """Each member bit for bit the layer alone (`member_linear`'s `exact`); `set_exact_members` changes it."""

    def __init__(
        self, in_features: int, out_features: int, bias: bool = True, members: int = 1, full_precision: bool = False
    ):
        super().__init__()
        self.in_features, self.out_features, self.members = in_features, out_features, members
        self.full_precision = full_precision
        self.weight = nn.Parameter(torch.empty(members, out_features, in_features))
        self.bias = nn.Parameter(torch.empty(members, out_features)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """nn.Linear's default for every member (its weight drawn first, then its bias)."""
        with torch.no_grad():
            for e in range(self.members):
                ref = nn.Linear(self.in_features, self.out_features, bias=self.bias is not None)
                self.weight[e].copy_(ref.weight)
                if self.bias is not None:
                    self.bias[e].copy_(ref.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] != self.in_features:
            raise ValueError(
                f"MemberLinear expects inputs of size {self.in_features}, got a last axis of {x.shape[-1]}"
            )
        if self.full_precision and torch.is_autocast_enabled(x.device.type):
            with no_autocast(x.device.type):
                return member_linear(x.to(self.weight.dtype), self.weight, self.bias, self.exact_members)
        return member_linear(x, self.weight, self.bias, self.exact_members)

    def extra_repr(self) -> str:
        return f"{self.in_features} → {self.out_features}, members={self.members}, bias={self.bias is not None}"


def set_exact_members(module: nn.Module, exact: bool) -> nn.Module:
    """Set `exact_members` on every layer of members in `module` (MemberLinear, EquivariantLinear)."""
    for m in module.modules():
        if hasattr(type(m), "exact_members"):
            m.exact_members = exact
    return module


def init_linear(layer: nn.Module, init: str, gain: float = 1.0) -> nn.Module:
    """Initialise an nn.Linear or a `MemberLinear` in place: `torch` keeps its default, `xavier_uniform` /
    `xavier_normal` (METRA's networks) draw each member's weight with that gain and zero the bias."""
    if init == "torch":
        return layer
    if init not in ("xavier_uniform", "xavier_normal"):
        raise ValueError(f"unknown init {init!r}; valid: torch, xavier_uniform, xavier_normal")
    draw = nn.init.xavier_uniform_ if init == "xavier_uniform" else nn.init.xavier_normal_
    with torch.no_grad():
        weights = layer.weight if layer.weight.dim() == 3 else layer.weight.unsqueeze(0)
        for w in weights:
            draw(w, gain=gain)
        if layer.bias is not None:
            layer.bias.zero_()
    return layer


def scale_parameters(module: nn.Module, factor: float) -> nn.Module:
    """Multiply a freshly initialised layer's weights and biases by `factor` in place (METRA's policy heads:
    `xavier_normal_ex`, its init times 0.1, so that an untrained policy's mean action starts near zero)."""
    with torch.no_grad():
        for p in module.parameters():
            p.mul_(factor)
    return module


def members_of(module: nn.Module) -> int:
    """The members E of a network (every parameter carries them on its first axis)."""
    counts = {m.members for m in module.modules() if hasattr(m, "members") and isinstance(m.members, int)}
    if len(counts) > 1:
        raise ValueError(f"a network whose layers have different member counts {sorted(counts)}")
    return counts.pop() if counts else 1


def stack_members(modules: list[nn.Module]) -> nn.Module:
    """One network of len(modules) members whose member e is modules[e] (each a one-member network of the
    same architecture): parameters concatenated on their member axis, buffers taken from the first."""
    if not modules:
        raise ValueError("stack_members needs at least one network")
    out = copy.deepcopy(modules[0])
    params = [dict(m.named_parameters()) for m in modules]
    names = list(params[0])
    for p in params[1:]:
        if list(p) != names or any(p[n].shape != params[0][n].shape for n in names):
            raise ValueError("stack_members: the networks differ in architecture")
    with torch.no_grad():
        for name in names:
            owner, attr = _owner(out, name)
            setattr(
                owner,
                attr,
                nn.Parameter(torch.cat([p[name] for p in params]), requires_grad=params[0][name].requires_grad),
            )
    for m in out.modules():
        if hasattr(m, "members") and isinstance(m.members, int):
            m.members = m.members * len(modules)
        if hasattr(m, "clear_cache"):
            m.clear_cache()
    return out


def unstack_members(module: nn.Module) -> list[nn.Module]:
    """The inverse of `stack_members`: each member of a network as a one-member network of its own (copies)."""
    E = members_of(module)
    out = []
    for e in range(E):
        one = copy.deepcopy(module)
        with torch.no_grad():
            for name, p in module.named_parameters():
                owner, attr = _owner(one, name)
                setattr(owner, attr, nn.Parameter(p[e : e + 1].clone(), requires_grad=p.requires_grad))
        for m in one.modules():
            if hasattr(m, "members") and isinstance(m.members, int):
                m.members = 1
            if hasattr(m, "clear_cache"):
                m.clear_cache()
        out.append(one)
    return out


def _owner(module: nn.Module, name: str) -> tuple[nn.Module, str]:
    *path, attr = name.split(".")
    for p in path:
        module = getattr(module, p)
    return module, attr
