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
from pathlib import Path

import torch


@contextmanager
def no_autocast(device_type: str):
    """Leave any autocast region of `device_type` for the duration of the block."""
    with torch.autocast(device_type, enabled=False):
        yield


REQUESTS = ("auto", "fp32", "bf16")
"""What a run may ask for (`precision`): a compute precision, or `auto` to let the machine decide."""

BF16_UNITS = ("amx_bf16", "avx512_bf16")
"""The CPU's bf16 instructions (Linux's /proc/cpuinfo flags). Only AMX makes bf16 matmuls faster than fp32 ones:
on an Intel Xeon with avx512_bf16 and no AMX, bf16 ran at 79.7 GFLOP/s at 2048² against fp32's 144.9
(`benchmarks/bench_limits.py`, one thread), so `auto` counts AMX alone."""

BF16_LEARNS_AS_FP32: bool | None = True
"""Whether bf16 updates are measured to learn as fp32 ones do; None: not measured, False: measured to differ.
Until it is True, `auto` never picks bf16. Set from `docs/results/precision/` (4 maze seeds of GISD and of METRA
in each precision to 300k env steps, and an Ant seed of each): none of the 4 tests fixed before the runs, exact
permutation tests of final coverage and AUC, gives p < 0.05 (smallest 0.26), which at 4 seeds a side leaves
differences of up to about a third of the coverage open (the intervals there); tests/test_precision.py
recomputes the verdict from the committed runs."""


def bf16_units(cpuinfo: str | None = None) -> list[str]:
    """The CPU's bf16 instructions among `BF16_UNITS` (none where /proc/cpuinfo cannot be read)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except (OSError, UnicodeDecodeError):
            return []
    flags = set()
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            flags.update(value.split())
    return [u for u in BF16_UNITS if u in flags]


def resolve_precision(requested: str, device: torch.device, cpuinfo: str | None = None) -> tuple[str, str]:
    """(the update precision a run computes in, why): `fp32` and `bf16` as asked; `auto` picks bf16 only on
    hardware where bf16 matmuls are faster (AMX on a CPU, see `BF16_UNITS`; a CUDA device) and only once bf16
    is measured to learn as fp32 does (`BF16_LEARNS_AS_FP32`)."""
    if requested not in REQUESTS:
        raise ValueError(f"unknown precision {requested!r}; valid: {', '.join(REQUESTS)}")
    if requested != "auto":
        return requested, "asked for"
    device = torch.device(device)
    if device.type == "cpu":
        units = bf16_units(cpuinfo)
        if "amx_bf16" not in units:
            if units:
                return (
                    "fp32",
                    f"auto: this CPU has {', '.join(units)} but no AMX, where bf16 matmuls are slower than fp32",
                )
            return "fp32", "auto: this CPU has no bf16 units (amx_bf16), where bf16 is slower"
        has = f"this CPU has {', '.join(units)}"
    elif device.type == "cuda":
        has = "a CUDA device"
    else:
        return "fp32", f"auto: no bf16 path measured on {device.type}"
    if not BF16_LEARNS_AS_FP32:
        return "fp32", f"auto: {has}, but bf16 updates are not yet measured to learn as fp32 ones do"
    return "bf16", f"auto: {has}, and bf16 updates learn as fp32 ones do"
