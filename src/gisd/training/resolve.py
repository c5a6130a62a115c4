"""The configuration of one skill-discovery run, resolved from what its caller names: a base (a preset, a saved
config, or the sized config of an environment of the user's own), then explicit fields, then `KEY=VALUE`
overrides. `gisd train` and `gisd sweep` resolve their runs' configs here.

    cfg, name = resolve_config(env="maze", algo="gisd", seed=3, overrides=["lr=3e-4"])
    cfg, name = resolve_config(preset="ant-metra", steps=100_000)
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from gisd.agents.methods import method_named
from gisd.errors import UserError
from gisd.training.config import Config, config_for_env, default_preset_for
from gisd.training.config import preset as preset_config

DEFAULT_PRESET = "arena-gisd"
"""The preset of a run that names neither a preset nor an environment with one."""


def resolve_config(
    *,
    preset: str | None = None,
    saved: Path | None = None,
    overrides=(),
    progress: bool | None = None,
    **explicit,
) -> tuple[Config, str]:
    """A run's validated Config, and the name its default folder takes after (the preset, or ENV-ALGO).

    The base is the preset `preset`; else the config in `saved` (a config.json), where that file exists;
    else, for an environment of the user's own (`package.module:Class`), `user_env_config`; else the preset of
    (env, algo), or DEFAULT_PRESET where there is none. Then the `explicit` fields (env, algo, policy, irreps,
    steps, seed, device, precision, …; None leaves a field as the base has it), then `overrides`, `KEY=VALUE`
    items typed as the field (`parse_override`), then `progress` where it is given.

    :raises UserError: an unknown preset, environment, algorithm or field, a value of the wrong type, or a
        config that does not validate.
    """
    explicit = {k: v for k, v in explicit.items() if v is not None}
    if preset:
        cfg = preset_config(preset)
    elif saved is not None and Path(saved).exists():
        cfg = Config.load(saved)
    elif "env" in explicit and _is_user_env(explicit["env"]):
        cfg = user_env_config(explicit["env"], explicit.get("algo", "gisd"))
    else:
        name = default_preset_for(explicit.get("env", "arena"), explicit.get("algo", "gisd"))
        cfg = preset_config(name or DEFAULT_PRESET)
    for item in overrides:
        k, v = parse_override(cfg, item)
        explicit[k] = v
    if progress is not None:
        explicit["progress"] = progress
    cfg = cfg.override(**explicit)
    cfg.validate()
    name = (preset or f"{cfg.env}-{cfg.algo}").replace(":", ".")  # package.module:Class as a folder name
    return cfg, name


def parse_override(cfg, item: str) -> tuple[str, object]:
    """KEY=VALUE, converted to the type of the config field KEY."""
    key, sep, value = item.partition("=")
    fields = {f.name: f for f in dataclasses.fields(cfg)}
    if not sep:
        raise UserError(f"--set expects KEY=VALUE, got {item!r}")
    if key not in fields:
        raise UserError(f"--set: unknown config field {key!r}; valid: {', '.join(fields)}")
    current = getattr(cfg, key)
    try:
        if isinstance(current, bool):
            if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return key, value.lower() in ("true", "1", "yes")
        if isinstance(current, tuple):
            return key, tuple(int(v) for v in value.split(",") if v.strip())
        parsed = type(current)(value)
    except ValueError:
        raise UserError(f"--set {key}: cannot read {value!r} as {type(current).__name__}") from None
    if isinstance(parsed, float) and not math.isfinite(parsed):
        raise UserError(f"--set {key}: expected a finite number, got {value!r}")
    return key, parsed


def user_env_config(env: str, algo: str) -> Config:
    """The configuration of an environment of the user's own (`--env module:Class`): its networks as wide as its
    observations ask (`config_for_env`); UserError when it does not import, build or, for GISD, declare a symmetry."""
    from gisd.envs import make, symmetry_of

    try:
        e = make(env)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    except Exception as exc:
        raise UserError(f"--env {env!r}: the environment cannot be built ({type(exc).__name__}: {exc})") from None
    try:
        sym = symmetry_of(e)
        if method_named(algo).needs_symmetry and sym is None:
            raise UserError(
                f"--env {env!r} declares no Symmetry (a `symmetry` attribute), which GISD needs; "
                f"declare one (README: Adding your own symmetric environment) or train --algo metra"
            )
        obs_dim = int(e.observation_space.shape[0]) if len(e.observation_space.shape) == 1 else 1024
        return config_for_env(env, algo, obs_dim, sym.group.order if sym is not None else 1)
    finally:
        e.close()


def _is_user_env(env: str) -> bool:
    from gisd.envs import is_user_env  # imported when needed: the environments import torch and the simulators

    return is_user_env(env)
