"""Where monotone routes reach in the maze, and what 48 skills that each take one to the point farthest along z cover.

A monotone route moves in two fixed axis directions only (+x and +y, say), as a straight-line skill does when it
slides along walls. Prints, for the committed maze (`gisd.envs.maze`):
  * the free cells reachable from the start by monotone routes, per pair of directions and in all;
  * for how many of 48 directions z the free cell farthest along z is monotone-reachable;
  * a proxy of the coverage of skills that maximise z . (x, y) at the end of the episode along monotone routes:
    the cells of one monotone route, for each of 48 directions z, to the monotone-reachable cell farthest along z,
    and how many distinct end cells those routes have.

    python docs/results/maze-learnability/monotone.py [TREE_FILE]

TREE_FILE: another quadrant tree drawn as `gisd.envs.maze.TREE` is (its first lines up to a line of JSON, as
`../maze-variants/foldback/tree.txt` is stored), in place of the maze's own.
"""

import sys

import numpy as np

import gisd.envs.maze as maze
from gisd.envs.arena import free_cells

walls = maze.WALLS
if len(sys.argv) > 1:  # the drawing, without the JSON line of references stored after it
    walls = maze.MazeLayout.from_tree(open(sys.argv[1]).read().split("{")[0]).walls
H = int(maze.HALF_WIDTH)
FREE = np.zeros((2 * H, 2 * H), dtype=bool)  # cell (i, j) is [i - H, i - H + 1] x [j - H, j - H + 1]
FREE[tuple((free_cells(walls, maze.HALF_WIDTH) + H).T)] = True
SIGNS = [(sx, sy) for sx in (1, -1) for sy in (1, -1)]


def start_cell(sx: int, sy: int) -> tuple[int, int]:
    """The cell a monotone route in directions (sx, sy) enters first: the start (0, 0) is the corner of four."""
    return (H if sx > 0 else H - 1, H if sy > 0 else H - 1)


def monotone_reach(sx: int, sy: int) -> np.ndarray:
    """Free cells reachable from the start by unit moves of +sx along x and +sy along y only."""
    n = len(FREE)
    free = FREE[::sx, ::sy]  # flipped so that the moves are +x and +y
    s = tuple(k if sign > 0 else n - 1 - k for k, sign in zip(start_cell(sx, sy), (sx, sy)))
    reach = np.zeros_like(free)
    reach[s] = True
    for i in range(s[0], n):
        for j in range(s[1], n):
            if free[i, j] and not reach[i, j]:
                reach[i, j] = (i > s[0] and reach[i - 1, j]) or (j > s[1] and reach[i, j - 1])
    return reach[::sx, ::sy]


def main() -> None:
    reaches = {s: monotone_reach(*s) for s in SIGNS}
    union = np.logical_or.reduce(list(reaches.values()))
    for (sx, sy), r in reaches.items():
        print(f"monotone routes in directions ({sx:+d} x, {sy:+d} y): {r.sum()} free cells")
    print(f"free cells {FREE.sum()}, reachable by some monotone route {union.sum()} ({union.sum() / FREE.sum():.1%})")
    centres = np.argwhere(FREE) - H + 0.5
    directions = np.linspace(0, 2 * np.pi, 48, endpoint=False) + 1e-3  # off the axes, so every z has two signs
    far = [tuple(np.argwhere(FREE)[np.argmax(centres @ [np.cos(t), np.sin(t)])]) for t in directions]
    print(f"of 48 directions z, the free cell farthest along z is monotone-reachable for {sum(union[c] for c in far)}")
    cells, ends = set(), set()
    for t in directions:
        z = np.array([np.cos(t), np.sin(t)])
        sx, sy = int(np.sign(z[0])), int(np.sign(z[1]))
        reach = reaches[(sx, sy)]
        idx = np.argwhere(reach)
        i, j = idx[np.argmax((idx - H + 0.5) @ z)]
        ends.add((i, j))
        while (i, j) != start_cell(sx, sy):  # back along a monotone route: along the axis z leans on more, while it can
            cells.add((i, j))
            back_x = 0 <= i - sx < len(FREE) and reach[i - sx, j]
            back_y = 0 <= j - sy < len(FREE) and reach[i, j - sy]
            i, j = (i - sx, j) if back_x and (not back_y or abs(z[0]) >= abs(z[1])) else (i, j - sy)
        cells.add((i, j))
    print(f"48 monotone routes to the farthest monotone-reachable cells: {len(cells)} cells, {len(ends)} distinct ends")


if __name__ == "__main__":
    main()
