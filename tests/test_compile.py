"""`compile=true` (torch.compile of the networks) changes the speed of an update, not what it computes."""

import copy

import torch

from gisd.agents.methods import build_agent
from gisd.envs import make, symmetry_of
from gisd.training.config import preset
from gisd.training.trainer import RESUMABLE_CHANGES, compile_networks


def test_a_compiled_agent_takes_the_eager_update_and_keeps_its_state_dict():
    sym = symmetry_of(make("arena"))
    torch.manual_seed(0)
    eager = build_agent(preset("arena-metra").override(hidden=(8, 8)), (2,), 2, sym, torch.device("cpu"))
    compiled = copy.deepcopy(eager)
    compile_networks(compiled)
    g = torch.Generator().manual_seed(0)
    batch = {
        "obs": torch.randn(64, 2, generator=g) * 5,
        "next_obs": torch.randn(64, 2, generator=g) * 5,
        "action": torch.rand(64, 2, generator=g) * 2 - 1,
        "done": torch.zeros(64),
        "skill": torch.nn.functional.normalize(torch.randn(64, 2, generator=g), dim=-1),
    }
    torch.manual_seed(1)
    want = eager.update(batch)
    torch.manual_seed(1)
    got = compiled.update(batch)
    for key, value in want.items():
        torch.testing.assert_close(got[key], value, rtol=1e-5, atol=1e-6, msg=key)
    assert list(compiled.state_dict()) == list(eager.state_dict())  # checkpoints of either load into the other
    assert "compile" in RESUMABLE_CHANGES
