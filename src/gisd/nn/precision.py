"""Mixed precision: the wide hidden matmuls may run in bfloat16, everything a loss reads stays float32.

Inside a `torch.autocast(..., dtype=torch.bfloat16)` region (`SkillAgent(precision="bf16")`) linear and
convolution layers compute in bfloat16. bfloat16 keeps 8 significant bits, too few for what the losses
difference and regress: φ(s′) − φ(s) between two encodings of similar size, Q-values against Bellman
targets, and the raw observations themselves (a position of 10 is rounded to 1/16, more than a step
moves). So a network's input and output layers (`MemberLinear(full_precision=True)`, `EquivariantLinear(full_precision=True)`)
always compute in float32 from a float32 copy of their input, only the wide hidden-to-hidden layers
autocast, and weight assembly (`AssembledModule.weights`) and group averaging never do. The layers' parameters, the optimiser state and the losses are float32
throughout; an equivariant layer's weight is tied exactly, so rounding it to bfloat16 keeps it equivariant.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch
from torch import nn


@contextmanager
def no_autocast(device_type: str):
    """Leave any autocast region of `device_type` for the duration of the block."""
    with torch.autocast(device_type, enabled=False):
        yield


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
