"""Equivariant and invariant MLPs: regular hidden layers, pointwise nonlinearities, group pooling.

A pointwise nonlinearity σ commutes with ρ(g) exactly when ρ(g) only permutes coordinates, so
hidden layers carry permutation representations, by default regular ones: a hidden width w is
w/|G| copies of the regular representation (|G| coordinates per copy, a "regular field").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

from gisd.groups import PlanarGroup, Representation, regular_representation
from gisd.nn.linear import EquivariantLinear
from gisd.nn.members import MemberLinear, init_linear

Hidden = Sequence["int | Representation"]


def hidden_representation(
    group: PlanarGroup, width: "int | Representation", activation: Callable[[], nn.Module]
) -> Representation:
    """The representation of a hidden layer: `width` regular fields' worth, or a given permutation rep."""
    if isinstance(width, Representation):
        if width.group != group:
            raise ValueError(
                f"hidden representation {width.name} belongs to {width.group.name}, the network to {group.name}"
            )
        if not width.is_permutation:
            raise ValueError(
                f"hidden representation {width.name} is not a permutation representation: the pointwise "
                f"activation {getattr(activation, '__name__', activation)!s} commutes only with coordinate permutations"
            )
        return width
    if width <= 0 or width % group.order:
        raise ValueError(
            f"hidden width {width} is not a positive multiple of |G| = {group.order} ({group.name}): "
            f"a regular hidden layer has |G| coordinates per field"
        )
    return regular_representation(group) * (width // group.order)


def equivariant_trunk(
    rep_in: Representation, hidden: Hidden, activation, init: str, members: int = 1
) -> tuple[list[nn.Module], Representation]:
    # the input layer computes in float32 also under autocast (gisd.nn.precision)
    layers, rep = [], rep_in
    for i, width in enumerate(hidden):
        nxt = hidden_representation(rep_in.group, width, activation)
        layers += [
            EquivariantLinear(
                rep, nxt, full_precision=i == 0, init=init, relu_input=i > 0 and activation is nn.ReLU, members=members
            ),
            activation(),
        ]
        rep = nxt
    return layers, rep


class EquivariantMLP(nn.Module):
    """f(ρ_in(g) x) = ρ_out(g) f(x): EquivariantLinear layers with pointwise activations between them.

    :param rep_in: the input representation.
    :param rep_out: the output representation (any; no activation is applied to the output).
    :param hidden: hidden widths (multiples of |G|, made regular) or permutation representations.
    :param activation: a pointwise activation module class (or zero-argument factory).
    :param init, out_init: the hidden and output layers' initialisation (`gisd.nn.commutant.INITS`).
    :param members: E independent networks in one (`gisd.nn.members`).
    """

    def __init__(
        self,
        rep_in: Representation,
        rep_out: Representation,
        hidden: Hidden = (1024, 1024),
        activation=nn.ReLU,
        init: str = "torch",
        out_init: str | None = None,
        members: int = 1,
    ):
        super().__init__()
        if rep_in.group != rep_out.group:
            raise ValueError(
                f"EquivariantMLP: rep_in is a representation of {rep_in.group.name}, rep_out of {rep_out.group.name}"
            )
        self.rep_in, self.rep_out = rep_in, rep_out
        layers, last = equivariant_trunk(rep_in, hidden, activation, init, members)
        head = EquivariantLinear(
            last,
            rep_out,
            full_precision=True,
            init=out_init or init,
            relu_input=bool(layers) and activation is nn.ReLU,
            members=members,
        )
        self.layers = nn.Sequential(*layers, head)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


class GroupPooling(nn.Module):
    """Mean over each regular field's |G| coordinates: an invariant vector of one entry per field.

    For a regular field v ∈ R^|G|, ρ_reg(g) permutes v's entries, so their mean is invariant.
    """

    def __init__(self, rep: Representation):
        super().__init__()
        G = rep.group
        regular = regular_representation(G)
        fields, rem = divmod(rep.size, G.order)
        offsets = np.repeat(np.arange(fields) * G.order, G.order)
        is_regular = (
            rem == 0
            and rep.is_permutation
            and all(
                np.array_equal(
                    rep.signed_permutation(g)[0], np.tile(regular.signed_permutation(g)[0], fields) + offsets
                )
                for g in G
            )
        )
        if not is_regular:
            raise ValueError(
                f"GroupPooling needs copies of the regular representation of {G.name}, got {rep.name} (size {rep.size})"
            )
        self.rep, self.fields, self.order = rep, fields, G.order

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] != self.rep.size:
            raise ValueError(
                f"GroupPooling expects inputs of size {self.rep.size} ({self.rep.name}), got {x.shape[-1]}"
            )
        return x.unflatten(-1, (self.fields, self.order)).mean(-1)


def pooled_relu_gain(order: int) -> float:
    """The readout gain that gives a pooled critic the output scale of an unconstrained one at initialisation.

    A ReLU unit of a zero-mean Gaussian pre-activation of variance s² has mean s/√(2π) and second moment
    s²/2. An unconstrained readout sums units against independent weights, so its output variance follows
    the units' second moment s²/2; a readout of field means sees the mean whole but only 1/|G| of the
    fluctuation around it: E[pooled²] = s² (1/(2π) + (1/2 − 1/(2π)) / |G|). The gain is the ratio's root.
    """
    mean_sq = 1 / (2 * np.pi)
    return float(np.sqrt(0.5 / (mean_sq + (0.5 - mean_sq) / order)))


class InvariantMLP(nn.Module):
    """f(ρ_in(g) x) = f(x): an equivariant trunk, group pooling, then a plain linear map.

    Pooling the last hidden layer and then mixing linearly is as expressive as an equivariant last
    layer into regular fields followed by pooling (the pooled map only sees each field's mean), and cheaper.
    Used for the twin critics Q(s, a), with rep_in = ρ_S ⊕ ρ_A.

    :param rep_in: the input representation.
    :param out_dim: number of invariant outputs.
    :param hidden: hidden widths (multiples of |G|) or regular representations; with no hidden layer the
        output is the invariant part of a linear map of the input.
    :param init, out_init: the hidden and output layers' initialisation (`gisd.nn.commutant.INITS`).
    :param members: E independent networks in one (`gisd.nn.members`).
    """

    def __init__(
        self,
        rep_in: Representation,
        out_dim: int = 1,
        hidden: Hidden = (1024, 1024),
        activation=nn.ReLU,
        init: str = "torch",
        out_init: str | None = None,
        members: int = 1,
    ):
        super().__init__()
        self.rep_in, self.out_dim = rep_in, out_dim
        out_init = out_init or init
        layers, last = equivariant_trunk(rep_in, hidden, activation, init, members)
        if layers:
            readout = MemberLinear(last.size // rep_in.group.order, out_dim, members=members, full_precision=True)
            init_linear(readout, out_init, gain=pooled_relu_gain(rep_in.group.order) if activation is nn.ReLU else 1.0)
            layers += [GroupPooling(last), readout]
        else:
            layers = [
                EquivariantLinear(
                    rep_in,
                    rep_in.group.trivial_representation() * out_dim,
                    full_precision=True,
                    init=out_init,
                    members=members,
                )
            ]
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)
