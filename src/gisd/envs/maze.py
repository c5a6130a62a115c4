"""A point mass in a C4-symmetric branching maze, where coverage needs directed skills that turn at junctions.

On the arena, 48 open-loop skills that only push along z cover more cells than either trained method,
so it cannot tell learnt skills from trivial ones. This maze can. From a hub [-2, 2]² around the start
at the origin, four trunks lead into four quadrants, and each quadrant holds the same tree of corridors
(`TREE`, the +x quadrant, north up), turned by a quarter turn:

    * corridors 3 units wide between walls 2 units thick, on a lattice of nodes 5 units apart; node (i, j)
      is the square of side 3 centred on (4.5 + 5i, 0.5 + 5j), so the +x trunk is y ∈ [-1, 2], one unit
      off-centre, and each quadrant keeps a wall of 2 to its neighbours;
    * the tree spans all 90 nodes: a trunk to the first junction 19 units out (past the reach of most
      random walks), two branches, four sub-branches and 8 dead-end leaves, half of them folded back on
      themselves; the far ends of the dead ends are 63–93 steps from the start, the horizon is 200;
    * the tree is irregular, so the maze is chiral: C4 is a symmetry, the mirrors of D4 are not.

It has 5,404 free cells. Against them (48 episodes of 200 steps, 10 draws, `gisd baseline --env maze`):
    * a uniformly random policy covers 4.0 ± 0.3 % (219 free cells) and never reaches a dead end;
    * 48 straight-line open-loop skills (action = z) slide along the walls to the first corner that turns
      against z: 8.6 ± 0.9 % (466 free cells), no dead end;
    * 48 scripted skills that drive the tree's corridors lane by lane (`scripted_waypoints`) cover 99.7 %
      and reach all 32 dead ends.

`MazeLayout.from_tree` builds the walls, dead ends and scripted skills of any such quadrant tree, and
`class M(BranchingMazeEnv, layout=...)` makes it an environment; `gisd.envs.maze_variants` does so for two more
mazes, "maze-traps" and "maze-round".

The dynamics are the arena's (`gisd.envs.arena.point_mass_move`): walls are closed boxes with integer
corners that the point may touch but never enter, a step slides along them, and because the box set
maps onto itself under (x, y) → (-y, x), every step commutes exactly with the quarter turns. The boxes
are all maximal rectangles of the solid cells, so boxes that touch overlap and leave no seam.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from gisd.envs.arena import ARENA_SPEC, PlanarArenaEnv, box_orbit
from gisd.envs.spec import EnvSpec, register

TREE = """
o-o o-o-o o o o-o
  |     | | | |
o-o o-o o o o o o
|   | | | | | | |
o-o-o o o o o o o
      | | | | | |
o-o-o o o o o o o
|   | | | | | | |
o-o o o o o o o o
    | | | | | | |
o-o o o o o o o o
|   | | | | | | |
o-o o o-o o o o o
  | | |   | | | |
o-o o o o-o o o o
|   | | |   | | |
o-o-o-o o-o-o o o
      | |     | |
o-o-o-o-o-o-o-o-o
"""
"""One quadrant's tree, north up: `o` a node, `-` and `|` the corridors between nodes. The bottom-left node
is (0, 0), the root, whose trunk opens west into the hub; node (i, j) is i columns east and j rows north."""

PITCH = 5
"""Lattice spacing: a corridor of 3 and a wall of 2."""
HALF_CORRIDOR = 1.5
HUB = 2
"""The hub is the square [-HUB, HUB]²."""
HALF_WIDTH = 47.0
"""The outer wall is at |x| = 47 and |y| = 47: the tenth row of nodes ends there."""
EPISODE_STEPS = 200
"""The fixed horizon; episodes never terminate."""
_MARGIN = 2
"""Thickness of the solid frame outside the outer wall."""

Node = tuple[int, int]
ROOT: Node = (0, 0)
ROUTE_START = np.array([0.5, 0.5])
"""Where every scripted route begins: the hub's cell on the +x trunk's centre line, next to the start."""


def parse_tree(drawing: str) -> dict[Node, list[Node]]:
    """The children of every node of a drawn quadrant tree, rooted at (0, 0).

    Raises ValueError when a corridor ends at no node, when the drawing has a cycle, or when the root
    does not reach a node.
    """
    lines = drawing.strip("\n").splitlines()
    rows = (len(lines) + 1) // 2
    nodes, edges = set(), []
    for r, line in enumerate(lines):
        for c, ch in enumerate(line):
            i, j = c // 2, rows - 1 - r // 2
            if r % 2 == 0 and c % 2 == 0 and ch == "o":
                nodes.add((i, j))
            elif r % 2 == 0 and c % 2 == 1 and ch == "-":
                edges.append(((i, j), (i + 1, j)))
            elif r % 2 == 1 and c % 2 == 0 and ch == "|":
                edges.append(((i, j - 1), (i, j)))
    neighbours: dict[Node, list[Node]] = {n: [] for n in nodes}
    for a, b in edges:
        if a not in nodes or b not in nodes:
            raise ValueError(f"the corridor between {a} and {b} does not join two nodes")
        neighbours[a].append(b)
        neighbours[b].append(a)
    children: dict[Node, list[Node]] = {ROOT: []}
    queue = deque([ROOT])
    while queue:
        n = queue.popleft()
        for m in sorted(neighbours[n]):
            if m not in children:
                children[n].append(m)
                children[m] = []
                queue.append(m)
    if len(edges) != len(nodes) - 1 or len(children) != len(nodes):
        raise ValueError(
            f"the drawing is not a tree rooted at {ROOT}: {len(nodes)} nodes, {len(edges)} corridors, "
            f"{len(nodes) - len(children)} not reached"
        )
    return children


def node_centre(node: Node) -> np.ndarray:
    return np.array([4.5 + PITCH * node[0], 0.5 + PITCH * node[1]])


def _box_around(a: np.ndarray, b: np.ndarray) -> tuple[int, int, int, int]:
    """The corridor (x0, x1, y0, y1) swept by the square of side 3 from centre a to centre b."""
    lo, hi = np.minimum(a, b) - HALF_CORRIDOR, np.maximum(a, b) + HALF_CORRIDOR
    return int(lo[0]), int(hi[0]), int(lo[1]), int(hi[1])


def free_boxes(children: dict[Node, list[Node]]) -> list[tuple[int, int, int, int]]:
    """The hub and every corridor of the four quadrants of the maze whose quadrant tree is `children`."""
    quadrant = [(HUB, 3, -1, 2)]  # the trunk's opening from the hub into node (0, 0)
    quadrant += [_box_around(node_centre(n), node_centre(m)) for n, ms in children.items() for m in [n, *ms]]
    return [(-HUB, HUB, -HUB, HUB)] + [b for box in quadrant for b in box_orbit(box)]


def _maximal_rectangles(solid: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Every all-True rectangle of a boolean grid that no larger one contains, as half-open (i0, i1, j0, j1)."""
    nx, ny = solid.shape
    # solid cells of each row before each column: row i is solid over j0:j1 when the count grows by j1 - j0
    before = np.concatenate([np.zeros((nx + 2, 1), dtype=np.int64), np.cumsum(np.pad(solid, ((1, 1), (0, 0))), 1)], 1)

    def solid_along(row, j0, j1):  # a row of the padded grid: row i of `solid` is row i + 1 there
        return before[row, j1] - before[row, j0] == j1 - j0

    out = []
    for i0 in range(nx):
        # row k: the columns solid in every row from i0 to i0 + k; a maximal run of them is a rectangle
        rows = np.logical_and.accumulate(solid[i0:], axis=0)
        steps = np.diff(np.pad(rows.astype(np.int8), ((0, 0), (1, 1))), axis=1)
        k, j0 = np.nonzero(steps == 1)
        j1 = np.nonzero(steps == -1)[1]
        i1 = i0 + k
        grows = solid_along(i0, j0, j1) | solid_along(i1 + 2, j0, j1)  # the row above i0 or the row below i1
        out += [(i0, int(b) + 1, int(c), int(d)) for b, c, d in zip(i1[~grows], j0[~grows], j1[~grows])]
    return out


def wall_boxes(children: dict[Node, list[Node]], half_width: float = HALF_WIDTH) -> np.ndarray:
    """Wall boxes (x0, x1, y0, y1), one per row, of the maze whose quadrant tree is `children` inside an outer
    wall at `half_width`; the set is closed under quarter turns."""
    # The solid cells of the square with a frame of _MARGIN around it. Their maximal rectangles cover every
    # point whose neighbourhood is solid with some box's interior: a point on a face shared by two boxes
    # lies inside a third, so no seam is left to slide into.
    low = -int(half_width) - _MARGIN
    size = 2 * (int(half_width) + _MARGIN)
    solid = np.ones((size, size), dtype=bool)
    for x0, x1, y0, y1 in free_boxes(children):
        solid[x0 - low : x1 - low, y0 - low : y1 - low] = False
    return np.array(
        [(i0 + low, i1 + low, j0 + low, j1 + low) for i0, i1, j0, j1 in _maximal_rectangles(solid)], dtype=np.float64
    )


# ---------------------------------------------------------------------- the scripted skills
def _path(node: Node, parent: dict[Node, Node]) -> list[Node]:
    out = [node]
    while out[-1] != ROOT:
        out.append(parent[out[-1]])
    return out[::-1]


def _leaf_start(path: list[Node], children: dict[Node, list[Node]]) -> int:
    """Where the leaf's own corridor begins: the index of the last junction on its path (the root at least)."""
    return max(k for k, n in enumerate(path[:-1]) if n == ROOT or len(children[n]) > 1)


def _lane(vertices: list[np.ndarray], lane: int) -> list[np.ndarray]:
    """The polyline moved `lane` cells to the left of its direction of travel; a corner moves along both normals."""
    out = []
    for k, v in enumerate(vertices):
        segments = ([(vertices[k - 1], v)] if k > 0 else []) + ([(v, vertices[k + 1])] if k + 1 < len(vertices) else [])
        normals = set()
        for a, b in segments:
            d = (b - a) / np.abs(b - a).max()
            normals.add((-d[1], d[0]))
        out.append(v + lane * np.sum(list(normals), axis=0))
    return out


def _leaf_lines(path: list[Node], children: dict[Node, list[Node]]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The centre line from the hub to the far end of the leaf that ends `path`, and the centre line of the
    leaf's own corridor."""
    centres = [node_centre(n) for n in path]
    far_end = centres[-1] + (centres[-1] - centres[-2]) / PITCH  # the last row of cells of the dead end
    k = _leaf_start(path, children)
    entry = centres[k] + 2 * (centres[k + 1] - centres[k]) / PITCH  # the first row of cells past the junction
    return [ROUTE_START] + centres + [far_end], [entry] + centres[k + 1 :] + [far_end]


def scripted_waypoints(children: dict[Node, list[Node]] | None = None) -> list[np.ndarray]:
    """Skills that cover the maze by following its corridors, as waypoints (K, 2) joined by straight moves;
    48 of them for the default tree.

    A corridor is three cells wide, so it is covered once it has been driven in its three lanes (-1, 0, 1:
    right, centre, left of the way out). Every leaf has a skill that drives out to its dead end in one lane,
    the lanes taken in turn over the leaves in depth-first order, so that every corridor with three or more
    leaves beyond it is driven in all three; the skill then drives its leaf's own corridor back and forth in
    the two other lanes. A junction with only two leaves beyond misses one lane: one more skill drives that
    lane out to the end of the longer leaf, which then needs one pass fewer. For the default tree that is 8 + 4
    skills per quadrant, none longer than 177 steps; every waypoint lies on a cell centre and every move stays
    inside a corridor.
    """
    children = CHILDREN if children is None else children
    parent = {m: n for n, ms in children.items() for m in ms}
    leaves = []
    stack = [ROOT]
    while stack:  # depth-first, so that the leaves beyond each junction are consecutive
        n = stack.pop()
        leaves += [n] if not children[n] else []
        stack += children[n][::-1]
    out_lane = {leaf: (-1, 0, 1)[k % 3] for k, leaf in enumerate(leaves)}
    paths = {leaf: _path(leaf, parent) for leaf in leaves}
    beyond = {n: [leaf for leaf in leaves if n in paths[leaf]] for n in children}
    relief: dict[Node, int] = {}  # leaf -> the lane driven by a junction's extra skill
    for junction in (n for n, ms in children.items() if len(ms) == 2 and len(beyond[n]) == 2):
        longer = max(beyond[junction], key=lambda leaf: len(paths[leaf]))
        (relief[longer],) = {-1, 0, 1} - {out_lane[leaf] for leaf in beyond[junction]}
    quadrant = []
    for leaf in leaves:
        line, own = _leaf_lines(paths[leaf], children)
        lane = out_lane[leaf]
        waypoints = _lane(line, lane)
        passes = sorted(({-1, 0, 1} - {lane, relief.get(leaf)}), key=lambda other: (abs(other - lane), other))
        for k, other in enumerate(passes):
            waypoints += _lane(own, other)[::-1] if k % 2 == 0 else _lane(own, other)
        quadrant.append(np.array(waypoints))
    quadrant += [np.array(_lane(_leaf_lines(paths[leaf], children)[0], lane)) for leaf, lane in relief.items()]
    # (x, y) -> (-y, x), applied 0..3 times
    return [w @ np.linalg.matrix_power(np.array([[0.0, 1.0], [-1.0, 0.0]]), g) for g in range(4) for w in quadrant]


@dataclass(frozen=True)
class MazeLayout:
    """Everything the maze of one quadrant tree is made of: its corridors' tree, walls, dead ends and scripted skills."""

    tree: str
    children: dict[Node, list[Node]]
    half_width: float
    """The outer wall is at |x| = |y| = half_width: 47 for a drawing of 10 rows of nodes, 5 more for each row more."""
    walls: np.ndarray
    leaves: list[Node]
    dead_ends: np.ndarray
    """The squares (x0, x1, y0, y1) of the maze's dead ends, a C4 orbit of each leaf's."""
    scripted_waypoints: tuple[np.ndarray, ...]

    @classmethod
    def from_tree(cls, tree: str) -> MazeLayout:
        """The maze of a drawn quadrant tree; a lattice point drawn blank is solid. A drawing of R rows of nodes
        may hold R - 1 columns, so that the four quadrants tile the square inside the outer wall."""
        children = parse_tree(tree)
        rows = (len(tree.strip("\n").splitlines()) + 1) // 2
        columns = max(i for i, _ in children) + 1
        if columns > rows - 1:
            raise ValueError(f"a drawing with {rows} rows of nodes has room for {rows - 1} columns, not {columns}")
        half_width = float(PITCH * rows - 3)
        leaves = [n for n, ms in children.items() if not ms]
        dead_ends = [b for n in leaves for b in box_orbit(_box_around(node_centre(n), node_centre(n)))]
        return cls(
            tree=tree,
            children=children,
            half_width=half_width,
            walls=wall_boxes(children, half_width),
            leaves=leaves,
            dead_ends=np.array(dead_ends, dtype=np.float64),
            scripted_waypoints=tuple(scripted_waypoints(children)),
        )


LAYOUT = MazeLayout.from_tree(TREE)
CHILDREN = LAYOUT.children
"""The default tree: the children of every node of one quadrant."""
WALLS = LAYOUT.walls
"""Wall boxes, one per row as (x0, x1, y0, y1); the set is closed under quarter turns."""
LEAVES = LAYOUT.leaves
"""The dead-end nodes of one quadrant."""
DEAD_ENDS = LAYOUT.dead_ends
"""The squares (x0, x1, y0, y1) of the 32 dead ends of the maze."""


class BranchingMazeEnv(PlanarArenaEnv):
    """The maze as a Gymnasium environment: the arena's point mass, spaces and symmetry among these walls.

    Besides `walls` and `coverage_region` it declares, for the reference coverages of
    `gisd.evaluation.baselines`, its `dead_ends` and its `scripted_waypoints`.
    """

    layout = LAYOUT
    half_width = HALF_WIDTH
    coverage_region = (-HALF_WIDTH, HALF_WIDTH, -HALF_WIDTH, HALF_WIDTH)
    """The square inside the outer wall (8,836 cells, of which 5,404 are free)."""
    walls = WALLS
    dead_ends = DEAD_ENDS
    scripted_waypoints = LAYOUT.scripted_waypoints

    def __init_subclass__(cls, layout: MazeLayout | None = None, **kwargs):
        """`class M(BranchingMazeEnv, layout=L)`: the maze of another quadrant tree, with L's outer wall (and the
        square inside it as the coverage region), walls, dead ends and scripted skills."""
        super().__init_subclass__(**kwargs)
        if layout is not None:
            cls.layout = layout
            cls.half_width = layout.half_width
            cls.coverage_region = (-layout.half_width, layout.half_width, -layout.half_width, layout.half_width)
            cls.walls = layout.walls
            cls.dead_ends = layout.dead_ends
            cls.scripted_waypoints = layout.scripted_waypoints


def register_maze(name: str, id: str, env: type[BranchingMazeEnv], tasks: tuple[str, ...] = ()) -> None:
    """Register a maze: the arena's benchmark grown to branching corridors, with the same small networks, a
    longer run, all of it buffered."""
    register(
        EnvSpec(
            name=name,
            id=id,
            entry_point=f"{env.__module__}:{env.__name__}",
            horizon=EPISODE_STEPS,
            preset=dict(ARENA_SPEC.preset, steps=300_000, buffer_size=300_000, eval_every=10),
            gisd=ARENA_SPEC.gisd,
            vector=ARENA_SPEC.vector,
            coverage_region=env.coverage_region,
            walls=env.walls,
            dead_ends=env.dead_ends,
            scripted_waypoints=env.scripted_waypoints,
            tasks=tasks,
        )
    )


register_maze("maze", "gisd/BranchingMaze-v0", BranchingMazeEnv, tasks=("maze-goal",))
