"""Mixed precision: the wide hidden matmuls may run in bfloat16, everything a loss reads stays float32.

Inside a `torch.autocast(..., dtype=torch.bfloat16)` region (`SkillAgent(precision="bf16")`) linear and
convolution layers compute in bfloat16. bfloat16 keeps 8 significant bits, too few for what the losses
difference and regress: φ(s′) − φ(s) between two encodings of similar size, Q-values against Bellman
targets, and the raw observations themselves (a position of 10 is rounded to 1/16, more than a step
moves). So a network's input and output layers (`MemberLinear(full_precision=True)`,
`EquivariantLinear(full_precision=True)`)
always compute in float32 from a float32 copy of their input, only the wide hidden-to-hidden layers
autocast, and weight assembly (`AssembledModule.weights`) and group averaging never do. The layers'
parameters, the optimiser state and the losses are float32
throughout; an equivariant layer's weight is tied exactly, so rounding it to bfloat16 keeps it equivariant.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch


@contextmanager
def no_autocast(device_type: str):
    """Leave any autocast region of `device_type` for the duration of the block."""
    with torch.autocast(device_type, enabled=False):
        yield
