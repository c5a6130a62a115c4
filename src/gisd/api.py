"""The Python API: train skills, and put a trained run's frozen skills to work in one's own code.

    import gisd

    run = gisd.train("maze-gisd", seed=0, out="runs/maze")          # or seeds=[0, 1, 2, 3]: one batched process
    skills = gisd.load(run.folder)                                   # or any run folder
    z = skills.sample_skills(8, seed=0)                              # (8, D), uniform on the sphere
    a = skills.act(obs, z)                                           # deterministic actions, (8, action_dim)
    phi = skills.encode(obs)                                         # φ(s), in the skills' space
    gz = skills.transform_skill(g, z)                                # ρ_Z(g) z: the skill that is z turned by g

`train` takes any config field as a keyword (`gisd train --set` in Python) and resumes with `resume=True`;
bad input raises `gisd.errors.UserError` with the reason, as the CLI prints it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gisd.errors import UserError


@dataclass(frozen=True)
class Run:
    """A trained run: its folder (an ordinary run folder), config and last metrics row; `stopped`: why it
    stopped before its steps (non-finite numbers), else None."""

    folder: Path
    config: object
    env_steps: int
    metrics: dict
    stopped: str | None = None


def train(
    preset: str = "arena-gisd",
    *,
    out=None,
    seed: int = 0,
    seeds: list[int] | None = None,
    resume: bool = False,
    **changes,
) -> Run | list[Run]:
    """Train `preset` (any of `gisd.training.config.PRESETS`) with `changes` to its fields; one `Run`, or with
    `seeds` one per seed, trained together in one process (`gisd.training.trainer`) into OUT/seed<N>."""
    from gisd.training.config import Config
    from gisd.training.config import preset as preset_config
    from gisd.training.trainer import Trainer

    base = preset_config(preset)
    unknown = sorted(set(changes) - set(base.to_dict()))
    if unknown:
        raise UserError(f"unknown config field(s) {unknown}; valid: {', '.join(base.to_dict())}")
    changes.setdefault("progress", False)
    cfg = Config.from_dict({**base.to_dict(), **changes, "seed": seed})
    cfg.validate()
    if seeds is not None:
        out = Path(out) if out is not None else Path("runs") / f"{preset}-seeds"
    else:
        out = Path(out) if out is not None else Path("runs") / f"{preset}-seed{seed}"
    with Trainer(cfg, out, seeds=seeds, resume=resume) as trainer:
        last = trainer.run()
    runs = [Run(r.out, r.cfg, r.env_steps, last[r.seed], r.stopped) for r in trainer.records]
    return runs if seeds is not None else runs[0]


class SkillPolicy:
    """The frozen skill policy π(a | s, z) and encoder φ of a trained run, for one's own downstream code.

    :ivar skill_dim: D, the size of z.
    :ivar skill_space: GISD's Fourier skill space (`gisd.groups.FourierSpace`: irreps, ρ_Z), or None (METRA).
    :ivar group: the environment's symmetry group, or None where it declares none.
    :ivar symmetry: the environment's `Symmetry` (ρ on observations and actions), or None.
    """

    def __init__(self, run_dir, device: str = "cpu"):
        from gisd.agents.methods import skill_space
        from gisd.evaluation.evaluate import load_run_state, spaces_of

        loaded = load_run_state(run_dir, device)
        self.config, self._agent, self.folder = loaded.cfg, loaded.agent, Path(run_dir)
        self.epoch, self.env_steps, self.checkpoint = loaded.epoch, loaded.env_steps, loaded.checkpoint
        obs_shape, _, self.symmetry = spaces_of(self.config.env)
        self._obs_shape = tuple(obs_shape)
        self.group = self.symmetry.group if self.symmetry is not None else None
        self.skill_space = skill_space(self.config, self.symmetry)
        self.skill_dim = self._agent.skill_dim
        for p in self._agent.parameters():
            p.requires_grad_(False)

    def __repr__(self) -> str:
        return (
            f"SkillPolicy({self.config.algo} on {self.config.env}, D = {self.skill_dim}, {self.env_steps:,} env steps, "
            f"{self.folder})"
        )

    def sample_skills(self, n: int, seed: int = 0) -> np.ndarray:
        """n skills uniform on the unit sphere of R^D, as in training."""
        return self._agent.sample_skills(n, np.random.default_rng(seed))

    def act(self, obs, z, deterministic: bool = True) -> np.ndarray:
        """Actions (N, action_dim) for observations (N, ·) and skills (N, D); one observation and skill give one action."""
        obs, z, single = self._batch(obs, z)
        a = self._agent.act(obs, z, deterministic=deterministic)
        return a[0] if single else a

    def encode(self, obs) -> np.ndarray:
        """φ(s) (N, D) of observations (N, ·), or of one observation."""
        arr = np.asarray(obs, dtype=np.float32)
        single = arr.ndim == len(self._obs_shape)
        out = self._agent.encode(arr[None] if single else arr)
        return out[0] if single else out

    def transform_skill(self, g, z) -> np.ndarray:
        """ρ_Z(g) z: under GISD, the skill that does what z does, turned by g (π(g·a | g·s, g·z) = π(a | s, z))."""
        if self.skill_space is None:
            raise UserError(f"{self.config.algo} skills carry no group action (METRA's skills have no representation)")
        return self.skill_space.representation.apply(g, np.asarray(z, dtype=np.float64)).astype(np.float32)

    def _batch(self, obs, z):
        obs = np.asarray(obs) if not torch.is_tensor(obs) else obs.cpu().numpy()
        z = np.asarray(z, dtype=np.float32)
        single = obs.ndim == len(self._obs_shape)
        if single:
            obs, z = obs[None], z[None]
        if z.shape != (len(obs), self.skill_dim):
            raise UserError(f"skills must be ({len(obs)}, {self.skill_dim}) for {len(obs)} observations, got {z.shape}")
        if tuple(obs.shape[1:]) != self._obs_shape:
            raise UserError(f"observations of {self.config.env} are {self._obs_shape}, got {tuple(obs.shape[1:])}")
        return obs, z, single


def load(run_dir, device: str = "cpu") -> SkillPolicy:
    """The frozen skill policy of a run folder (its newest readable checkpoint); UserError for a folder that
    holds no run."""
    return SkillPolicy(run_dir, device)
