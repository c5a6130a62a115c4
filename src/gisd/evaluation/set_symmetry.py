"""Set-level symmetry of a skill repertoire: is the set of skills closed under the group, whatever their indices?

The orbit error (`gisd.evaluation.orbit`) asks whether skill g·z does what g does to skill z. That is a
property of how skills are indexed: METRA's z carries no representation, so its orbit error is of order
one even when its repertoire, as a set of behaviours, is symmetric. This module asks the question of the
set. With A the evaluation trajectories (x, y) of the skills and g acting on positions by the
environment's `xy_rep`, for every g ≠ e:

- cells: 1 − |C ∩ g·C| / |C ∪ g·C|, the Jaccard distance between the set C of visited 1×1 cells (the
  cells coverage counts) and its image. A cell is moved by its centre, so a quarter turn about the origin,
  a grid vertex, maps cells onto cells exactly; under any signed-permutation action (C4, D4 and their
  subgroups) the measure is exactly 0 for a set closed under G.
- trajectories: the symmetric nearest-neighbour (chamfer) distance between A and g·A, with d(τ, τ′) the
  mean over steps of ‖τ_t − τ′_t‖, divided by the mean extent of the trajectories (the largest distance
  each reaches from its start), so that 0 is a set closed under G and ~1 a set that g moves away from
  itself by its own size.

Both are 0 for an exactly symmetric set and large for a one-sided one; neither depends on which skill
is which. With finitely many skills drawn at random, a symmetric repertoire still shows the sampling
gap between its draw and the draw's image.

    m = skill_set_asymmetry(xy, symmetry)   # {"set_asymmetry_cells": …, "set_asymmetry_trajectories": …, …}
"""

from __future__ import annotations

import numpy as np

from gisd.groups import GroupElement, Representation

NOT_DECLARED = {"set_asymmetry_cells": None, "set_asymmetry_trajectories": None}
"""What `skill_set_asymmetry` returns for an environment that declares no action on (x, y)."""


def visited_cell_centres(xy: np.ndarray, cell: float = 1.0) -> np.ndarray:
    """The centres (k, 2) of the distinct cells (floor(x), floor(y)) visited by points xy (..., 2)."""
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    cells = np.unique(np.floor(pts / cell).astype(np.int64), axis=0)
    return (cells + 0.5) * cell


def _cells_of(centres: np.ndarray, cell: float) -> set[tuple[int, int]]:
    return set(map(tuple, np.floor(centres / cell).astype(np.int64).tolist()))


def cell_set_asymmetry(xy: np.ndarray, xy_rep: Representation, g: GroupElement, cell: float = 1.0) -> float:
    """1 − |C ∩ g·C| / |C ∪ g·C| for the visited cells C of xy (skills, T+1, 2)."""
    centres = visited_cell_centres(xy, cell)
    if not len(centres):
        return 0.0
    cells, moved = _cells_of(centres, cell), _cells_of(xy_rep.apply(g, centres), cell)
    return 1.0 - len(cells & moved) / len(cells | moved)


def trajectory_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """d(a_i, b_j) = mean over steps of ‖a_i,t − b_j,t‖, for trajectories a (n, T+1, 2) and b (m, T+1, 2): (n, m)."""
    # one row at a time: memory of one skill set, not of all n·m pairs of trajectories
    return np.stack([np.linalg.norm(a_i - b, axis=-1).mean(axis=-1) for a_i in a])


def trajectory_set_asymmetry(xy: np.ndarray, xy_rep: Representation, g: GroupElement) -> float:
    """Chamfer distance between the trajectories xy (skills, T+1, 2) and their image under g, over their mean extent."""
    xy = np.asarray(xy, dtype=np.float64)
    d = trajectory_distances(xy, xy_rep.apply(g, xy))
    chamfer = 0.5 * (d.min(axis=1).mean() + d.min(axis=0).mean())
    extent = np.linalg.norm(xy - xy[:, :1], axis=-1).max(axis=1).mean()
    # trajectories that never leave their start are their own image up to the start noise: no scale to judge by
    return float(chamfer / extent) if extent > 1e-12 else 0.0


def set_asymmetry(xy: np.ndarray, xy_rep: Representation, cell: float = 1.0) -> dict:
    """Both measures for every g ≠ e of xy_rep's group, and their means over g ≠ e.

    :param xy: the evaluation trajectories (skills, T+1, 2).
    :param xy_rep: how g acts on (x, y).
    :returns: {"set_asymmetry_cells", "set_asymmetry_trajectories": means over g ≠ e,
        "set_asymmetry_by_element": {repr(g): {"cells", "trajectories"}}, "set_skills": the number of trajectories}.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 3 or xy.shape[-1] != 2:
        raise ValueError(f"xy must be trajectories (skills, T+1, 2), got shape {xy.shape}")
    by_element = {
        repr(g): {
            "cells": cell_set_asymmetry(xy, xy_rep, g, cell),
            "trajectories": trajectory_set_asymmetry(xy, xy_rep, g),
        }
        for g in xy_rep.group.elements[1:]
    }  # elements[0] is the identity
    if not by_element:
        return {
            "set_asymmetry_cells": 0.0,
            "set_asymmetry_trajectories": 0.0,
            "set_asymmetry_by_element": {},
            "set_skills": len(xy),
        }
    return {
        "set_asymmetry_cells": float(np.mean([v["cells"] for v in by_element.values()])),
        "set_asymmetry_trajectories": float(np.mean([v["trajectories"] for v in by_element.values()])),
        "set_asymmetry_by_element": by_element,
        "set_skills": len(xy),
    }


def skill_set_asymmetry(xy: np.ndarray, symmetry, cell: float = 1.0) -> dict:
    """`set_asymmetry` under an environment's declared `Symmetry`; `NOT_DECLARED` when it declares no xy_rep."""
    if symmetry is None or symmetry.xy_rep is None:
        return dict(NOT_DECLARED)
    return set_asymmetry(xy, symmetry.xy_rep, cell)
