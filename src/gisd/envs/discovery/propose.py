"""Candidates read off the model: isometries of the ground plane that carry the kinematic tree onto itself.

For each turn about the vertical axis by 2πm/k and each mirror in a vertical plane at angle πm/k (k ≤ 8), the
bodies are matched top-down: a body's image is the child of its parent's image with the same subtree shape
(joint types, children) whose frame and centre of mass lie nearest the isometry's image of its own, at the rest
pose. A tree that matches within `NEAR` of the robot's size is a candidate; its joints map onto the matched
body's joints whose axis the isometry carries onto ± theirs (a hinge's axis as a pseudovector, det(T) T a; a
slide's as a vector), its actuators onto the actuators of the image joints (tendon ones by their length at the
mirrored configuration). Everything that does not match exactly (positions, masses, inertias, geom sizes,
joint ranges, gears, control ranges) is listed as a mismatch: a nearly symmetric robot is a candidate whose
simulation then shows how far it is from a symmetry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from gisd.envs.named_symmetry import (
    FREE,
    HINGE,
    TRN_JOINT,
    NamedGenerator,
    PartMatrices,
    joint_matrices,
    mirror,
    part_matrices,
    turn,
)
from gisd.envs.spec import lazy_import

mujoco = lazy_import("mujoco")

MAX_ORDER = 8  # turns by 2π/k and mirrors at π/k for k up to this
EXACT = 1e-6  # a relative difference below this is a match
NEAR = 0.1  # a body's image may lie this fraction of the robot's size from its partner and still be a candidate
PYRAMIDAL = 0  # mjtCone: the default friction cone, a pyramid (only D4 of the floor's axes keeps it)
LOOSE = 0.5  # how far the nearest candidates may be, sought when nothing beyond the identity holds
PLANE, SPHERE, CAPSULE, CYLINDER = 0, 2, 3, 5  # mjtGeom; a horizontal plane is an infinite floor, left out


def isometries() -> list[tuple[str, np.ndarray]]:
    """(label, 2×2 matrix) for every turn by 2πm/k and every mirror in the line at πm/k, k ≤ MAX_ORDER."""
    turns = sorted({Fraction(m, k) for k in range(2, MAX_ORDER + 1) for m in range(1, k)})
    mirrors = sorted({Fraction(m, k) for k in range(1, MAX_ORDER + 1) for m in range(k)})
    out = [(f"turn {_degrees(360 * f)}", turn(float(360 * f))) for f in turns]
    return out + [(f"mirror {_degrees(180 * f)}", mirror(float(180 * f))) for f in mirrors]


def _degrees(x: Fraction) -> str:
    return f"{float(x):g}°"


@dataclass
class Candidate:
    """A plane isometry with the map of joints and actuators it induces, and what the model fails to match."""

    label: str
    generator: NamedGenerator
    parts: PartMatrices
    mismatches: list[str] = field(default_factory=list)
    misfit: float = 0.0  # the largest distance of a body's image from its partner, over the robot's size
    also: list[str] = field(default_factory=list)  # other isometries as close, with the same action on the state

    @property
    def trivial(self) -> bool:
        """Whether it acts on the state and actions as the identity (a mirror in a planar robot's own plane)."""
        eye = all(np.array_equal(m, np.eye(len(m))) for m in self.parts)
        return bool(eye)


def propose(model, near: float = NEAR) -> tuple[list[Candidate], int]:
    """The candidates (one per distinct action on the state), and how many isometries were tried.

    :param near: how far, as a fraction of the robot's size, a body's image may lie from its partner.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geometry = _Geometry(model, data, near)
    found: list[Candidate] = []
    tried = isometries()
    for label, plane in tried:
        c = geometry.candidate(label, plane)
        if c is None:
            continue
        i = next((i for i, f in enumerate(found) if all(np.array_equal(a, b) for a, b in zip(f.parts, c.parts))), None)
        if i is None:
            found.append(c)
        elif abs(c.misfit - found[i].misfit) <= EXACT:  # another isometry that fits as well (a planar robot's)
            found[i].also.append(label)
        elif c.misfit < found[i].misfit:  # the isometry that fits best names the candidate
            found[i] = c
    return found, len(tried)


class _Geometry:
    """The rest pose's frames, axes and shapes, and the matching of one isometry against them."""

    def __init__(self, model, data, near: float):
        self.m, self.d, self.near = model, data, near
        self.children = [[c for c in range(1, model.nbody) if model.body_parentid[c] == b] for b in range(model.nbody)]
        points = np.concatenate([data.xpos[1:], data.xipos[1:], data.geom_xpos[model.geom_bodyid > 0]])
        root = data.xpos[1] if model.nbody > 1 else np.zeros(3)
        self.size = max(float(np.abs(points - root).max()), 1e-3)
        self.shape = [None] * model.nbody
        for b in reversed(range(model.nbody)):
            joints = tuple(sorted(int(t) for t in model.jnt_type[model.jnt_bodyid == b]))
            self.shape[b] = (joints, tuple(sorted(self.shape[c] for c in self.children[b])))

    def candidate(self, label: str, plane: np.ndarray) -> Candidate | None:
        t = np.eye(3)
        t[:2, :2] = plane
        issues: list[str] = []
        bodies, misfit = self._bodies(t, issues)
        if bodies is None:
            return None
        joints = self._joints(t, bodies, issues)
        if joints is None:
            return None
        for b, c in bodies.items():
            self._compare_bodies(t, b, c, issues)
        if self.m.opt.cone == PYRAMIDAL and not np.all(np.isin(plane, (-1.0, 0.0, 1.0))):
            issues.append("pyramidal friction cones: their edges lie along the floor's axes, which this isometry turns")
        try:
            joint_gen = NamedGenerator(plane, joints=joints)
            actuators = self._actuators(joint_gen, issues)
            gen = NamedGenerator(plane, joints=joints, actuators=actuators)
            parts = part_matrices(self.m, gen)
        except ValueError as exc:  # the tree matched but its joints or actuators do not pair off
            issues.append(str(exc))
            return None
        return Candidate(label, gen, parts, issues, misfit)

    def _bodies(self, t: np.ndarray, issues: list[str]) -> tuple[dict[int, int] | None, float]:
        m, d = self.m, self.d
        image, used, misfit = {0: 0}, {0}, 0.0
        for b in range(1, m.nbody):
            options = [c for c in self.children[image[m.body_parentid[b]]] if c not in used]
            options = [c for c in options if self.shape[c] == self.shape[b]]
            if not options:
                return None, 0.0
            frame = [np.linalg.norm(t @ d.xpos[b] - d.xpos[c]) for c in options]
            com = [np.linalg.norm(t @ d.xipos[b] - d.xipos[c]) for c in options]
            k = int(np.argmin(np.add(frame, com)))
            c = options[k]
            if frame[k] > self.near * self.size:
                return None, 0.0
            misfit = max(misfit, frame[k] / self.size)
            if frame[k] > EXACT * self.size:
                issues.append(f"body {_name(m, 'body', b)}'s frame maps {frame[k]:.3g} from {_name(m, 'body', c)}'s")
            image[b] = c
            used.add(c)
        return image, misfit

    def _joints(self, t: np.ndarray, bodies: dict[int, int], issues: list[str]) -> dict[str, str] | None:
        m, d = self.m, self.d
        det = round(float(np.linalg.det(t)))
        out = {}
        for b, c in bodies.items():
            targets = [int(k) for k in np.flatnonzero(m.jnt_bodyid == c)]
            for j in np.flatnonzero(m.jnt_bodyid == b):
                kind = int(m.jnt_type[j])
                if kind == FREE:
                    if b != c:
                        return None  # two free bodies trade places: not a map of one robot onto itself
                    targets.remove(int(j))
                    continue
                axis = (det * t if kind == HINGE else t) @ d.xaxis[j]
                options = [k for k in targets if int(m.jnt_type[k]) == kind]
                if not options:
                    return None
                align = [float(axis @ d.xaxis[k]) for k in options]
                i = int(np.argmax(np.abs(align)))
                k, dot = options[i], align[i]
                if abs(dot) < 1 - self.near:
                    return None
                targets.remove(k)
                sign = 1 if dot > 0 else -1
                self._compare_joints(t, int(j), k, sign, abs(dot), issues)
                if k != j or sign < 0:
                    out[_name(m, "joint", int(j))] = ("-" if sign < 0 else "") + _name(m, "joint", k)
        return out

    def _compare_joints(self, t, j: int, k: int, sign: int, dot: float, issues: list[str]) -> None:
        m, d = self.m, self.d
        who = f"joint {_name(m, 'joint', j)} → {'-' if sign < 0 else ''}{_name(m, 'joint', k)}"
        if 1 - dot > EXACT:
            issues.append(f"{who}: axes {1 - dot:.3g} from parallel")
        if np.linalg.norm(t @ d.xanchor[j] - d.xanchor[k]) > EXACT * self.size:
            issues.append(f"{who}: anchors apart")
        lo, hi = sorted(sign * m.jnt_range[j])
        if m.jnt_limited[j] != m.jnt_limited[k] or (m.jnt_limited[j] and not _close([lo, hi], m.jnt_range[k])):
            issues.append(f"{who}: range {m.jnt_range[j].tolist()} ≠ {m.jnt_range[k].tolist()} up to sign")
        qj, qk = int(m.jnt_qposadr[j]), int(m.jnt_qposadr[k])
        if not _close(sign * m.qpos0[qj], m.qpos0[qk]) or not _close(sign * m.qpos_spring[qj], m.qpos_spring[qk]):
            issues.append(f"{who}: rest positions differ")
        for attr in ("jnt_stiffness", "dof_damping", "dof_armature", "dof_frictionloss"):
            row = m.jnt_dofadr if attr.startswith("dof") else np.arange(m.njnt)
            if not _close(getattr(m, attr)[row[j]], getattr(m, attr)[row[k]]):
                issues.append(f"{who}: {attr.split('_', 1)[1]} differs")

    def _actuators(self, joint_gen: NamedGenerator, issues: list[str]) -> dict[str, str]:
        """Named images for actuators on tendons (by length); joint ones follow their joints, gears compared."""
        m, d = self.m, self.d
        joints = joint_matrices(m, joint_gen)[2]
        q = m.qpos0 + np.random.default_rng(0).uniform(-0.3, 0.3, m.nq)
        lengths = []
        for config in (q, joint_matrices(m, joint_gen)[0] @ q):
            d.qpos[:] = config
            mujoco.mj_forward(m, d)
            lengths.append(d.actuator_length.copy())
        d.qpos[:] = m.qpos0
        mujoco.mj_forward(m, d)
        out, used = {}, set()
        for a in range(m.nu):
            if m.actuator_trntype[a] == TRN_JOINT:
                dst, sign = joints[int(m.actuator_trnid[a, 0])]
                found = [b for b in range(m.nu) if m.actuator_trntype[b] == TRN_JOINT and m.actuator_trnid[b, 0] == dst]
                if len(found) != 1:
                    continue  # part_matrices names the problem
                b = found[0]
                sign *= int(np.sign(m.actuator_gear[a, 0] * m.actuator_gear[b, 0]))
            else:
                options = [b for b in range(m.nu) if m.actuator_trntype[b] == m.actuator_trntype[a] and b not in used]
                b = min(options, key=lambda b: abs(abs(lengths[1][b]) - abs(lengths[0][a])))
                sign = 1 if lengths[1][b] * lengths[0][a] >= 0 else -1
                out[_name(m, "actuator", a)] = ("-" if sign < 0 else "") + _name(m, "actuator", b)
                if not _close(abs(lengths[1][b]), abs(lengths[0][a])):
                    issues.append(f"actuator {_name(m, 'actuator', a)}: length ≠ ± {_name(m, 'actuator', b)}'s")
            used.add(b)
            self._compare_actuators(a, b, sign, issues)
        return out

    def _compare_actuators(self, a: int, b: int, sign: int, issues: list[str]) -> None:
        m = self.m
        who = f"actuator {_label(m, 'actuator', a)} → {'-' if sign < 0 else ''}{_label(m, 'actuator', b)}"
        if not _close(abs(m.actuator_gear[a]), abs(m.actuator_gear[b])):
            issues.append(f"{who}: gear {m.actuator_gear[a, 0]:g} ≠ ±{m.actuator_gear[b, 0]:g}")
        for attr in ("actuator_ctrlrange", "actuator_forcerange"):
            if not _close(sorted(sign * getattr(m, attr)[a]), getattr(m, attr)[b]):
                issues.append(
                    f"{who}: {attr.split('_')[1]} {getattr(m, attr)[a].tolist()} ≠ {getattr(m, attr)[b].tolist()} up to sign"
                )
        for attr in (
            "actuator_gainprm",
            "actuator_biasprm",
            "actuator_dynprm",
            "actuator_dyntype",
            "actuator_gaintype",
        ):
            if not _close(getattr(m, attr)[a], getattr(m, attr)[b]):
                issues.append(f"{who}: {attr.split('_')[1]} differs")

    def _compare_bodies(self, t: np.ndarray, b: int, c: int, issues: list[str]) -> None:
        m, d = self.m, self.d
        who = f"body {_name(m, 'body', b)} → {_name(m, 'body', c)}"
        if not _close(m.body_mass[b], m.body_mass[c]):
            issues.append(f"{who}: mass {m.body_mass[b]:.6g} ≠ {m.body_mass[c]:.6g}")
        inertia = [d.ximat[x].reshape(3, 3) @ np.diag(m.body_inertia[x]) @ d.ximat[x].reshape(3, 3).T for x in (b, c)]
        if not _close(t @ inertia[0] @ t.T, inertia[1]):
            issues.append(f"{who}: inertia differs")
        if np.linalg.norm(t @ d.xipos[b] - d.xipos[c]) > EXACT * self.size:
            issues.append(f"{who}: centre of mass {np.linalg.norm(t @ d.xipos[b] - d.xipos[c]):.3g} off")
        mine, theirs = (
            [
                g
                for g in np.flatnonzero(m.geom_bodyid == x)
                if not (m.geom_type[g] == PLANE and abs(d.geom_xmat[g, 8]) == 1)
            ]
            for x in (b, c)
        )
        if len(mine) != len(theirs):
            issues.append(f"{who}: {len(mine)} geoms ≠ {len(theirs)}")
            return
        for g in mine:
            same = [h for h in theirs if m.geom_type[h] == m.geom_type[g]] or theirs
            h = min(same, key=lambda h: np.linalg.norm(t @ d.geom_xpos[g] - d.geom_xpos[h]))
            theirs.remove(h)
            visual = " (visual only)" if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 else ""
            if m.geom_type[g] != m.geom_type[h] or not _close(_shape(m, d, g, t), _shape(m, d, h, np.eye(3))):
                issues.append(
                    f"{who}: geom {_name(m, 'geom', g)}{visual} ≠ {_name(m, 'geom', h)} in place, type or size"
                )
            elif not _close(m.geom_friction[g], m.geom_friction[h]):
                issues.append(f"{who}: geom {_name(m, 'geom', g)}'s friction differs")


def _shape(m, d, g: int, t: np.ndarray) -> np.ndarray:
    """A geom's place and extent in the world, mapped by t: its centre and the tensor R diag(a²) Rᵀ of its
    half-extents a along its own axes (a capsule's or cylinder's radius twice and its half-length)."""
    r = t @ d.geom_xmat[g].reshape(3, 3)
    s = np.asarray(m.geom_size[g], dtype=np.float64)
    if m.geom_type[g] == SPHERE:
        s = s[[0, 0, 0]]
    elif m.geom_type[g] in (CAPSULE, CYLINDER):
        s = s[[0, 0, 1]]
    return np.concatenate([t @ d.geom_xpos[g], (r @ np.diag(s**2) @ r.T).ravel()])


def _close(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return bool(np.all(np.abs(a - b) <= EXACT * (1 + np.maximum(np.abs(a), np.abs(b)))))


def _name(m, kind: str, i: int) -> str:
    name = getattr(m, kind)(int(i)).name
    return name if name else f"#{int(i)}"


def _label(m, kind: str, i: int) -> str:
    """A name for messages: an unnamed actuator by its index and the joint it drives."""
    if kind == "actuator" and not m.actuator(int(i)).name and m.actuator_trntype[i] == TRN_JOINT:
        return f"#{int(i)} (on {_name(m, 'joint', m.actuator_trnid[i, 0])})"
    return _name(m, kind, i)
