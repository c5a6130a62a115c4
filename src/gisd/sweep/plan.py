"""The runs of a sweep: one `RunSpec` per (algorithm, seed), each config resolved as `gisd train` resolves
one, and the groups of seeds that train together in one process."""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from gisd.agents.methods import method_named
from gisd.errors import UserError
from gisd.training.resolve import resolve_config


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: where it lives and the whole config it trains with (`Config.to_dict()`)."""

    name: str
    folder: str
    """Absolute path: a Ray worker does not run in the driver's working folder."""
    config: dict
    threads: int = 1
    """Cores of the run: its torch threads, and the cores a local worker is pinned to."""


@dataclass(frozen=True)
class SeedGroup:
    """Runs of a sweep that differ only by seed, trained together in one process (`gisd.training.trainer`)."""

    name: str
    specs: tuple[RunSpec, ...]

    @property
    def threads(self) -> int:
        return self.specs[0].threads

    @property
    def folder(self) -> str:
        return self.specs[0].folder


def run_name(env: str, algo: str, seed: int) -> str:
    return f"{env}-{algo}-seed{seed}"


def plan(
    env: str,
    algos: Iterable[str],
    seeds: Iterable[int],
    out,
    *,
    steps: int | None = None,
    policy: str | None = None,
    irreps: str | None = None,
    device: str | None = None,
    precision: str | None = None,
    overrides: Iterable[str] = (),
    threads: int = 1,
) -> list[RunSpec]:
    """The runs of a sweep, each config resolved as `gisd train --env ENV --algo A --seed S` would.

    :param policy: GISD's SAC variant (METRA runs ignore it, so it is not written into their configs).
    :param irreps: GISD's frequency mask (likewise).
    :param overrides: `KEY=VALUE` items applied to every run, as `gisd train --set`.
    :raises UserError: an unknown environment, algorithm or config field, or a value of the wrong type.
    """
    specs = []
    for algo in dict.fromkeys(algos):
        for seed in dict.fromkeys(seeds):
            if not 0 <= seed < 2**32:
                raise UserError(f"seed must be in [0, 2**32), got {seed}")
            folder = (Path(out) / run_name(env, algo, seed)).absolute()
            owned = method_named(algo).fields
            cfg, _ = resolve_config(
                env=env,
                algo=algo,
                policy=policy if "policy" in owned else None,
                irreps=irreps if "irreps" in owned else None,
                steps=steps,
                seed=seed,
                device=device,
                precision=precision,
                overrides=list(overrides),
                progress=False,
            )
            # the run's share of the machine, for torch and for a simulator that steps in threads (on Ray a
            # worker sees every core of its node)
            cfg = cfg.override(threads=threads)
            specs.append(RunSpec(folder.name, str(folder), cfg.to_dict(), threads))
    return specs


def group_by_seed(specs: list[RunSpec], size: int) -> list:
    """The specs, with those that differ only by seed gathered into `SeedGroup`s of at most `size` (1: none)."""
    if size <= 1:
        return list(specs)
    by_config: dict[str, list[RunSpec]] = {}
    for spec in specs:
        key = json.dumps({k: v for k, v in spec.config.items() if k != "seed"}, sort_keys=True)
        by_config.setdefault(key, []).append(spec)
    items = []
    for same in by_config.values():
        for i in range(0, len(same), size):
            chunk = tuple(same[i : i + size])
            items.append(
                chunk[0]
                if len(chunk) == 1
                else SeedGroup(
                    f"{chunk[0].name.rsplit('-seed', 1)[0]}-seeds{'+'.join(str(s.config['seed']) for s in chunk)}",
                    chunk,
                )
            )
    return items


def names(item) -> list[str]:
    """The run names of a `RunSpec` or a `SeedGroup`."""
    return [s.name for s in item.specs] if isinstance(item, SeedGroup) else [item.name]
