"""A MuJoCo robot's symmetry declared in names: each generator is an isometry of the ground plane together with
the joints (and actuators) it carries onto one another, from which the matrices on qpos, qvel, the actuators
and their activations follow.

    quarter = NamedGenerator(turn(90), joints={"hip_1": "hip_2", "ankle_1": "-ankle_2", ...})
    reps = named_representations(model, CyclicGroup(4), [quarter])   # reps.state, reps.action, reps.physics

A key of `joints` is a hinge or slide joint, its value the joint it moves onto, with a leading "-" where the
image turns (or slides) the opposite way. Joints not named stay where they are. A free joint is never named:
it moves with the plane's isometry T (the 3×3 map that leaves the vertical alone): its position and linear
velocity (world frame) as vectors, T p and T v; its orientation by conjugation, R → T R Tᵀ, which maps the
quaternion (w, u) to (w, det(T) T u); its angular velocity (body frame) as the pseudovector det(T) T ω.
Actuators follow the joint they drive (with the sign of both gears); those on tendons, or any whose image is
another, are named in `actuators` the same way. An actuator's activation state moves with it. Names may also
be given as "#i", the i-th joint or actuator, for models that leave them unnamed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.linalg import block_diag

from gisd.envs.spec import lazy_import
from gisd.groups import PlanarGroup, Representation

mujoco = lazy_import("mujoco")  # loaded with the first model: importing gisd.envs stays light

# MuJoCo's joint and transmission types (mjtJoint, mjtTrn), as the integers its model arrays hold
FREE, BALL, SLIDE, HINGE = 0, 1, 2, 3
TRN_JOINT = 0


def turn(degrees: float) -> np.ndarray:
    """The rotation of the plane by `degrees`, counter-clockwise."""
    a = np.deg2rad(degrees)
    return _clean(np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]))


def mirror(degrees: float) -> np.ndarray:
    """The reflection of the plane in the line through the origin at `degrees` from the x-axis (0: y → -y)."""
    a = np.deg2rad(2 * degrees)
    return _clean(np.array([[np.cos(a), np.sin(a)], [np.sin(a), -np.cos(a)]]))


def _clean(m: np.ndarray) -> np.ndarray:
    """Exact zeros and ones where a cosine or sine of a multiple of 90° is off by rounding."""
    return np.where(np.abs(m) < 1e-12, 0.0, np.where(np.abs(np.abs(m) - 1) < 1e-12, np.sign(m), m))


@dataclass(frozen=True)
class NamedGenerator:
    """One generator: `plane` (2×2 orthogonal), and what joints and actuators move onto ("-name": reversed)."""

    plane: np.ndarray
    joints: Mapping[str, str] = field(default_factory=dict)
    actuators: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        p = np.asarray(self.plane, dtype=np.float64)
        if p.shape != (2, 2) or np.abs(p.T @ p - np.eye(2)).max() > 1e-9:
            raise ValueError(f"NamedGenerator.plane must be an orthogonal 2×2 matrix, got {p.tolist()}")
        object.__setattr__(self, "plane", p)

    @property
    def isometry(self) -> np.ndarray:
        """T: the plane's map extended to 3-D, leaving z alone."""
        t = np.eye(3)
        t[:2, :2] = self.plane
        return t


def signed_name(text: str) -> tuple[str, int]:
    """("name", ±1) from "name" or "-name"."""
    return (text[1:], -1) if text.startswith("-") else (text, 1)


def _find(model, kind: str, name: str) -> int:
    count = model.njnt if kind == "joint" else model.nu
    if name.startswith("#") and name[1:].isdigit() and int(name[1:]) < count:
        return int(name[1:])
    try:
        return (model.joint if kind == "joint" else model.actuator)(name).id
    except KeyError:
        raise ValueError(f"the model has no {kind} named {name!r}") from None


def _pairs(model, kind: str, mapping: Mapping[str, str]) -> dict[int, tuple[int, int]]:
    out = {}
    for key, value in mapping.items():
        target, sign = signed_name(value)
        out[_find(model, kind, key)] = (_find(model, kind, target), sign)
    return out


def _bijective(what: str, images: dict[int, int], size: int, label) -> None:
    seen: dict[int, int] = {}
    for src, dst in images.items():
        if dst in seen:
            raise ValueError(f"{what}: {label(seen[dst])} and {label(src)} both move onto {label(dst)}")
        seen[dst] = src
    missing = sorted(set(range(size)) - set(seen))
    if missing:
        raise ValueError(f"{what}: nothing moves onto {label(missing[0])}")


def joint_matrices(model, gen: NamedGenerator) -> tuple[np.ndarray, np.ndarray, dict[int, tuple[int, int]]]:
    """(on qpos, on qvel, joint id -> (image id, sign)) for one generator; ValueError for a bad map."""
    t = gen.isometry
    det = round(float(np.linalg.det(t)))
    moved = _pairs(model, "joint", gen.joints)
    qpos, qvel = np.zeros((model.nq, model.nq)), np.zeros((model.nv, model.nv))
    images = {}
    for j in range(model.njnt):
        qa, va, kind = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]), int(model.jnt_type[j])
        if kind == FREE:
            if j in moved:
                raise ValueError(f"free joint {_label(model, 'joint', j)} moves with the plane; it is not named")
            qpos[qa : qa + 7, qa : qa + 7] = block_diag(t, [[1.0]], det * t)
            qvel[va : va + 6, va : va + 6] = block_diag(t, det * t)
            images[j] = (j, 1)
            continue
        if kind not in (HINGE, SLIDE):
            raise ValueError(f"joint {_label(model, 'joint', j)}: only free, hinge and slide joints are supported")
        dst, sign = moved.get(j, (j, 1))
        if model.jnt_type[dst] != kind:
            raise ValueError(f"joint {_label(model, 'joint', j)} cannot move onto {_label(model, 'joint', dst)}")
        qpos[model.jnt_qposadr[dst], qa] = sign
        qvel[model.jnt_dofadr[dst], va] = sign
        images[j] = (dst, sign)
    _bijective("joints", {j: d for j, (d, _) in images.items()}, model.njnt, lambda i: _label(model, "joint", i))
    return qpos, qvel, images


def actuator_matrices(model, gen: NamedGenerator, joints: dict[int, tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """(on ctrl, on act) for one generator, given where the joints go."""
    named = _pairs(model, "actuator", gen.actuators)
    by_joint: dict[int, list[int]] = {}
    for a in range(model.nu):
        if model.actuator_trntype[a] == TRN_JOINT:
            by_joint.setdefault(int(model.actuator_trnid[a, 0]), []).append(a)
    images = {}
    for a in range(model.nu):
        if a in named:
            images[a] = named[a]
        elif model.actuator_trntype[a] == TRN_JOINT:
            dst, sign = joints[int(model.actuator_trnid[a, 0])]
            found = by_joint.get(dst, [])
            if len(found) != 1:
                raise ValueError(
                    f"actuator {_label(model, 'actuator', a)}: joint {_label(model, 'joint', dst)} is driven by "
                    f"{len(found)} actuators; name its image in `actuators`"
                )
            b = found[0]
            images[a] = (b, sign * int(np.sign(model.actuator_gear[a, 0] * model.actuator_gear[b, 0])))
        else:
            images[a] = (a, 1)
    _bijective("actuators", {a: b for a, (b, _) in images.items()}, model.nu, lambda i: _label(model, "actuator", i))
    ctrl, act = np.zeros((model.nu, model.nu)), np.zeros((model.na, model.na))
    for a, (b, sign) in images.items():
        ctrl[b, a] = sign
        if model.actuator_actnum[a] != model.actuator_actnum[b]:
            raise ValueError(
                f"actuators {_label(model, 'actuator', a)} and {_label(model, 'actuator', b)} differ in activation"
            )
        for k in range(int(model.actuator_actnum[a])):
            act[model.actuator_actadr[b] + k, model.actuator_actadr[a] + k] = sign
    return ctrl, act


class PartMatrices(NamedTuple):
    """One generator on each part of the simulator state and on the controls."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray

    @property
    def state(self) -> np.ndarray:
        """On qpos ⊕ qvel ⊕ act, the state `get_state()` returns."""
        return block_diag(self.qpos, self.qvel, self.act)

    @property
    def physics(self) -> np.ndarray:
        """On qpos ⊕ qvel."""
        return block_diag(self.qpos, self.qvel)


def part_matrices(model, gen: NamedGenerator) -> PartMatrices:
    qpos, qvel, joints = joint_matrices(model, gen)
    ctrl, act = actuator_matrices(model, gen, joints)
    return PartMatrices(qpos, qvel, ctrl, act)


class NamedRepresentations(NamedTuple):
    state: Representation  # on qpos ⊕ qvel ⊕ act
    action: Representation  # on the controls, in actuator order
    physics: Representation  # on qpos ⊕ qvel (an observation that is the state without activations)


def named_representations(
    model, group: PlanarGroup, generators: Sequence[NamedGenerator], name: str = "robot"
) -> NamedRepresentations:
    """The group's representations read off the model from generators in names (in `group.generators` order)."""
    parts = [part_matrices(model, g) for g in group.per_generator(generators, f"{name} generators")]
    return NamedRepresentations(
        Representation.from_generators(group, [p.state for p in parts], name=f"{name}_state"),
        Representation.from_generators(group, [p.ctrl for p in parts], name=f"{name}_action"),
        Representation.from_generators(group, [p.physics for p in parts], name=f"{name}_physics"),
    )


def _label(model, kind: str, i: int) -> str:
    name = (model.joint if kind == "joint" else model.actuator)(i).name
    return repr(name) if name else f"#{i}"


def generator_from_matrices(model, plane: np.ndarray, qpos: np.ndarray, ctrl: np.ndarray) -> NamedGenerator:
    """The generator in names that has these matrices on qpos and ctrl: what `part_matrices` inverts."""
    by_adr = {int(model.jnt_qposadr[j]): j for j in range(model.njnt) if model.jnt_type[j] in (HINGE, SLIDE)}
    joints = {}
    for adr, j in by_adr.items():
        row = int(np.abs(qpos[:, adr]).argmax())
        sign = int(np.sign(qpos[row, adr]))
        if row != adr or sign < 0:
            joints[_key(model, "joint", j)] = ("-" if sign < 0 else "") + _key(model, "joint", by_adr[row])
    followed = actuator_matrices(
        model, NamedGenerator(plane, joints), joint_matrices(model, NamedGenerator(plane, joints))[2]
    )[0]
    actuators = {}
    for a in range(model.nu):
        if not np.array_equal(followed[:, a], ctrl[:, a]):
            b = int(np.abs(ctrl[:, a]).argmax())
            actuators[_key(model, "actuator", a)] = ("-" if ctrl[b, a] < 0 else "") + _key(model, "actuator", b)
    return NamedGenerator(plane, joints, actuators)


def state_groups(model) -> dict[str, list[int]]:
    """Named parts of qpos ⊕ qvel ⊕ act, one per joint (a free joint's four) and activation, for the checker."""
    nq, nv = model.nq, model.nv
    out: dict[str, list[int]] = {}
    for j in range(model.njnt):
        name, qa, va = _key(model, "joint", j), int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        if model.jnt_type[j] == FREE:
            out[f"{name} position"] = [qa, qa + 1, qa + 2]
            out[f"{name} quaternion"] = [qa + 3, qa + 4, qa + 5, qa + 6]
            out[f"{name} linear velocity"] = [nq + va, nq + va + 1, nq + va + 2]
            out[f"{name} angular velocity"] = [nq + va + 3, nq + va + 4, nq + va + 5]
        else:
            width = 4 if model.jnt_type[j] == BALL else 1
            out[name] = list(range(qa, qa + width))
            out[f"{name} velocity"] = list(range(nq + va, nq + va + (3 if width == 4 else 1)))
    for a in range(model.nu):
        if model.actuator_actnum[a]:
            adr = int(model.actuator_actadr[a])
            out[f"{_key(model, 'actuator', a)} activation"] = list(
                range(nq + nv + adr, nq + nv + adr + int(model.actuator_actnum[a]))
            )
    return out


def _key(model, kind: str, i: int) -> str:
    """A joint's or actuator's name as `NamedGenerator` takes it: its own, or "#i" where it has none."""
    name = (model.joint if kind == "joint" else model.actuator)(int(i)).name
    return name if name else f"#{int(i)}"
