"""State coverage as METRA counts it and as GISD reports it.

METRA: the number of distinct 1×1 cells (floor(x), floor(y)) visited by the evaluation trajectories.
GISD: the fraction of the cells of a region (Ant: [-30, 30]², 3,600 cells) that were visited.
"""

from __future__ import annotations

import numpy as np


def visited_cells(xy: np.ndarray, cell: float = 1.0) -> set[tuple[int, int]]:
    """Distinct cells visited by points xy (..., 2)."""
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    return set(map(tuple, np.floor(pts / cell).astype(np.int64).tolist()))


def coverage(xy: np.ndarray, cell: float = 1.0) -> int:
    """METRA's state coverage: the number of distinct cells visited."""
    return len(visited_cells(xy, cell))


def region_coverage(xy: np.ndarray, region: tuple[float, float, float, float], cell: float = 1.0) -> float:
    """The fraction of the cells of region (xmin, xmax, ymin, ymax) that were visited."""
    xmin, xmax, ymin, ymax = region
    if not (xmax > xmin and ymax > ymin):
        raise ValueError(f"region must have xmax > xmin and ymax > ymin, got {region}")
    # the cells that overlap the region: [floor(xmin), ceil(xmax)) on the cell grid, so a region that does not
    # line up with the grid is counted the same way at both ends
    x0, y0 = int(np.floor(xmin / cell)), int(np.floor(ymin / cell))
    nx, ny = int(np.ceil(xmax / cell)) - x0, int(np.ceil(ymax / cell)) - y0
    inside = {(i, j) for i, j in visited_cells(xy, cell) if x0 <= i < x0 + nx and y0 <= j < y0 + ny}
    return len(inside) / (nx * ny)


def dead_ends_reached(xy: np.ndarray, dead_ends: np.ndarray) -> int:
    """How many of the boxes (x0, x1, y0, y1) hold at least one of the positions (..., 2)."""
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 1, 2)
    inside = (dead_ends[:, 0] <= p[..., 0]) & (p[..., 0] <= dead_ends[:, 1])
    inside &= (dead_ends[:, 2] <= p[..., 1]) & (p[..., 1] <= dead_ends[:, 3])
    return int(inside.any(axis=0).sum())
