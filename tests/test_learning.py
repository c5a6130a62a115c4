"""On the arena, METRA and GISD learn skills that cover clearly more of the maze than a random policy.

A CPU-sized run (20,000 env steps, fixed seeds); the random reference follows the same protocol
(48 trajectories of 100 steps) averaged over seeds.
"""

import numpy as np
import pytest
import torch

from gisd.envs.arena import random_policy_coverage
from gisd.training.config import preset
from gisd.training.trainer import Trainer

STEPS = 20_000


@pytest.fixture(scope="module")
def random_reference():
    return float(np.mean([random_policy_coverage(num_trajectories=48, steps=100, seed=s) for s in range(5)]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["arena-metra", "arena-gisd"])
def test_skills_cover_clearly_more_than_a_random_policy(name, random_reference, tmp_path):
    torch.set_num_threads(1)  # as a sweep worker runs; more threads only contend at this size
    cfg = preset(name).override(steps=STEPS, eval_every=10**6, checkpoint_every=10**6, progress=False, seed=0)
    with Trainer(cfg, tmp_path / name) as run:
        last = run.run()[cfg.seed]
    assert last["env_steps"] == STEPS
    assert last["coverage"] > 1.3 * random_reference, (last["coverage"], random_reference)
