"""Fixed observation statistics for METRA's preset normalisation.

METRA normalises Ant observations by a mean and standard deviation computed once from 10,000 rollouts
of 50 steps with uniformly random actions. `compute_observation_statistics` recomputes them the same way;
`python -m gisd.envs.statistics ant` writes them to gisd/envs/data/, where `observation_statistics` reads
them. These statistics are not invariant under the symmetry: GISD runs without normalisation, or with
their orbit average (`gisd.agents.networks.orbit_averaged_statistics`), which keeps equivariance.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from gisd.errors import UserError

DATA = Path(__file__).parent / "data"


def compute_observation_statistics(env: str, rollouts: int = 10_000, steps: int = 50, batch: int = 100, seed: int = 0):
    from gisd.envs.vector import make_vector

    venv = make_vector(env, batch, seed=seed)
    rng = np.random.default_rng(seed)
    low, high = venv.single_action_space.low, venv.single_action_space.high
    total = np.zeros(venv.single_observation_space.shape, dtype=np.float64)
    total_sq = np.zeros_like(total)
    count = 0
    for i in range(0, rollouts, batch):
        obs, _ = venv.reset(seed=seed + i)
        for _ in range(steps):
            obs, _ = venv.step(rng.uniform(low, high, size=(batch, *low.shape)))
            total += obs.sum(0)
            total_sq += (obs.astype(np.float64) ** 2).sum(0)
            count += len(obs)
    mean = total / count
    std = np.sqrt(np.maximum(total_sq / count - mean**2, 0.0))
    return mean, np.maximum(std, 1e-6)


def observation_statistics(env: str) -> tuple[np.ndarray, np.ndarray]:
    path = DATA / f"{env}_obs_stats.npz"
    if not path.exists():
        raise UserError(f"no preset observation statistics for {env!r}; compute them with `python -m gisd.envs.statistics {env}`")
    data = np.load(path)
    return data["mean"], data["std"]


if __name__ == "__main__":
    name = sys.argv[1] if len(sys.argv) > 1 else "ant"
    m, s = compute_observation_statistics(name)
    DATA.mkdir(exist_ok=True)
    np.savez(DATA / f"{name}_obs_stats.npz", mean=m, std=s)
    print(f"wrote {DATA / f'{name}_obs_stats.npz'}: mean {np.round(m, 3).tolist()}\nstd {np.round(s, 3).tolist()}")
