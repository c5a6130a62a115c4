"""The declaration `gisd find-symmetry --write` leaves: an importable module whose environment class carries the
found symmetry, declared by joint and actuator names (`NamedGenerator`) and the observation's map.

The module subclasses the environment's own class (mixing in `MujocoStateAccess` where that class has no
`get_state`/`set_state`) and sets `symmetry` after the class's own set-up, so that
`gisd check-symmetry --env module:Class` and `gisd train --algo gisd --env module:Class` use it.
"""

from __future__ import annotations

import pprint
import re
from collections.abc import Sequence

import numpy as np

from gisd.envs.named_symmetry import NamedGenerator, named_representations, state_groups
from gisd.envs.symmetry import Symmetry
from gisd.groups import CyclicGroup, DihedralGroup, PlanarGroup, Representation

ObservationEntry = dict | Sequence[Sequence[float]]
"""A generator's map of the observation: {"perm": [...], "signs": [...]} (ρ e_j = signs[j] e_perm[j]) or a matrix."""


def parse_group(name: str) -> PlanarGroup:
    """CyclicGroup(N) or DihedralGroup(N) from "C<N>" or "D<N>"."""
    match = re.fullmatch(r"([CD])(\d+)", name)
    if not match:
        raise ValueError(f"a group is named C<N> or D<N>, got {name!r}")
    return (CyclicGroup if match.group(1) == "C" else DihedralGroup)(int(match.group(2)))


def observation_matrix(entry: ObservationEntry) -> np.ndarray:
    if isinstance(entry, dict):
        perm, signs = entry["perm"], entry["signs"]
        m = np.zeros((len(perm), len(perm)))
        m[perm, np.arange(len(perm))] = signs
        return m
    return np.asarray(entry, dtype=np.float64)


def observation_entry(matrix: np.ndarray) -> ObservationEntry:
    """The compact form of a map: a signed permutation as index lists, anything else as its rows."""
    nonzero = np.abs(matrix) > 1e-12
    if np.all(nonzero.sum(axis=0) == 1) and np.allclose(np.abs(matrix[nonzero]), 1):
        perm = np.abs(matrix).argmax(axis=0)
        return {"perm": perm.tolist(), "signs": [int(v) for v in matrix[perm, np.arange(len(perm))]]}
    return np.round(matrix, 15).tolist()


def declare(
    env,
    group: str,
    generators: Sequence[NamedGenerator],
    observation: Sequence[ObservationEntry],
    skill_irreps: str | None = None,
) -> Symmetry:
    """The `Symmetry` a written module declares: generators in names (in `group.generators` order) on the state
    and the actions, `observation` on the observations, the plane's maps on positions."""
    g = parse_group(group)
    model = env.unwrapped.model
    reps = named_representations(model, g, generators, name="robot")
    obs = Representation.from_generators(g, [observation_matrix(o) for o in observation], name="robot_obs")
    xy = Representation.from_generators(g, [gen.plane for gen in generators], name="xy")
    return Symmetry(
        g,
        action_rep=reps.action,
        state_rep=reps.state,
        obs_rep=obs,
        skill_irreps=skill_irreps or default_irreps(g),
        xy_rep=xy,
        state_groups=state_groups(model),
    )


def default_irreps(group: PlanarGroup) -> str:
    """GISD's skills: the 2-D rot1 irrep where the group has one, else each of its 1-D irreps once."""
    names = [r.name for r in group.irreps()]
    return "rot1" if "rot1" in names else ",".join(names)


def module_text(
    *,
    title: str,
    base: type,
    mixin: bool,
    class_name: str,
    horizon: int,
    group: str,
    generators: Sequence[tuple[str, NamedGenerator]],
    observation: Sequence[np.ndarray],
) -> str:
    """The source of the declaration module."""
    gens = ",\n".join(
        f"    # {label}\n    NamedGenerator(\n        np.array({np.round(g.plane, 15).tolist()}),\n"
        f"        joints={_literal(dict(g.joints), 8)},\n        actuators={_literal(dict(g.actuators), 8)},\n    )"
        for label, g in generators
    )
    obs = ",\n".join("    " + _literal(observation_entry(m), 4) for m in observation)
    bases = ("MujocoStateAccess, " if mixin else "") + base.__name__
    access = "from gisd.envs.discovery.access import MujocoStateAccess\n" if mixin else ""
    return f'''"""{title}

Written by `gisd find-symmetry`. Check it with `gisd check-symmetry --env <this module>:{class_name}`.
"""

import numpy as np

{access}from gisd.envs.discovery.declaration import declare
from gisd.envs.named_symmetry import NamedGenerator
from {base.__module__} import {base.__name__}

GROUP = {group!r}
GENERATORS = [
{gens},
]
OBSERVATION = [
{obs},
]


class {class_name}({bases}):
    max_episode_steps = {horizon}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.symmetry = declare(self, GROUP, GENERATORS, OBSERVATION)
'''


def _literal(value, indent: int) -> str:
    """Python source for `value`, continued at `indent`: a joint map one entry a line, lists wrapped."""
    if isinstance(value, dict) and all(isinstance(v, str) for v in value.values()):
        if not value:
            return "{}"
        pad = " " * (indent + 4)
        return "{\n" + "".join(f"{pad}{k!r}: {v!r},\n" for k, v in value.items()) + " " * indent + "}"
    text = pprint.pformat(value, width=112 - indent, compact=True, sort_dicts=False)
    return text.replace("\n", "\n" + " " * indent)
