"""The round maze: a lattice cut to a disc, so that the free cell farthest along z moves with z (in the square mazes
it is one of a few corners), a trunk with a jog against z that stops every straight line beside the hub, and
beyond the jog every node reached by a monotone route."""

import numpy as np
import pytest

from gisd.envs import make, spec_of
from gisd.envs.arena import arena_symmetry, free_cells, inside_wall, point_mass_move
from gisd.envs.checker import check_symmetry
from gisd.envs.maze import (
    EPISODE_STEPS,
    TREE,
    MazeLayout,
    node_centre,
)
from gisd.envs.maze_variants import ROUND_LAYOUT, RoundMazeEnv
from gisd.evaluation.baselines import reference_coverage, scripted_coverage, straight_lines

HALF = 57.0
WALLS = ROUND_LAYOUT.walls
FREE = {tuple(c) for c in free_cells(WALLS, HALF)}
JOG = {(0, 0): [(1, 0)], (1, 0): [(1, 1)], (1, 1): [(0, 1)], (0, 1): [(0, 2)]}


def turned(cells: set) -> set:
    return {(-j - 1, i) for i, j in cells}


def test_the_outer_wall_comes_from_the_rows_of_the_drawing():
    assert MazeLayout.from_tree(TREE).half_width == 47.0  # 10 rows
    assert ROUND_LAYOUT.half_width == HALF  # 12 rows
    assert RoundMazeEnv.half_width == HALF and spec_of("maze-round").coverage_region == (-HALF, HALF, -HALF, HALF)
    assert make("maze-round").observation_space.high.tolist() == [HALF, HALF]
    with pytest.raises(ValueError, match="room for 1 columns, not 3"):
        MazeLayout.from_tree("o\n|\no-o-o")  # 2 rows hold 1 column beyond the root's


def test_the_lattice_is_cut_to_a_disc_and_the_maze_is_invariant_under_quarter_turns_and_chiral():
    children = ROUND_LAYOUT.children
    assert len(children) == 109 and sum(map(len, children.values())) == 108
    lattice = [(i, j) for i in range(11) for j in range(12)]  # 12 rows hold 11 columns
    assert set(children) == {n for n in lattice if np.linalg.norm(node_centre(n)) <= 60}
    assert len(FREE) == 6544 and turned(FREE) == FREE
    boxes = {tuple(b) for b in WALLS}
    assert {(-y1, -y0, x0, x1) for x0, x1, y0, y1 in boxes} == boxes
    mirrored = {(i, -j - 1) for i, j in FREE}
    for _ in range(4):
        assert mirrored != FREE
        mirrored = turned(mirrored)


def test_the_trunk_jogs_back_west_and_every_node_beyond_the_jog_is_reached_monotonically():
    children = ROUND_LAYOUT.children
    assert {n: children[n] for n in JOG} == JOG  # east, north, west, north: no other way in or out
    parent = {m: n for n, ms in children.items() for m in ms}
    for node in children:
        if node[1] >= 2 and node != (0, 2):
            step = np.subtract(node, parent[node])
            assert tuple(step) in {(1, 0), (0, 1)}, node  # its parent lies west or south


def farthest_cells(walls: np.ndarray, half_width: float, n: int = 48) -> set:
    centres = free_cells(walls, half_width) + 0.5
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + 1e-3
    return {tuple(centres[np.argmax(centres @ [np.cos(a), np.sin(a)])]) for a in t}


def test_the_free_cell_farthest_along_z_moves_with_z():
    """Over 48 directions the round maze has 20 farthest cells; the square maze 8 (two beside each corner)."""
    assert len(farthest_cells(WALLS, HALF)) == 20
    assert len(farthest_cells(MazeLayout.from_tree(TREE).walls, 47.0)) == 8


def test_every_straight_line_ends_at_the_jog():
    """Leaning away from the hub's first turn it stops at (1, 0); leaning into it, at (1, 1), before the way back."""
    n = 48
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.01
    z = np.stack([np.cos(t), np.sin(t)], axis=1)
    policy, xy = straight_lines(z), np.zeros((n, 2))
    for step in range(EPISODE_STEPS):
        xy = point_mass_move(xy, policy(xy, step), WALLS)
    rot = np.array([[0.0, 1.0], [-1.0, 0.0]])
    traps = [node_centre(node) @ np.linalg.matrix_power(rot, g) for node in [(1, 0), (1, 1)] for g in range(4)]
    distance = np.min(np.linalg.norm(xy[:, None, :] - np.array(traps)[None], axis=-1), axis=1)
    assert distance.max() <= 1.5 * np.sqrt(2)


def test_the_checker_finds_the_declared_symmetry_exact():
    report = check_symmetry(make("maze-round"), samples=100, tol=0.0, reset_samples=400)
    assert report.ok, report.format()


def test_one_step_commutes_with_the_quarter_turns_and_never_enters_a_wall():
    sym = arena_symmetry()
    rng = np.random.default_rng(3)
    xy = rng.uniform(-HALF, HALF, (1500, 2))
    xy = np.where(rng.random(xy.shape) < 0.5, np.round(xy), xy)
    xy = xy[~inside_wall(xy, WALLS)]
    for _ in range(6):
        a = rng.uniform(-1.5, 1.5, xy.shape)
        nxt = point_mass_move(xy, a, WALLS)
        for g in sym.group:
            moved = point_mass_move(sym.act_state(g, xy), sym.act_action(g, a), WALLS)
            np.testing.assert_array_equal(moved, sym.act_state(g, nxt))
        assert not inside_wall(nxt, WALLS).any()
        xy = nxt


@pytest.fixture(scope="module")
def references():
    return reference_coverage("maze-round", draws=4)


def test_random_actions_cover_under_5_percent_of_the_free_cells(references):
    r = references["random"]
    assert r["free_cells"] == 6544
    assert r["free_frac_mean"] + r["free_frac_std"] < 0.05  # 3.5 ± 0.4 % over 10 draws


def test_straight_lines_cover_under_15_percent_and_reach_no_dead_end(references):
    s = references["straight-line"]
    assert s["free_frac_mean"] + 2 * s["free_frac_std"] < 0.15  # 2.0 ± 0.1 % over 10 draws
    assert s["dead_ends_mean"] == 0 and s["dead_ends_total"] == 128


def test_scripted_skills_stay_in_the_horizon_cover_90_percent_and_reach_every_dead_end():
    waypoints = ROUND_LAYOUT.scripted_waypoints
    assert len(waypoints) == 152
    for w in waypoints:
        steps = np.diff(w, axis=0)
        assert np.all(np.count_nonzero(steps, axis=1) == 1)
        assert np.abs(w[0]).max() + np.abs(steps).max(axis=1).sum() <= EPISODE_STEPS
    s = scripted_coverage("maze-round")
    assert s["free_frac_mean"] >= 0.9
    assert s["dead_ends_mean"] == s["dead_ends_total"] == 128
