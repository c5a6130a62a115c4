"""The trap maze: the maze's construction for another quadrant tree, whose first openings off each trunk are dead
ends, so that straight-line skills end in them while every far corner stays reachable along the tree."""

import numpy as np
import pytest

from gisd.envs import make, spec_of
from gisd.envs.arena import arena_symmetry, free_cells, inside_wall, point_mass_move
from gisd.envs.checker import check_symmetry
from gisd.envs.maze import (
    EPISODE_STEPS,
    HALF_WIDTH,
    LAYOUT,
    MazeLayout,
    node_centre,
    parse_tree,
)
from gisd.envs.maze_variants import TRAP_LAYOUT, TRAP_TREE, TrapMazeEnv
from gisd.evaluation.baselines import reference_coverage, scripted_coverage, straight_lines
from gisd.evaluation.coverage import dead_ends_reached

WALLS = TRAP_LAYOUT.walls
FREE = {tuple(c) for c in free_cells(WALLS, HALF_WIDTH)}
POCKETS = [(2, 1)]
"""The leaf that the first opening off the trunk leads into (north of the trunk's third node)."""


def turned(cells: set) -> set:
    return {(-j - 1, i) for i, j in cells}


def test_the_layout_of_the_default_tree_is_the_committed_maze():
    from gisd.envs import maze

    again = MazeLayout.from_tree(maze.TREE)
    np.testing.assert_array_equal(again.walls, maze.WALLS)
    np.testing.assert_array_equal(again.dead_ends, maze.DEAD_ENDS)
    assert len(again.scripted_waypoints) == len(LAYOUT.scripted_waypoints) == 48


def test_the_trap_maze_is_a_spanning_tree_invariant_under_quarter_turns_and_chiral():
    children = parse_tree(TRAP_TREE)
    assert len(children) == 90 and sum(map(len, children.values())) == 89
    assert len(FREE) == 5404 and turned(FREE) == FREE
    boxes = {tuple(b) for b in WALLS}
    assert {(-y1, -y0, x0, x1) for x0, x1, y0, y1 in boxes} == boxes
    mirrored = {(i, -j - 1) for i, j in FREE}
    for _ in range(4):
        assert mirrored != FREE
        mirrored = turned(mirrored)
    assert len(TRAP_LAYOUT.dead_ends) == 4 * len(TRAP_LAYOUT.leaves) == 40


def test_the_first_openings_off_the_trunk_are_a_dead_end_and_a_corner():
    children = TRAP_LAYOUT.children
    # the trunk runs east through (0, 0), (1, 0), (2, 0) and (3, 0), with no other way out before (2, 0) ...
    assert children[(0, 0)] == [(1, 0)] and children[(1, 0)] == [(2, 0)]
    # ... its first opening north is the dead end (2, 1), and at (3, 0) it turns north and ends
    assert sorted(children[(2, 0)]) == [(2, 1), (3, 0)] and children[(2, 1)] == []
    assert children[(3, 0)] == [(3, 1)]


def straight_line_ends(n: int = 48) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.01
    z = np.stack([np.cos(t), np.sin(t)], axis=1)
    policy, xy = straight_lines(z), np.zeros((n, 2))
    for step in range(EPISODE_STEPS):
        xy = point_mass_move(xy, policy(xy, step), WALLS)
    return xy


def test_every_straight_line_ends_in_a_trap_beside_its_trunk():
    """Leaning towards the first opening it ends in the dead end; leaning away, in the trunk's last corner."""
    ends = straight_line_ends()
    rot = np.array([[0.0, 1.0], [-1.0, 0.0]])  # row vectors: (x, y) @ rot = (-y, x)
    traps = []
    for node in [*POCKETS, (3, 0)]:
        c = node_centre(node)
        traps += [c @ np.linalg.matrix_power(rot, g) for g in range(4)]
    distance = np.min(np.linalg.norm(ends[:, None, :] - np.array(traps)[None], axis=-1), axis=1)
    assert distance.max() <= 1.5 * np.sqrt(2)  # inside the 3 × 3 square of a trap node


def test_the_checker_finds_the_declared_symmetry_exact():
    report = check_symmetry(make("maze-traps"), samples=100, tol=0.0, reset_samples=400)
    assert report.ok, report.format()


def test_one_step_commutes_with_the_quarter_turns_and_never_enters_a_wall():
    sym = arena_symmetry()
    rng = np.random.default_rng(2)
    xy = rng.uniform(-HALF_WIDTH, HALF_WIDTH, (1500, 2))
    xy = np.where(rng.random(xy.shape) < 0.5, np.round(xy), xy)  # on faces and corners
    xy = xy[~inside_wall(xy, WALLS)]
    for _ in range(6):
        a = rng.uniform(-1.5, 1.5, xy.shape)
        a = np.where(rng.random(a.shape) < 0.3, np.round(a * 2) / 2, a)
        nxt = point_mass_move(xy, a, WALLS)
        for g in sym.group:
            moved = point_mass_move(sym.act_state(g, xy), sym.act_action(g, a), WALLS)
            np.testing.assert_array_equal(moved, sym.act_state(g, nxt))
        assert not inside_wall(nxt, WALLS).any()
        xy = nxt


@pytest.fixture(scope="module")
def references():
    return reference_coverage("maze-traps", draws=4)


def test_random_actions_cover_under_5_percent_of_the_free_cells(references):
    r = references["random"]
    assert r["free_cells"] == 5404
    assert r["free_frac_mean"] + r["free_frac_std"] < 0.05  # 4.4 ± 0.4 % over 10 draws


def test_straight_lines_cover_under_15_percent_and_reach_only_the_first_dead_ends(references):
    s = references["straight-line"]
    assert s["free_frac_mean"] + 2 * s["free_frac_std"] < 0.15  # 4.8 ± 0.6 % over 10 draws
    assert s["dead_ends_mean"] <= 4  # the four pockets (2, 1), one a quadrant, at most


def test_scripted_skills_cover_90_percent_and_reach_every_dead_end():
    waypoints = TRAP_LAYOUT.scripted_waypoints
    assert len(waypoints) == 48
    for w in waypoints:
        steps = np.diff(w, axis=0)
        assert np.all(np.count_nonzero(steps, axis=1) == 1)
        assert np.abs(w[0]).max() + np.abs(steps).max(axis=1).sum() <= EPISODE_STEPS
    s = scripted_coverage("maze-traps")
    assert s["free_frac_mean"] >= 0.9
    assert s["dead_ends_mean"] == s["dead_ends_total"] == 40
    assert dead_ends_reached(np.zeros((1, 1, 2)), TRAP_LAYOUT.dead_ends) == 0


def test_the_environment_declares_the_trap_layout():
    env = make("maze-traps")
    assert isinstance(env.unwrapped, TrapMazeEnv)
    np.testing.assert_array_equal(env.unwrapped.walls, WALLS)
    np.testing.assert_array_equal(spec_of("maze-traps").dead_ends, TRAP_LAYOUT.dead_ends)
