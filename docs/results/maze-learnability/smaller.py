"""The references of smaller mazes: the committed quadrant tree (9 × 10 nodes) cut to its first n × n nodes, n ≤ 9.

    python docs/results/maze-learnability/smaller.py 9 8 7 6 5      # smaller.txt

Where the cut splits the tree, the pieces are joined again by lattice corridors (scanning the nodes in order),
so each smaller maze keeps the committed maze's corridors near the hub. The outer wall stays where it is; the
fractions are of each maze's own free cells. 5 draws of 48 episodes of 200 steps, as `gisd baseline` measures
them (`gisd.evaluation.baselines.reference_coverage`).
"""

import dataclasses
import sys

import gisd.envs.maze as maze
from gisd.envs import spec as spec_module
from gisd.evaluation.baselines import reference_coverage

FULL = [(n, m) for n, ms in maze.parse_tree(maze.TREE).items() for m in ms]


def cut(n: int) -> list[tuple[maze.Node, maze.Node]]:
    """The committed tree's corridors among the first n × n nodes, joined into one tree again."""
    edges = [(a, b) for a, b in FULL if max(a[0], b[0]) < n and max(a[1], b[1]) < n]
    root = {(i, j): (i, j) for i in range(n) for j in range(n)}

    def find(x):
        while root[x] != x:
            x = root[x]
        return x

    for a, b in edges:
        root[find(a)] = find(b)
    for i in range(n):
        for j in range(n):
            for v in ((i + 1, j), (i, j + 1)):
                if v[0] < n and v[1] < n and find((i, j)) != find(v):
                    root[find((i, j))] = find(v)
                    edges.append(((i, j), v))
    return edges


def drawing(edges, n: int) -> str:
    """The tree drawn as `gisd.envs.maze.TREE` is (north up)."""
    es = set(map(frozenset, edges))
    rows = []
    for j in range(n - 1, -1, -1):
        rows.append(" ".join("o" for _ in range(n)))
        rows[-1] = "".join(
            c if k % 2 == 0 else ("-" if frozenset({(k // 2, j), (k // 2 + 1, j)}) in es else " ")
            for k, c in enumerate(rows[-1])
        )
        if j > 0:
            rows.append(" ".join("|" if frozenset({(i, j), (i, j - 1)}) in es else " " for i in range(n)))
    return "\n".join(rows)


def install(tree: str) -> maze.MazeLayout:
    """Make `tree` the maze of the environment "maze" in this process (walls, dead ends, scripted skills)."""
    layout = maze.MazeLayout.from_tree(tree)
    walls, dead_ends, scripted = layout.walls, layout.dead_ends, layout.scripted_waypoints
    env = maze.BranchingMazeEnv
    env.walls, env.dead_ends, env.scripted_waypoints = walls, dead_ends, scripted
    old = spec_module.SPECS["maze"]
    spec_module.SPECS["maze"] = dataclasses.replace(old, walls=walls, dead_ends=dead_ends, scripted_waypoints=scripted)
    return layout


if __name__ == "__main__":
    for n in map(int, sys.argv[1:]):
        if not 2 <= n <= 9:
            sys.exit(f"n must be 2 to 9 (the committed lattice is 9 nodes wide), got {n}")
        layout = install(drawing(cut(n), n))
        r = reference_coverage("maze", draws=5)
        random, straight = r["random"], r["straight-line"]
        print(
            f"{n} x {n} nodes per quadrant: {random['free_cells']} free cells; random actions "
            f"{random['free_frac_mean']:.1%} ({random['free_frac_mean'] * random['free_cells']:.0f} free cells), "
            f"straight-line skills {straight['free_frac_mean']:.1%} "
            f"({straight['free_frac_mean'] * straight['free_cells']:.0f}), {len(layout.leaves)} leaves per quadrant"
        )
