"""What an environment declares once, for everything that runs it: its `EnvSpec`, in one registry.

Each environment module ends by registering its spec, and `gisd.envs` imports the built-in modules:

    register(EnvSpec(
        name="arena", id="gisd/PlanarArena-v0", entry_point="gisd.envs.arena:PlanarArenaEnv", horizon=100,
        preset=dict(hidden=(128, 128), lr=1e-3), gisd=dict(policy="equivariant", irreps="rot1"),
        vector="gisd.envs.vector:ArenaVectorEnv", coverage_region=(-20, 20, -20, 20), walls=WALLS,
    ))

The CLI's names, the presets (`gisd.training.config.PRESETS`), the batched back-ends (`make_vector`) and the
evaluation's coverage region, walls, dead ends and scripted skills are all read from it. A user's own
environment (`package.module:Class`, or any registered Gymnasium id) gets a spec built from one instance of
it, once, with no preset and no batched back-end.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

OBSERVATIONS = ("vector", "pixels")
DECLARED = ("coverage_region", "walls", "dead_ends", "scripted_waypoints")
"""What an environment declares for evaluation; None where it declares nothing."""


@dataclass(frozen=True, eq=False)
class EnvSpec:
    """One environment: its names, its horizon, its presets, how it is batched and what evaluation reads."""

    name: str
    """The short name: `--env`, and the prefix of its presets."""
    id: str
    """The Gymnasium id it is registered under."""
    entry_point: str | Callable[..., gym.Env]
    """`package.module:Class`, or the class."""
    horizon: int
    """Steps per episode (Gymnasium's max_episode_steps); skill episodes never end before it."""
    preset: Mapping[str, Any] | None = None
    """Config fields that both methods' presets `<name>-metra` and `<name>-gisd` set; None: no preset."""
    metra: Mapping[str, Any] = field(default_factory=dict)
    """What `<name>-metra` sets besides `preset` and `algo`."""
    gisd: Mapping[str, Any] = field(default_factory=dict)
    """What `<name>-gisd` sets besides `preset` and `algo`."""
    more_presets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Further presets, `<name>-<key>`: what each sets besides `preset`, `algo` among it."""
    vector: str | None = None
    """`package.module:Class` of a natively batched `gisd.envs.vector.VectorEnv`, built as
    Class(template, num_envs, seed) from one environment; None: Gymnasium environments stepped in a loop."""
    vector_threads: bool = False
    """Whether the batched back-end steps its simulators in threads and takes `threads=`."""
    observation: str = "vector"
    """"vector" (numbers) or "pixels" (images, channels first)."""
    frame_stack: int = 1
    """How many rendered frames a pixel observation stacks."""
    coverage_region: tuple[float, float, float, float] | None = None
    """(xmin, xmax, ymin, ymax): the region whose cells coverage is a fraction of."""
    walls: np.ndarray | None = None
    """(xmin, xmax, ymin, ymax) boxes, one per row: what plots draw and what free cells exclude."""
    dead_ends: np.ndarray | None = None
    """(xmin, xmax, ymin, ymax) boxes whose visits evaluation counts."""
    scripted_waypoints: tuple[np.ndarray, ...] | None = None
    """A scripted skill set, each skill (K, 2) waypoints joined by straight moves (`gisd baseline`)."""
    tasks: tuple[str, ...] = ()
    """The downstream tasks (`gisd.downstream.hierarchical.TASKS`) that reuse skills learnt here."""

    def __post_init__(self):
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"{self.name}: horizon must be an int >= 1, got {self.horizon!r}")
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"{self.name}: observation must be one of {OBSERVATIONS}, got {self.observation!r}")
        if self.frame_stack < 1 or (self.frame_stack > 1 and self.observation != "pixels"):
            raise ValueError(f"{self.name}: a frame stack of {self.frame_stack} needs pixel observations")
        if self.vector_threads and self.vector is None:
            raise ValueError(f"{self.name}: vector_threads needs a batched back-end (vector)")
        if self.preset is None and (self.metra or self.gisd or self.more_presets):
            raise ValueError(f"{self.name}: method presets need the shared `preset` (an empty dict if none)")
        if any("algo" not in p for p in self.more_presets.values()):
            raise ValueError(f"{self.name}: every one of more_presets names its algo")
        # read-only, so that a preset built from a spec cannot change the spec
        for name in ("preset", "metra", "gisd"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, types.MappingProxyType(dict(getattr(self, name))))
        more = {k: types.MappingProxyType(dict(v)) for k, v in self.more_presets.items()}
        object.__setattr__(self, "more_presets", types.MappingProxyType(more))

    def vector_backend(self) -> Callable | None:
        """The class named by `vector`, imported; None for the looped back-end."""
        return None if self.vector is None else _load(self.vector)


SPECS: dict[str, EnvSpec] = {}
"""The registered environments by short name, in the order they registered."""
_USER_SPECS: dict[str, EnvSpec] = {}


def register(spec: EnvSpec) -> EnvSpec:
    """Add `spec` to the registry and its id to Gymnasium's; ValueError when another spec has its name or id."""
    for other in SPECS.values():
        if (other.name == spec.name) != (other.id == spec.id):
            raise ValueError(f"{spec.name} ({spec.id}) clashes with the registered {other.name} ({other.id})")
    SPECS[spec.name] = spec
    if spec.id not in gym.registry:
        gym.register(id=spec.id, entry_point=spec.entry_point, max_episode_steps=spec.horizon, disable_env_checker=True)
    return spec


def spec_of(name: str) -> EnvSpec:
    """The spec of a short name, of a registered spec's Gymnasium id, or of a user's environment (see `env_id`).

    A user's environment's spec is read from one instance of it, built at the first call and cached: its
    horizon, whether its observations are images, and the attributes in `DECLARED` it has. ValueError as
    `env_id` raises it.
    """
    spec = _registered(name)
    if spec is not None:
        return spec
    if name not in _USER_SPECS:
        gid = env_id(name)
        _USER_SPECS[name] = _registered(gid) or _user_spec(name, gid)
    return _USER_SPECS[name]


def _registered(name: str) -> EnvSpec | None:
    if name in SPECS:
        return SPECS[name]
    return next((s for s in SPECS.values() if s.id == name), None)


def is_user_env(name: str) -> bool:
    """Whether `name` is neither a registered short name nor a registered spec's id."""
    return _registered(name) is None


def env_id(name: str) -> str:
    """The Gymnasium id for a short name, a spec's id, `module:Class`, `module:Env-v0` or a registered id;
    ValueError with the reason (the valid short names, a module that does not import, a class that is not
    an environment)."""
    spec = _registered(name)
    if spec is not None:
        return spec.id
    if ":" in name:
        return _user_env(name)
    if name in gym.registry:
        return name
    raise ValueError(
        f"unknown environment {name!r}; valid: {', '.join(SPECS)}, a registered Gymnasium id, or "
        f"package.module:Class for an environment of one's own"
    )


def _user_env(name: str) -> str:
    """Import `package.module` of `package.module:Class` and register the class (as gisd-user/...-v0), or
    return the id `package.module:Env-v0` names once the module has registered it."""
    module, _, attr = name.partition(":")
    if not module or not attr:
        raise ValueError(f"--env {name!r}: expected package.module:Class")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if os.getcwd() in sys.path or exc.name != module.split(".")[0]:
            raise ValueError(f"--env {name!r}: cannot import {module} ({exc})") from None
        sys.path.insert(0, os.getcwd())  # as `python -m` would: a module in the current folder
        return _user_env(name)
    except Exception as exc:  # the user's module fails as it imports
        raise ValueError(f"--env {name!r}: importing {module} failed ({type(exc).__name__}: {exc})") from None
    if attr in gym.registry:  # module:Env-v0, an id the module registers
        return attr
    cls = getattr(mod, attr, None)
    if cls is None:
        raise ValueError(f"--env {name!r}: {module} has no {attr}")
    if not (isinstance(cls, type) and issubclass(cls, gym.Env)):
        raise ValueError(f"--env {name!r}: {attr} is not a Gymnasium environment class (a gymnasium.Env subclass)")
    steps = getattr(cls, "max_episode_steps", None)
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"--env {name!r}: {attr} declares no max_episode_steps (its fixed horizon, an int ≥ 1)")
    gid = f"gisd-user/{module}.{attr}-v0"
    if gid not in gym.registry:
        gym.register(id=gid, entry_point=cls, max_episode_steps=steps, disable_env_checker=True)
    return gid


def _user_spec(name: str, gid: str) -> EnvSpec:
    """A spec read from one instance of a user's environment."""
    registered = gym.spec(gid)
    if registered.max_episode_steps is None:
        raise ValueError(f"{name!r} has no max_episode_steps; skill discovery needs a fixed horizon")
    env = gym.make(gid)
    try:
        space, declared = env.observation_space, {a: getattr(env.unwrapped, a, None) for a in DECLARED}
    finally:
        env.close()
    pixels = isinstance(space, gym.spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3
    return EnvSpec(
        name=name,
        id=gid,
        entry_point=registered.entry_point,
        horizon=registered.max_episode_steps,
        observation="pixels" if pixels else "vector",
        **declared,
    )


def _load(path: str):
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


def lazy_import(name: str) -> types.ModuleType:
    """The module `name`, executed at its first attribute access (the standard library's LazyLoader): what
    `import name` then gives everywhere. A module already imported is returned as it is."""
    if name in sys.modules:
        return sys.modules[name]
    found = importlib.util.find_spec(name)
    if found is None:
        raise ModuleNotFoundError(f"no module named {name!r}", name=name)
    found.loader = importlib.util.LazyLoader(found.loader)
    module = importlib.util.module_from_spec(found)
    sys.modules[name] = module
    found.loader.exec_module(module)
    return module
