"""The planar arena: an exactly C4-symmetric maze whose walls are never crossed, hard for a random policy."""

import itertools

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gisd.envs import make, spec_of
from gisd.envs.arena import (
    EPISODE_STEPS,
    HALF_WIDTH,
    WALLS,
    PlanarArenaEnv,
    arena_move,
    arena_symmetry,
    cell_coverage,
    free_cells,
    inside_wall,
    random_policy_coverage,
)
from gisd.envs.checker import check_symmetry

SYM = arena_symmetry()


def wall_adjacent_states() -> np.ndarray:
    """Every wall corner and points along every face, on it and just off it, that lie outside the walls."""
    pts = []
    for x0, x1, y0, y1 in WALLS:
        xs = np.clip([x0, x1, (x0 + x1) / 2, x0 + 0.25, x1 - 0.25], -HALF_WIDTH, HALF_WIDTH)
        ys = np.clip([y0, y1, (y0 + y1) / 2, y0 + 0.25, y1 - 0.25], -HALF_WIDTH, HALF_WIDTH)
        for x, y in itertools.product(xs, ys):
            for dx, dy in itertools.product((-0.5, -1e-9, 0.0, 1e-9, 0.5), repeat=2):
                pts.append((x + dx, y + dy))
    pts = np.unique(np.clip(pts, -HALF_WIDTH, HALF_WIDTH), axis=0)
    return pts[~inside_wall(pts)]


def probe_actions() -> np.ndarray:
    """Axis-aligned, exactly diagonal, generic and out-of-bounds velocities."""
    vals = (-1.5, -1.0, -0.7, -0.25, 0.0, 0.25, 0.7, 1.0, 1.5)
    return np.array(list(itertools.product(vals, repeat=2)))


def test_the_map_is_invariant_under_quarter_turns():
    cells = {tuple(c) for c in free_cells()}
    assert len(cells) == 832  # hub 64 + spokes 4 · 48 + ring 576
    # the cell [i, i+1) × [j, j+1) turns into [-j-1, -j) × [i, i+1)
    assert {(-j - 1, i) for i, j in cells} == cells
    boxes = {tuple(b) for b in WALLS}
    assert {(-y1, -y0, x0, x1) for x0, x1, y0, y1 in boxes} == boxes


def test_one_step_commutes_with_every_quarter_turn_near_walls_and_corners():
    states, actions = wall_adjacent_states(), probe_actions()
    s = np.repeat(states, len(actions), axis=0)
    a = np.tile(actions, (len(states), 1))
    assert len(s) > 50_000
    nxt = arena_move(s, a)
    for g in SYM.group:
        moved = arena_move(SYM.act_state(g, s), SYM.act_action(g, a))
        np.testing.assert_array_equal(moved, SYM.act_state(g, nxt), err_msg=f"element {g!r}")


def test_the_checker_finds_the_declared_symmetry_exact():
    report = check_symmetry(make("arena"), samples=100, tol=0.0, reset_samples=400)
    assert report.ok, report.format()


def test_the_maze_is_chiral_so_no_mirror_is_a_symmetry():
    cells = {tuple(c) for c in free_cells()}
    # the mirror y → -y sends the cell [i, i+1) × [j, j+1) to [i, i+1) × [-j-1, -j); its products with the
    # quarter turns are the other three mirrors of D4
    mirrored = {(i, -j - 1) for i, j in cells}
    for _ in range(4):
        assert mirrored != cells
        mirrored = {(-j - 1, i) for i, j in mirrored}


def test_walls_are_never_entered():
    rng = np.random.default_rng(0)
    lo = rng.uniform(-HALF_WIDTH, HALF_WIDTH, (4000, 2))
    xy = np.where(rng.random(lo.shape) < 0.5, np.round(lo), lo)  # many starts exactly on faces and corners
    xy = xy[~inside_wall(xy)]
    for _ in range(100):
        a = rng.uniform(-1.5, 1.5, xy.shape)
        a = np.where(rng.random(a.shape) < 0.3, np.round(a * 2) / 2, a)
        xy = arena_move(xy, a)
        assert not inside_wall(xy).any()
        assert np.abs(xy).max() <= HALF_WIDTH
    # No wall can be jumped over: every wall is thicker than the longest step, the diagonal √2.
    thickness = np.minimum(WALLS[:, 1] - WALLS[:, 0], WALLS[:, 3] - WALLS[:, 2])
    assert thickness.min() > np.sqrt(2)


def test_a_point_rounding_left_inside_a_wall_is_put_back_on_its_face():
    just_inside = np.array(
        [[np.nextafter(4.0, 5.0), 3.5], [-3.5, np.nextafter(-4.0, -5.0)]]
    )  # an ulp into R1, its turn
    np.testing.assert_array_equal(arena_move(just_inside, np.zeros((2, 2))), [[4.0, 3.5], [-3.5, -4.0]])


def test_touching_boxes_leave_no_seam_to_slide_into():
    """A point of the walls' union whose neighbourhood is all wall is inside some box's interior."""
    k = np.arange(-22, 22.01, 0.5)
    pts = np.stack(np.meshgrid(k, k), axis=-1).reshape(-1, 2)

    def in_closed_walls(q):
        q = q[:, None, :]
        return np.any(np.all((WALLS[:, [0, 2]] <= q) & (q <= WALLS[:, [1, 3]]), axis=-1), axis=-1)

    interior = np.all([in_closed_walls(pts + d) for d in itertools.product((-0.01, 0, 0.01), repeat=2)], axis=0)
    np.testing.assert_array_equal(inside_wall(pts), interior)


@pytest.mark.parametrize(
    "start, action, end",
    [
        ((3.5, 0.0), (1.0, 0.0), (4.5, 0.0)),  # into the +x spoke: free
        ((3.5, 3.5), (1.0, 0.0), (4.0, 3.5)),  # head-on into a wall: stops on its face
        ((3.5, 3.5), (1.0, 0.2), (4.0, 3.7)),  # at an angle: slides along the face
        ((3.6, 3.6), (1.0, 1.0), (4.0, 4.0)),  # into the hub's concave corner: stops there
        ((4.0, 4.0), (0.0, 1.0), (4.0, 4.0)),  # up the line where two wall boxes meet: blocked
        ((3.0, 2.0), (1.0, 1.0), (4.0, 3.0)),  # exactly onto a convex corner: stops on it
        ((15.2, 2.5), (1.0, 1.0), (16.2, 3.0)),  # out of a spoke into the ring, sliding past a corner
        ((15.5, 2.5), (1.0, 1.0), (16.5, 3.5)),  # grazing a convex corner: no contact
        ((19.5, 19.5), (1.0, 1.0), (20.0, 20.0)),  # the outer corner
        ((19.0, 10.0), (5.0, -3.0), (20.0, 9.0)),  # out-of-bounds velocity: clipped to [-1, 1]²
    ],
)
def test_contacts(start, action, end):
    np.testing.assert_array_equal(arena_move(np.array([start]), np.array([action]))[0], end)


def test_random_policy_covers_a_fraction_of_what_navigation_reaches():
    cells = len(free_cells())
    random = [random_policy_coverage(seed=s) for s in range(3)]
    assert max(random) < 0.3 * cells
    # 48 scripted skills: out along a spoke, then around the ring (12 variants, turned to each spoke)
    trajectories = []
    for g in SYM.group:
        for j in range(12):
            lane, ring, turn = (-0.5, 0.5, 1.5, 2.5)[j % 4], 16.5 + (j // 4 + j) % 4, 1 if j % 2 == 0 else -1
            waypoints = [
                SYM.act_state(g, np.array(w))
                for w in [(3.5, lane), (ring, lane), (ring, turn * ring), (-ring, turn * ring)]
            ]
            p, k, path = np.zeros(2), 0, [np.zeros(2)]
            for _ in range(EPISODE_STEPS):
                if k < len(waypoints) - 1 and np.abs(waypoints[k] - p).max() < 0.05:
                    k += 1
                p = arena_move(p[None], np.clip(waypoints[k] - p, -1, 1)[None])[0]
                path.append(p)
            trajectories.append(np.stack(path))
    assert cell_coverage(np.stack(trajectories)) > 0.9 * cells


def test_cell_coverage_counts_free_cells_only():
    # (4.0, 3.5) rests on a wall face; it floors into the wall's cell (4, 3), which is not counted
    assert cell_coverage(np.array([[0.5, 0.5], [0.7, 0.2], [4.0, 3.5], [-19.5, 19.5]])) == 2


def test_gymnasium_api():
    check_env(PlanarArenaEnv(), skip_render_check=True)
    env = make("arena")
    assert env.spec.max_episode_steps == EPISODE_STEPS == spec_of("arena").horizon
    obs, info = env.reset(seed=0)
    assert np.abs(obs).max() <= 0.1 and np.array_equal(obs, info["xy"])
    clipped, _, _, _, _ = env.step(np.array([5.0, -3.0]))
    env.unwrapped.set_state(obs)
    np.testing.assert_array_equal(clipped, env.step(np.array([1.0, -1.0]))[0])
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(ValueError, match="NaN or infinite"):
            env.step(np.array(bad))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


def test_state_round_trip_and_invalid_states():
    env = PlanarArenaEnv()
    env.reset(seed=1)
    s = np.array([17.25, -3.5])
    np.testing.assert_array_equal(env.set_state(s), s)
    np.testing.assert_array_equal(env.get_state(), s)
    with pytest.raises(ValueError, match="inside a wall"):
        env.set_state(np.array([10.0, 10.0]))
    with pytest.raises(ValueError, match="inside"):
        env.set_state(np.array([25.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        env.set_state(np.zeros(3))


def test_seeds_reproduce_episodes():
    def episode(seed):
        env = make("arena")
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        out = [obs]
        for _ in range(20):
            out.append(env.step(rng.uniform(-1, 1, 2))[0])
        return np.stack(out)

    np.testing.assert_array_equal(episode(3), episode(3))
    assert not np.array_equal(episode(3), episode(4))
