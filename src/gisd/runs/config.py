"""The configuration every run shares, skill training and downstream training alike, and its config.json.

A run's config is a flat, typed dataclass saved as config.json in its folder. `RunSettings` holds what the
epoch loop reads (length, seed, device, episodes per epoch, evaluation and checkpoint cadence), `SacSettings`
the off-policy SAC learner's settings. The defaults are METRA's, the skill trainer's (`gisd.training.config`);
a run that trains something else on top of them (the downstream high level) overrides only the defaults that
differ, and `RunConfig` reads and writes the file for it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from gisd.errors import UserError
from gisd.runs.checkpoint import atomic_write_text


def check_positive(cfg, names: tuple[str, ...]) -> None:
    for name in names:
        if getattr(cfg, name) < 1:
            raise UserError(f"{name} must be >= 1, got {getattr(cfg, name)}")


def check_widths(cfg, name: str) -> None:
    widths = getattr(cfg, name)
    if not widths or any(h < 1 for h in widths):
        raise UserError(f"{name} must be a non-empty list of positive widths, got {widths}")


@dataclass
class RunSettings:
    """What the epoch loop of a run reads (`gisd.runs.loop`)."""

    steps: int = 200_000
    """Total environment steps."""
    seed: int = 0
    device: str = "auto"
    """`auto` (CUDA when present), `cpu`, `cuda`, `cuda:1`, …"""
    num_envs: int = 8
    """Episodes collected side by side per epoch (METRA: 8)."""
    eval_every: int = 10
    """Evaluate every this many epochs (and after the last)."""
    checkpoint_every: int = 10
    """Write a checkpoint (ckpt_<epoch>.pt) every this many epochs; also after the last and on SIGINT/SIGTERM."""
    keep_checkpoints: int = 2
    """Checkpoints kept in the folder (the newest); older ones are deleted."""
    progress: bool = True
    """A progress bar on stderr."""

    def validate_run(self) -> None:
        check_positive(self, ("steps", "num_envs", "eval_every", "checkpoint_every", "keep_checkpoints"))
        if not isinstance(self.progress, bool):
            raise UserError(f"progress must be true or false, got {self.progress!r}")
        if not 0 <= self.seed < 2**32:
            raise UserError(f"seed must be in [0, 2^32), got {self.seed}")


@dataclass
class SacSettings:
    """Soft actor-critic on a replay buffer (`gisd.agents.sac`): `grad_steps` updates per epoch once
    `learning_starts` transitions are stored (METRA: 50 updates per 8 episodes)."""

    grad_steps: int = 50
    learning_starts: int = 10_000
    """Transitions stored before the first update."""
    buffer_size: int = 1_000_000
    batch_size: int = 256
    hidden: tuple[int, ...] = (1024, 1024)
    """Widths of the actor and the critics (METRA: 1024, 1024)."""
    lr: float = 1e-4
    """Adam's step size for every network and α."""
    discount: float = 0.99
    tau: float = 5e-3
    alpha_init: float = 0.01
    target_entropy_scale: float = 0.5
    """Target entropy = -scale · (action dimension) (METRA: half of it)."""
    tanh_correction: str = "metra"
    """The tanh term of log π(a) (`gisd.nn.policy.TANH_CORRECTIONS`): `metra`, log(clip(1 − tanh(u)², 0, 1) +
    1e-6) per dimension as METRA's code computes it, which caps at ~13.8 nats where the action saturates; or
    `exact`, 2 (log 2 − u − softplus(−2u))."""

    def sac_arguments(self, action_dim: int) -> dict:
        """The SAC learner's keyword arguments (`gisd.agents.sac.SoftActorCritic`) for actions of `action_dim`."""
        return dict(
            lr=self.lr,
            discount=self.discount,
            tau=self.tau,
            alpha_init=self.alpha_init,
            target_entropy=-self.target_entropy_scale * action_dim,
            tanh_correction=self.tanh_correction,
        )

    def validate_sac(self) -> None:
        check_positive(self, ("grad_steps", "buffer_size", "batch_size"))
        if self.learning_starts < 0:
            raise UserError(f"learning_starts must be >= 0, got {self.learning_starts}")
        check_widths(self, "hidden")
        for name in ("lr", "tau", "alpha_init", "target_entropy_scale"):
            if not math.isfinite(getattr(self, name)):
                raise UserError(f"{name} must be a finite number, got {getattr(self, name)}")
        for name in ("lr", "tau", "alpha_init"):
            if not getattr(self, name) > 0:
                raise UserError(f"{name} must be > 0, got {getattr(self, name)}")
        from gisd.nn.policy import TANH_CORRECTIONS

        if self.tanh_correction not in TANH_CORRECTIONS:
            raise UserError(f"unknown tanh_correction {self.tanh_correction!r}; valid: {', '.join(TANH_CORRECTIONS)}")
        if self.tau > 1:
            raise UserError(f"tau must be <= 1 (a Polyak rate), got {self.tau}")
        if not 0 <= self.discount < 1:
            raise UserError(f"discount must be in [0, 1), got {self.discount}")


@dataclass
class RunConfig(SacSettings, RunSettings):
    """A run's config and its config.json: lists in the file, tuples in the dataclass."""

    before_fields: ClassVar[dict] = {"tanh_correction": "exact"}
    """The value a field had before it existed, for a config.json saved before then: such a run continues as
    it was made (METRA's tanh correction became the default with the field)."""
    config_name: ClassVar[str] = "config"
    """What the file is called in messages."""
    folder_name: ClassVar[str] = "run folder"

    def validate(self) -> None:
        self.validate_run()
        self.validate_sac()

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict):
        fields = dataclasses.fields(cls)
        unknown = sorted(set(d) - {f.name for f in fields})
        if unknown:
            raise UserError(f"unknown {cls.config_name} field(s) {unknown}")
        widths = {f.name for f in fields if isinstance(f.default, tuple)}
        d = {**cls.before_fields, **d}
        return cls(**{k: tuple(v) if k in widths else v for k, v in d.items()})

    @classmethod
    def load(cls, path):
        """The config a run saved (its config.json); UserError if it is missing or not this kind of config."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise UserError(f"{path} not found: not a {cls.folder_name}") from None
        except json.JSONDecodeError as exc:
            raise UserError(f"{path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
        if not isinstance(d, dict):
            raise UserError(f"{path} is not a {cls.config_name} (not a JSON object)")
        try:
            return cls.from_dict(d)
        except (UserError, TypeError) as exc:
            raise UserError(f"{path} is not a {cls.config_name} ({exc})") from None

    def save(self, path: Path) -> None:
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2) + "\n")

    def override(self, **changes):
        return dataclasses.replace(self, **changes)
