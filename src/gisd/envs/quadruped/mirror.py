"""The Quadruped's symmetry s: the sagittal mirror y → -y followed by relabelling left ↔ right legs.

It is derived from the model (`sagittal_generator`, in joint and actuator names) rather than written down, and
checked there:

* free joint: (x, y, z) → (x, -y, z); the quaternion (w, x, y, z) → (w, -x, y, -z) (conjugation by
  the mirror, whose rotation axis is a pseudo-vector: n → -M n); linear velocity (world frame)
  (vx, vy, vz) → (vx, -vy, vz); angular velocity (body frame) (wx, wy, wz) → (-wx, wy, -wz);
* a hinge joint maps to its partner (left ↔ right) with the sign that carries the mirrored joint axis
  -M a onto the partner's axis: -1 for the yaw joints, +1 for pitch, knee and ankle;
* an actuator maps to its partner with the sign its length takes under the mirrored configuration:
  -1 for the yaw actuators, +1 for the lift and extend tendons; the actuators' first-order filter
  state (`act`) moves with them.

On images s is a left-right flip of the width axis (`flip_pixels`), on positions and goals (x, y) → (x, -y).
"""

from __future__ import annotations

import re

import numpy as np

from gisd.envs.named_symmetry import FREE, HINGE, NamedGenerator, mirror, part_matrices
from gisd.envs.spec import lazy_import
from gisd.groups import DihedralGroup, GroupElement, Representation, signed_permutation_representation

mujoco = lazy_import("mujoco")  # loaded with the first model: importing gisd.envs stays light

C2 = DihedralGroup(1)
SKILL_IRREPS = "trivial,flip,trivial,flip"  # the paper's 4-D skills: two (invariant, sign-flip) pairs
MIRROR_XY = np.diag([1.0, -1.0, 1.0])  # M: the world mirror y → -y


def _partner(name: str) -> str:
    """The name of the mirror-image part: left ↔ right."""
    return re.sub("left|right", lambda m: "right" if m.group() == "left" else "left", name)


def sagittal_generator(model: mujoco.MjModel) -> NamedGenerator:
    """s in names, read off the model: every left/right joint and actuator onto its partner, with its sign.

    Raises ValueError when the model is not mirror-symmetric (a joint's partner does not sit at the mirrored
    anchor about the mirrored axis, an actuator's length is not ± its partner's, or a negated actuator has an
    asymmetric control range).
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    joints = {}
    for j in range(model.njnt):
        if model.jnt_type[j] == FREE:  # moves with the plane
            continue
        if model.jnt_type[j] != HINGE:
            raise ValueError(f"joint {model.joint(j).name!r}: only free and hinge joints are supported")
        k = model.joint(_partner(model.joint(j).name)).id
        # A rotation axis is a pseudo-vector: the mirror maps a rotation about a to one about -M a.
        sign = float(np.dot(-MIRROR_XY @ data.xaxis[j], data.xaxis[k]))
        if abs(abs(sign) - 1) > 1e-9 or not np.allclose(MIRROR_XY @ data.xanchor[j], data.xanchor[k], atol=1e-9):
            raise ValueError(f"joint {model.joint(j).name!r} has no mirror image in {model.joint(k).name!r}")
        joints[model.joint(j).name] = ("-" if sign < 0 else "") + model.joint(k).name

    # An actuator's length at the mirrored configuration is ± its partner's length: that sign is its own.
    q = model.qpos0 + np.random.default_rng(0).uniform(-0.3, 0.3, model.nq)
    lengths = []
    for config in (q, part_matrices(model, NamedGenerator(mirror(0), joints=joints)).qpos @ q):
        data.qpos[:] = config
        mujoco.mj_forward(model, data)
        lengths.append(data.actuator_length.copy())
    actuators = {}
    for a in range(model.nu):
        b = model.actuator(_partner(model.actuator(a).name)).id
        sign = lengths[1][b] / lengths[0][a]
        lo, hi = model.actuator_ctrlrange[a]
        if abs(abs(sign) - 1) > 1e-9 or (sign < 0 and abs(lo + hi) > 1e-12):
            raise ValueError(f"actuator {model.actuator(a).name!r} has no mirror image in {model.actuator(b).name!r}")
        actuators[model.actuator(a).name] = ("-" if sign < 0 else "") + model.actuator(b).name
    return NamedGenerator(mirror(0), joints=joints, actuators=actuators)


def sagittal_mirror(model: mujoco.MjModel) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(perm, signs) of the mirror s on qpos, qvel and the actuators (ctrl and act), from `sagittal_generator`.

    ``new[perm[j]] = signs[j] * old[j]``.
    """
    parts = part_matrices(model, sagittal_generator(model))
    return {name: _signed(getattr(parts, name)) for name in ("qpos", "qvel", "ctrl", "act")}


def _signed(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(perm, signs) of a signed-permutation matrix: column j holds signs[j] in row perm[j]."""
    perm = np.abs(matrix).argmax(axis=0)
    return perm, matrix[perm, np.arange(matrix.shape[1])]


def _concat(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[list[int], list[float]]:
    perms, signs, offset = [], [], 0
    for perm, sign in parts:
        perms.extend((np.asarray(perm) + offset).tolist())
        signs.extend(np.asarray(sign).tolist())
        offset += len(perm)
    return perms, signs


def flip_pixels(g: GroupElement, obs: np.ndarray) -> np.ndarray:
    """s on images (..., H, W): a left-right flip of the width axis; e leaves them unchanged."""
    return np.ascontiguousarray(obs[..., ::-1]) if g.flip else obs


def xy_representation() -> Representation:
    """The mirror on the plane, (x, y) → (x, -y): how the torso's position and the goal move."""
    return signed_permutation_representation(C2, [([0, 1], [1, -1])], name="xy")


def quadruped_state_groups(model: mujoco.MjModel) -> dict[str, list[int]]:
    """Named parts of the state qpos ⊕ qvel ⊕ act, for the symmetry checker's reports."""
    nq, nv = model.nq, model.nv
    yaw = [model.jnt_qposadr[j] for j in range(model.njnt) if model.joint(j).name.startswith("yaw")]
    legs = [i for i in range(7, nq) if i not in yaw]
    return {
        "torso xy": [0, 1],
        "torso z": [2],
        "quaternion": [3, 4, 5, 6],
        "yaw joints": yaw,
        "pitch, knee, ankle joints": legs,
        "linear velocity": [nq, nq + 1, nq + 2],
        "angular velocity": [nq + 3, nq + 4, nq + 5],
        "joint velocities": list(range(nq + 6, nq + nv)),
        "actuator state": list(range(nq + nv, nq + nv + model.na)),
    }
