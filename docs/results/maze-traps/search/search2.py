"""What search5.py scores a tree by: its straight lines (48 directions, 12 simulated and turned) and its monotone routes."""
import json, random, sys, time
import numpy as np
import gisd.envs.maze as M
from gisd.envs.arena import point_mass_move
from gisd.evaluation.coverage import coverage


T_STEPS = 200
Z = np.stack([np.cos(np.linspace(0, 2 * np.pi, 48, endpoint=False) + 0.01), np.sin(np.linspace(0, 2 * np.pi, 48, endpoint=False) + 0.01)], 1)


def install(tree):
    L = M.MazeLayout.from_tree(tree)
    M.TREE = tree
    M.CHILDREN = L.children
    M.WALLS = L.walls
    M.LEAVES = L.leaves


def straight(walls):
    """48 straight lines from the origin: 12 simulated (one C4 orbit representative each), the rest by rotation."""
    z = Z[:12]
    xy = np.zeros((12, 2)); out = [xy]
    for _ in range(T_STEPS):
        new = point_mass_move(xy, z, walls)
        if np.array_equal(new, xy):
            break
        xy = new; out.append(xy)
    out += [out[-1]] * (T_STEPS + 1 - len(out))
    tr = np.stack(out, 1)
    rot = np.array([[0.0, 1.0], [-1.0, 0.0]])  # row vectors: (x, y) @ rot = (-y, x)
    return coverage(np.concatenate([tr @ np.linalg.matrix_power(rot, g) for g in range(4)]))


def monotone_stats():
    H = int(M.HALF_WIDTH)
    free = np.zeros((2 * H, 2 * H), dtype=bool)
    for x0, x1, y0, y1 in M.free_boxes(M.CHILDREN):
        free[x0 + H : x1 + H, y0 + H : y1 + H] = True
    # (+,+) only: C4 makes the others its rotations
    reach = np.zeros_like(free); reach[H, H] = True
    for i in range(H, 2 * H):
        for j in range(H, 2 * H):
            if free[i, j] and not reach[i, j]:
                reach[i, j] = reach[i - 1, j] or reach[i, j - 1]
    cen = np.argwhere(free) - H + 0.5
    far_ok = 0
    for z in Z[(Z[:, 0] > 0) & (Z[:, 1] > 0)]:
        c = np.argwhere(free)[np.argmax(cen @ z)]
        far_ok += reach[tuple(c)]
    return int(reach.sum()), int(far_ok), int(((Z[:, 0] > 0) & (Z[:, 1] > 0)).sum())
