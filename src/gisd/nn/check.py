"""Group actions on torch tensors and the equivariance checker every network here is tested with."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import nn

from gisd.groups import GroupElement, Representation

# How g acts on one input or output: a representation on the last axis, any callable (g, x) -> g·x
# (an image flip), or None for "does not move" (an invariant output).
Action = Representation | Callable[[GroupElement, torch.Tensor], torch.Tensor] | None


def act(rep: Representation, g: GroupElement, x: torch.Tensor) -> torch.Tensor:
    """ρ(g) x on the last axis of a torch tensor (a gather for signed permutations, a matmul otherwise)."""
    if x.shape[-1] != rep.size:
        raise ValueError(
            f"{rep.name} acts on vectors of size {rep.size}, got a tensor whose last axis is {x.shape[-1]}"
        )
    if rep.is_signed_permutation:
        perm, signs = rep.signed_permutation(g)
        # (ρ(g)x)[perm[j]] = signs[j] x[j]  ⇔  (ρ(g)x)[i] = signs[inv[i]] x[inv[i]]
        inv = torch.as_tensor(perm).argsort().to(x.device)
        return (x * torch.as_tensor(signs, dtype=x.dtype, device=x.device))[..., inv]
    return x @ torch.as_tensor(rep(g), dtype=x.dtype, device=x.device).T


def _apply(action: Action, g: GroupElement, x: torch.Tensor) -> torch.Tensor:
    if action is None:
        return x
    if isinstance(action, Representation):
        return act(action, g, x)
    return action(g, x)


def equivariance_error(
    module: nn.Module | Callable,
    rep_in: Action,
    rep_out: Action | Sequence[Action],
    x: torch.Tensor | None = None,
    *,
    elements: Sequence[GroupElement] | None = None,
    batch: int = 16,
    relative: bool = False,
) -> float:
    """max over g and the batch of |f(g·x) - g·f(x)|, the largest violation of f(ρ_in(g)x) = ρ_out(g)f(x).

    :param module: f; may return a tuple (then give one action per output in `rep_out`).
    :param rep_in: how g acts on the input (a Representation on the last axis or a callable (g, x)).
    :param rep_out: how g acts on the output; None for an invariant output; a tuple for tuple outputs.
    :param x: inputs; by default a standard normal batch of `batch` vectors of size rep_in.size.
    :param elements: the group elements to check; by default every element of the group.
    :param relative: divide by max |f(x)| (for outputs of large scale).
    """
    group = next((a.group for a in (rep_in, *_as_tuple(rep_out)) if isinstance(a, Representation)), None)
    if elements is None:
        if group is None:
            raise ValueError("equivariance_error: give `elements` when neither rep_in nor rep_out is a Representation")
        elements = group.elements
    if x is None:
        if not isinstance(rep_in, Representation):
            raise ValueError("equivariance_error: give inputs `x` when rep_in is not a Representation")
        param = next(iter(module.parameters()), None) if isinstance(module, nn.Module) else None
        x = torch.randn(batch, rep_in.size, dtype=torch.float32 if param is None else param.dtype)
    with torch.no_grad():
        y = _as_tuple(module(x))
        actions = _as_tuple(rep_out)
        if len(actions) != len(y):
            raise ValueError(
                f"equivariance_error: the module returns {len(y)} output(s) but rep_out describes {len(actions)}"
            )
        scale = max(float(t.abs().max()) for t in y) if relative else 1.0
        worst = 0.0
        for g in elements:
            y_g = _as_tuple(module(_apply(rep_in, g, x)))
            for a, t, t_g in zip(actions, y, y_g):
                worst = max(worst, float((t_g - _apply(a, g, t)).abs().max()))
    return worst / max(scale, 1e-12)


def _as_tuple(v) -> tuple:
    return tuple(v) if isinstance(v, (tuple, list)) else (v,)
