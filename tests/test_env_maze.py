"""The branching maze: exactly C4-symmetric and chiral, walls never entered, and coverage that separates
directed, branching skills from random actions and from straight lines."""

import itertools
from collections import deque

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gisd.envs import make, spec_of
from gisd.envs.arena import arena_symmetry, free_cells, inside_wall, point_mass_move
from gisd.envs.checker import check_symmetry
from gisd.envs.maze import (
    DEAD_ENDS,
    EPISODE_STEPS,
    HALF_WIDTH,
    LEAVES,
    TREE,
    WALLS,
    BranchingMazeEnv,
    parse_tree,
    scripted_waypoints,
)
from gisd.envs.vector import ArenaVectorEnv, make_vector
from gisd.evaluation.baselines import reference_coverage, scripted_coverage
from gisd.evaluation.coverage import dead_ends_reached

SYM = arena_symmetry()
FREE = {tuple(c) for c in free_cells(WALLS, HALF_WIDTH)}


def turned(cells: set) -> set:
    """The cell [i, i+1) × [j, j+1) turned by a quarter turn: [-j-1, -j) × [i, i+1)."""
    return {(-j - 1, i) for i, j in cells}


def test_the_map_is_invariant_under_quarter_turns():
    assert len(FREE) == 5404  # 4 quadrants × (90 nodes × 9 + 89 corridors × 6 + 3 at the hub's exit) + the hub's 16
    assert turned(FREE) == FREE
    boxes = {tuple(b) for b in WALLS}
    assert {(-y1, -y0, x0, x1) for x0, x1, y0, y1 in boxes} == boxes
    dead_ends = {tuple(b) for b in DEAD_ENDS}
    assert len(dead_ends) == 32 and {(-y1, -y0, x0, x1) for x0, x1, y0, y1 in dead_ends} == dead_ends


def test_the_maze_is_chiral_so_no_mirror_is_a_symmetry():
    mirrored = {(i, -j - 1) for i, j in FREE}  # y -> -y; its products with the quarter turns are D4's other mirrors
    for _ in range(4):
        assert mirrored != FREE
        mirrored = turned(mirrored)


def test_the_drawing_is_a_tree_and_a_drawing_with_a_cycle_is_refused():
    children = parse_tree(TREE)
    assert len(children) == 90 and sum(map(len, children.values())) == 89 and len(LEAVES) == 8
    with pytest.raises(ValueError, match="not a tree"):
        parse_tree("o-o\n| |\no-o")
    with pytest.raises(ValueError, match="not a tree"):
        parse_tree("o o\n|\no-o\n\no")  # a node the root does not reach
    with pytest.raises(ValueError, match="does not join two nodes"):
        parse_tree("o-\n|\no")


@pytest.mark.parametrize("name", ["maze", "maze-traps", "maze-round"])
def test_every_cell_is_reachable_and_every_dead_end_is_well_within_the_horizon(name):
    """Breadth-first over the free cells from the start cell, one cell a step (the point moves 1 per axis)."""
    spec = spec_of(name)
    free = {tuple(c) for c in free_cells(spec.walls, spec.coverage_region[1])}
    dist, queue = {(0, 0): 0}, deque([(0, 0)])
    while queue:
        i, j = queue.popleft()
        for c in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if c in free and c not in dist:
                dist[c] = dist[i, j] + 1
                queue.append(c)
    assert set(dist) == free
    far_ends = [
        max(dist[c] for c in dist if x0 <= c[0] < x1 and y0 <= c[1] < y1)
        for x0, x1, y0, y1 in spec.dead_ends.astype(int)
    ]
    assert max(far_ends) <= 0.6 * EPISODE_STEPS  # the maze: 63 to 93 steps, at full speed with room to spare
    assert spec.horizon == EPISODE_STEPS <= 200


def wall_adjacent_states(rng) -> np.ndarray:
    """Points on and around every wall corner and face that lie outside the walls."""
    pts = []
    for x0, x1, y0, y1 in WALLS:
        xs = np.clip([x0, x1, (x0 + x1) / 2], -HALF_WIDTH, HALF_WIDTH)
        ys = np.clip([y0, y1, (y0 + y1) / 2], -HALF_WIDTH, HALF_WIDTH)
        for x, y in itertools.product(xs, ys):
            for dx, dy in itertools.product((-0.5, -1e-9, 0.0, 1e-9, 0.5), repeat=2):
                pts.append((x + dx, y + dy))
    pts = np.unique(np.clip(pts, -HALF_WIDTH, HALF_WIDTH), axis=0)
    pts = pts[~inside_wall(pts, WALLS)]
    return pts[rng.choice(len(pts), size=min(len(pts), 600), replace=False)]


def test_one_step_commutes_with_every_quarter_turn_near_walls_and_corners():
    rng = np.random.default_rng(0)
    states = wall_adjacent_states(rng)
    vals = (-1.5, -1.0, -0.7, 0.0, 0.25, 1.0, 1.5)  # axis-aligned, exactly diagonal, generic, out of bounds
    actions = np.array(list(itertools.product(vals, repeat=2)))
    s = np.repeat(states, len(actions), axis=0)
    a = np.tile(actions, (len(states), 1))
    assert len(s) > 25_000
    for chunk in np.array_split(np.arange(len(s)), 8):  # (N, walls, 2) temporaries: keep them small
        nxt = point_mass_move(s[chunk], a[chunk], WALLS)
        for g in SYM.group:
            moved = point_mass_move(SYM.act_state(g, s[chunk]), SYM.act_action(g, a[chunk]), WALLS)
            np.testing.assert_array_equal(moved, SYM.act_state(g, nxt), err_msg=f"element {g!r}")


def test_the_checker_finds_the_declared_symmetry_exact():
    report = check_symmetry(make("maze"), samples=100, tol=0.0, reset_samples=400)
    assert report.ok, report.format()


def test_walls_are_never_entered():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-HALF_WIDTH, HALF_WIDTH, (3000, 2))
    xy = np.where(rng.random(xy.shape) < 0.5, np.round(xy), xy)  # many starts exactly on faces and corners
    xy = xy[~inside_wall(xy, WALLS)]
    for _ in range(40):
        a = rng.uniform(-1.5, 1.5, xy.shape)
        a = np.where(rng.random(a.shape) < 0.3, np.round(a * 2) / 2, a)
        xy = point_mass_move(xy, a, WALLS)
        assert not inside_wall(xy, WALLS).any()
        assert np.abs(xy).max() <= HALF_WIDTH
    # No wall can be jumped over: every wall is thicker than the longest step, the diagonal √2.
    thickness = np.minimum(WALLS[:, 1] - WALLS[:, 0], WALLS[:, 3] - WALLS[:, 2])
    assert thickness.min() >= 2 > np.sqrt(2)


def test_touching_boxes_leave_no_seam_to_slide_into():
    """A point of the walls' union whose neighbourhood is all wall is inside some box's interior."""
    k = np.arange(-HALF_WIDTH - 2, HALF_WIDTH + 2.01, 0.5)
    pts = np.stack(np.meshgrid(k, k), axis=-1).reshape(-1, 2)

    def in_closed_walls(q):
        q = q[:, None, :]
        return np.any(np.all((WALLS[:, [0, 2]] <= q) & (q <= WALLS[:, [1, 3]]), axis=-1), axis=-1)

    interior = np.all([in_closed_walls(pts + d) for d in itertools.product((-0.01, 0, 0.01), repeat=2)], axis=0)
    np.testing.assert_array_equal(inside_wall(pts, WALLS), interior)


# ---------------------------------------------------------------------- what coverage tells apart
@pytest.fixture(scope="module")
def references():
    return reference_coverage("maze", draws=4)


def test_random_actions_cover_under_5_percent_of_the_free_cells_and_reach_no_dead_end(references):
    r = references["random"]
    assert r["free_cells"] == 5404
    assert r["free_frac_mean"] + r["free_frac_std"] < 0.05  # 4.0 ± 0.3 % over 10 draws
    assert r["dead_ends_mean"] == 0


def test_straight_line_skills_cover_under_15_percent_and_reach_no_dead_end(references):
    s = references["straight-line"]
    assert s["free_frac_mean"] + 2 * s["free_frac_std"] < 0.15  # 8.6 ± 0.9 % over 10 draws
    assert s["dead_ends_mean"] == 0


def test_scripted_skills_that_follow_the_tree_cover_90_percent_and_reach_every_dead_end():
    waypoints = scripted_waypoints()
    assert len(waypoints) == 48
    # each move is along one axis between cell centres, and the whole route fits the horizon
    for w in waypoints:
        steps = np.diff(w, axis=0)
        assert np.all(np.count_nonzero(steps, axis=1) == 1)
        assert np.all(w % 1 == 0.5)
        assert np.abs(w[0]).max() + np.abs(steps).max(axis=1).sum() <= EPISODE_STEPS
    s = scripted_coverage("maze")
    assert s["free_frac_mean"] >= 0.9  # 99.7 %
    assert s["dead_ends_mean"] == s["dead_ends_total"] == 32


def test_dead_ends_reached_counts_boxes_with_a_visit():
    x0, x1, y0, y1 = DEAD_ENDS[0]
    inside, outside = [(x0 + x1) / 2, (y0 + y1) / 2], [0.0, 0.0]
    assert dead_ends_reached(np.array([[inside, inside, outside]]), DEAD_ENDS) == 1
    assert dead_ends_reached(np.array([outside]), DEAD_ENDS) == 0


# ---------------------------------------------------------------------- the Gymnasium and batch APIs
def test_gymnasium_api_and_the_numpy_batch():
    check_env(BranchingMazeEnv(), skip_render_check=True)
    env = make("maze")
    assert env.spec.max_episode_steps == EPISODE_STEPS
    obs, info = env.reset(seed=0)
    assert np.abs(obs).max() <= 0.1 and np.array_equal(obs, info["xy"])
    with pytest.raises(ValueError, match="inside a wall"):
        env.unwrapped.set_state(np.array([2.5, 10.5]))  # between two quadrants
    venv = make_vector("maze", 3, seed=5)
    assert isinstance(venv, ArenaVectorEnv)
    obs, _ = venv.reset()
    singles = [make("maze").unwrapped for _ in range(3)]
    for e, s in zip(singles, obs):
        e.set_state(s)
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(-1.2, 1.2, (3, 2))
        obs, _ = venv.step(a)
        np.testing.assert_array_equal(obs, np.stack([e.step(ai)[0] for e, ai in zip(singles, a)]))
