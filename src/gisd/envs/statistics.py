"""Fixed observation statistics for METRA's preset normalisation.

METRA normalises Ant observations by a fixed mean and standard deviation, its `ant_preset`: those
numbers are facts of the baseline, kept here as `OFFICIAL` and used by default (`obs_stats=official`).
`compute_observation_statistics` makes statistics of the same kind from rollouts with uniformly random
actions; `python -m gisd.envs.statistics ENV` writes them to gisd/envs/data/, where
`observation_statistics(ENV, "recomputed")` reads them. Neither is invariant under the symmetry: GISD
runs without normalisation, or with their orbit average (`gisd.agents.networks.orbit_averaged_statistics`),
which keeps equivariance.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from gisd.errors import UserError

DATA = Path(__file__).parent / "data"

OFFICIAL: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    # METRA's ant_preset (29-d: qpos[:15], qvel[:14])
    "ant": (
        (
            0.00486117,
            0.011312,
            0.7022248,
            0.8454677,
            -0.00102548,
            -0.00300276,
            0.00311523,
            -0.00139029,
            0.8607109,
            -0.00185301,
            -0.8556998,
            0.00343217,
            -0.8585605,
            -0.00109082,
            0.8558013,
            0.00278213,
            0.00618173,
            -0.02584622,
            -0.00599026,
            -0.00379596,
            0.00526138,
            -0.0059213,
            0.27686235,
            0.00512205,
            -0.27617684,
            -0.0033233,
            -0.2766923,
            0.00268359,
            0.27756855,
        ),
        (
            0.62473416,
            0.61958003,
            0.1717569,
            0.28629342,
            0.20020866,
            0.20572574,
            0.34922406,
            0.40098143,
            0.3114514,
            0.4024826,
            0.31057045,
            0.40343934,
            0.3110796,
            0.40245822,
            0.31100526,
            0.81786263,
            0.8166509,
            0.9870919,
            1.7525449,
            1.7468817,
            1.8596431,
            4.502961,
            4.4070187,
            4.522444,
            4.3518476,
            4.5105968,
            4.3704205,
            4.5175962,
            4.3704395,
        ),
    ),
}
"""The preset statistics (mean, std) of METRA's official code, per environment."""
SOURCES = ("official", "recomputed")
OFFICIAL["ant-d4"] = OFFICIAL["ant"]  # the same robot and observation, declaring its whole group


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


def observation_statistics(env: str, source: str = "official") -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) for `env` from `source`: METRA's official preset or this project's recomputation."""
    if source not in SOURCES:
        raise UserError(f"unknown obs_stats {source!r}; valid: {', '.join(SOURCES)}")
    if source == "official":
        if env not in OFFICIAL:
            raise UserError(
                f"METRA's code has no preset statistics for {env!r} (it has them for {', '.join(OFFICIAL)}); "
                f"use obs_stats=recomputed, or normalize_obs=none"
            )
        mean, std = OFFICIAL[env]
        return np.array(mean), np.array(std)
    path = DATA / f"{env}_obs_stats.npz"
    if not path.exists():
        raise UserError(
            f"no recomputed observation statistics for {env!r}; compute them with `python -m gisd.envs.statistics {env}`"
        )
    data = np.load(path)
    return data["mean"], data["std"]


if __name__ == "__main__":
    name = sys.argv[1] if len(sys.argv) > 1 else "ant"
    m, s = compute_observation_statistics(name)
    DATA.mkdir(exist_ok=True)
    np.savez(DATA / f"{name}_obs_stats.npz", mean=m, std=s)
    print(f"wrote {DATA / f'{name}_obs_stats.npz'}: mean {np.round(m, 3).tolist()}\nstd {np.round(s, 3).tolist()}")
