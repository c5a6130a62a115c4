"""A module whose weights are assembled from free parameters, with the assembly cached for inference."""

from __future__ import annotations

import torch
from torch import nn
from torch.autograd.graph import increment_version
from torch.optim.optimizer import register_optimizer_step_post_hook

from gisd.nn.precision import no_autocast


def _bump_versions(opt: torch.optim.Optimizer, args, kwargs) -> None:
    increment_version([p for group in opt.param_groups for p in group["params"]])


# Every optimiser's step bumps its parameters' version counters, whatever kernel it runs: a fused kernel
# (torch's `Adam(fused=True)`) writes them without, and the cache below would keep the stale weights. Hooked
# once for all optimisers, so that no optimiser needs to know of the cache.
register_optimizer_step_post_hook(_bump_versions)


class AssembledModule(nn.Module):
    """Base for layers whose weights are a function `assemble()` of their own parameters.

    Every pass reuses the last assembly while every parameter's version counter, storage, dtype and
    device are unchanged; a pass that needs a parameter gradient (grad mode on and a parameter requiring
    grad) gets it through `reattach` where the layer has one (`can_reattach`), else assembles afresh.
    Optimizer steps (any optimiser, fused kernels included: a step hook of this module bumps the versions),
    `load_state_dict`, `.to()` and in-place updates under `torch.no_grad()` (e.g. `target.lerp_(online, tau)`)
    bump the version and so invalidate the cache; writes through `.data` do not: call `clear_cache()` after them.
    """

    def __init__(self):
        super().__init__()
        self._cache: tuple | None = None
        self._low: tuple | None = None  # a low-precision copy for autocast passes (EquivariantLinear)

    def assemble(self) -> tuple[torch.Tensor, ...]:
        raise NotImplementedError

    def _key(self) -> tuple:
        return tuple((p._version, p.data_ptr(), p.dtype, p.device) for p in self.parameters(recurse=False))

    can_reattach = False
    """Whether `reattach` exists; otherwise a pass that needs a gradient assembles afresh."""

    def reattach(self, assembled: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        """The cached assembly made differentiable in the parameters without assembling again (one
        assembly per parameter change, however many passes need a gradient); see `EquivariantLinear`."""
        raise NotImplementedError

    def weights(self) -> tuple[torch.Tensor, ...]:
        """The assembled tensors: cached, and when a parameter gradient is needed, differentiable in the
        parameters (through `reattach`, or a fresh assembly). Assembly runs in the parameters' precision,
        also inside an autocast region."""
        with no_autocast(next(self.parameters(recurse=False)).device.type):
            return self._weights()

    def _weights(self) -> tuple[torch.Tensor, ...]:
        if torch.is_grad_enabled() and any(p.requires_grad for p in self.parameters(recurse=False)):
            if self.can_reattach:
                return self.reattach(self._cached())
            out = self.assemble()
            self._cache = (self._key(), tuple(None if t is None else t.detach() for t in out))
            return out
        return self._cached()

    def _cached(self) -> tuple[torch.Tensor, ...]:
        key = self._key()
        # a tensor made under inference_mode cannot be saved for a later backward through the input
        stale = self._cache is None or self._cache[0] != key
        if not stale and not torch.is_inference_mode_enabled():
            stale = any(t is not None and t.is_inference() for t in self._cache[1])
        if stale:
            with torch.no_grad():
                self._cache = (key, self.assemble())
        return self._cache[1]

    def clear_cache(self) -> None:
        """Forget the assembled weights; needed only after writing parameters through `.data`."""
        self._cache = self._low = None
