"""Two more mazes built by `MazeLayout` from quadrant trees of their own, with the maze's dynamics and networks.

* "maze-traps" (`TrapMazeEnv`, `TRAP_TREE`): the first opening off each trunk is a dead end one node long and the
  trunk then turns and ends, so that every straight-line skill stops in one of the two. Random actions cover
  4.4 % of its 5,404 free cells, straight lines 4.8 %, the scripted skills 99.9 % and all 40 dead ends.
* "maze-round" (`RoundMazeEnv`, `ROUND_TREE`): the lattice cut to a disc, so that the point farthest along z
  moves with z, and a trunk that jogs back against z, so that every straight line stops beside the start.
  Random actions cover 3.5 % of its 6,544 free cells, straight lines 2.0 %, the scripted skills 99.4 % and all
  128 dead ends.

Both are exactly C4-symmetric and chiral, as the maze is (`tests/test_env_maze_traps.py`,
`tests/test_env_maze_round.py`); `docs/results/maze-traps/` and `docs/results/maze-round/` hold their design
scripts and results.
"""

from __future__ import annotations

from gisd.envs.maze import BranchingMazeEnv, MazeLayout, register_maze

TRAP_TREE = """
o-o o-o-o o o-o o
  |     | | | | |
o-o o-o o o o o o
|   | | | | | | |
o-o-o o o o o o o
      | | |   | |
o-o-o-o o o o o o
|     | | | | | |
o-o-o o o o o o o
    | | | | | | |
o-o-o o o o o o o
|   |   | | | | |
o-o o o-o o o o o
  | | |   | | | |
o o o-o o-o o-o o
| |   | |   |   |
o-o o o-o-o-o-o-o
    | | |
o-o-o-o o-o-o-o-o
"""
"""The quadrant tree of the trap maze (`TrapMazeEnv`), drawn as `TREE` is. The trunk runs east through (0, 0) to
(3, 0); its first opening north, at (2, 0), is the dead end (2, 1), and at (3, 0) it turns north and ends. A
straight-line skill that leans north ends in the dead end, one that leans south in the trunk's last corner;
every other corridor hangs off (3, 1). The rest of the tree came from an annealing search
(docs/results/maze-traps/search/)."""

ROUND_TREE = """
o o o o
| | | |
o-o-o-o o o
|       | |
o o o o o o o
| | | | | | |
o-o-o-o o o o o
|       | | | |
o o o-o-o-o o-o-o
| | |       |
o o o o o-o o-o-o-o
| | | | |   |
o o o o-o-o o o-o-o
| | | |     | |
o o-o-o-o-o o o o o-o
| |         | | | |
o o-o-o-o-o o o o o o
| |         | | | | |
o-o-o-o-o-o-o-o-o-o-o
|                   |
o-o o-o-o-o-o-o-o-o-o
  | | | | | | | | | |
o-o o o o o o o o o o
"""
"""The quadrant tree of the round maze (`RoundMazeEnv`): the lattice of 12 rows cut to the nodes within 60 units of
the start, so that the maze is round and the point farthest along z moves with z. Its trunk has a jog: east to
(1, 0), north to (1, 1), back west to (0, 1) and north to (0, 2), so that a straight line, which never moves
against z, stops at (1, 0) or (1, 1). From (0, 2) every node is reached by a monotone route (east and north moves
only) where one exists, each node taking its parent west or south at random
(`docs/results/maze-round/design/`); the nodes of rows 0 and 1 east of the trunk hang off their north neighbours."""

TRAP_LAYOUT = MazeLayout.from_tree(TRAP_TREE)
ROUND_LAYOUT = MazeLayout.from_tree(ROUND_TREE)


class TrapMazeEnv(BranchingMazeEnv, layout=TRAP_LAYOUT):
    """The trap maze: the maze's walls for `TRAP_TREE`, whose first openings are dead ends."""


register_maze("maze-traps", "gisd/TrapMaze-v0", TrapMazeEnv)


class RoundMazeEnv(BranchingMazeEnv, layout=ROUND_LAYOUT):
    """The round maze: `ROUND_TREE`, inside an outer wall at |x|, |y| = 57, whose corners are solid."""


register_maze("maze-round", "gisd/RoundMaze-v0", RoundMazeEnv)
