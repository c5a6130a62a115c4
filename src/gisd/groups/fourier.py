"""The group Fourier transform on finite groups and the Fourier feature spaces GISD's encoder maps into.

For f: G → R (batched over leading axes), the Fourier coefficient at an irrep ρ of dimension d_ρ is
    f̂(ρ) = (1/|G|) Σ_g f(g) √d_ρ ρ(g),
and the Peter–Weyl expansion inverts it over the real irreps,
    f(g) = Σ_ρ (√d_ρ / c_ρ) Tr(ρ(g)ᵀ f̂(ρ)),
where c_ρ = dim End_G(ρ) (1 for real-type irreps, 2 for the rotation irreps of C_N, whose
coefficient matrices span only two of their four entries). Parseval then reads
    (1/|G|) Σ_g f(g)² = Σ_ρ ‖f̂(ρ)‖²_F / c_ρ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gisd.groups.group import PlanarGroup
from gisd.groups.representation import Irrep, Representation, direct_sum


def fourier_transform(f: torch.Tensor, group: PlanarGroup) -> dict[Irrep, torch.Tensor]:
    """f̂(ρ) for every irrep ρ; f has shape (..., |G|) with f[..., g.index] = f(g); each f̂(ρ) is (..., d_ρ, d_ρ)."""
    if f.shape[-1] != group.order:
        raise ValueError(f"a function on {group.name} needs a last axis of size |G|={group.order}, got {f.shape[-1]}")
    out = {}
    for rho in group.irreps():
        mats = torch.as_tensor(rho.matrices, dtype=f.dtype, device=f.device)
        out[rho] = torch.einsum("...g,gij->...ij", f, mats) * (np.sqrt(rho.dim) / group.order)
    return out


def inverse_fourier_transform(coeffs: dict[Irrep, torch.Tensor], group: PlanarGroup) -> torch.Tensor:
    """The Peter–Weyl expansion f(g) = Σ_ρ (√d_ρ / c_ρ) Tr(ρ(g)ᵀ f̂(ρ)); returns (..., |G|)."""
    missing = [r.name for r in group.irreps() if r not in coeffs]
    if missing:
        raise ValueError(
            f"inverse Fourier transform on {group.name} needs coefficients for every irrep; missing {missing}"
        )
    total = None
    for rho in group.irreps():
        c = coeffs[rho]
        mats = torch.as_tensor(rho.matrices, dtype=c.dtype, device=c.device)
        term = torch.einsum("gij,...ij->...g", mats, c) * (np.sqrt(rho.dim) / rho.endomorphism_dim)
        total = term if total is None else total + term
    return total


def fourier_energy(coeffs: dict[Irrep, torch.Tensor]) -> torch.Tensor:
    """Σ_ρ ‖f̂(ρ)‖²_F / c_ρ, which Parseval equates with the mean of f² over the group."""
    return sum((c**2).sum(dim=(-1, -2)) / rho.endomorphism_dim for rho, c in coeffs.items())


def parse_irreps(group: PlanarGroup, spec: str | list) -> tuple[Irrep, ...]:
    """Irreps selected by a mask spec: comma-separated tokens `[M*]NAME`, NAME an irrep name
    (trivial, flip, sign, sign_flip, rot1, rot2, …) or an integer frequency (all irreps of that frequency).

    "rot1" is C_4's frequency-1 channel (GISD on Ant); "trivial,flip,trivial,flip" or "2*trivial,2*flip" is
    two copies of C_2's trivial ⊕ sign (GISD on Quadruped); "trivial" gives purely invariant skills.
    """
    tokens = spec if isinstance(spec, list) else [t.strip() for t in str(spec).split(",")]
    by_name = {r.name: r for r in group.irreps()}
    valid = ", ".join(list(by_name) + sorted({str(r.frequency) for r in group.irreps()}))
    out: list[Irrep] = []
    for tok in tokens:
        if not tok:
            raise ValueError(f"empty irrep token in {spec!r}; valid irreps of {group.name}: {valid}")
        count, _, name = tok.rpartition("*")
        try:
            copies = int(count) if count else 1
        except ValueError:
            raise ValueError(f"bad multiplicity {count!r} in irrep token {tok!r}") from None
        if copies < 1:
            raise ValueError(f"multiplicity must be >= 1 in irrep token {tok!r}")
        if name in by_name:
            chosen = [by_name[name]]
        elif name.lstrip("-").isdigit():
            chosen = [r for r in group.irreps() if r.frequency == int(name)]
        else:
            chosen = []
        if not chosen:
            raise ValueError(f"unknown irrep {name!r} for {group.name}; valid irreps: {valid}")
        out += chosen * copies
    return tuple(out)


@dataclass(frozen=True)
class FourierSpace:
    """The space φ_F maps into: a direct sum of chosen irreps (the frequency mask M keeps exactly these).

    `representation` is how skills and encoder outputs transform; `blocks` gives each irrep's slice.
    """

    group: PlanarGroup
    irreps: tuple[Irrep, ...]

    @classmethod
    def from_spec(cls, group: PlanarGroup, spec: str | list) -> "FourierSpace":
        return cls(group, parse_irreps(group, spec))

    @property
    def dim(self) -> int:
        return sum(r.dim for r in self.irreps)

    @property
    def representation(self) -> Representation:
        rep = direct_sum(list(self.irreps), name="fourier(" + ",".join(r.name for r in self.irreps) + ")")
        return rep

    @property
    def blocks(self) -> list[tuple[Irrep, slice]]:
        out, i = [], 0
        for r in self.irreps:
            out.append((r, slice(i, i + r.dim)))
            i += r.dim
        return out

    def invariant_mask(self) -> np.ndarray:
        """True on the coordinates of trivial irreps (the group-invariant part of a skill)."""
        m = np.zeros(self.dim, dtype=bool)
        for r, sl in self.blocks:
            m[sl] = r.kind == "trivial"
        return m

    def spec(self) -> str:
        return ",".join(r.name for r in self.irreps)


def frequency_mask(coeffs: dict[Irrep, torch.Tensor], frequencies) -> dict[Irrep, torch.Tensor]:
    """M·f̂: keep the coefficients of irreps whose frequency is in `frequencies`, zero the rest."""
    keep = set(frequencies)
    return {r: (c if r.frequency in keep else torch.zeros_like(c)) for r, c in coeffs.items()}
