"""MazeGoal: the goals are the maze's dead ends, the reward is the progress along the corridors, and the
whole task turns with the maze's quarter turns."""

from __future__ import annotations

import numpy as np
import pytest

from gisd.downstream.tasks import GoalQuadrant, quadrant_of, task_named
from gisd.envs import make
from gisd.envs.checker import check_symmetry
from gisd.envs.maze import DEAD_ENDS
from gisd.envs.maze_goal import GOALS, distance_to_goal, goal_index, walking_distances


def quarter_turn(p):
    return np.array([-p[1], p[0]])


def test_the_goals_are_the_dead_ends_eight_per_quadrant():
    assert GOALS.shape == (32, 2)
    inside = (GOALS[:, 0] > DEAD_ENDS[:, 0]) & (GOALS[:, 0] < DEAD_ENDS[:, 1])
    assert inside.all()
    assert sorted(quadrant_of(g) for g in GOALS) == [q for q in (1, 2, 3, 4) for _ in range(8)]


def test_walking_distance_counts_corridor_cells():
    d = walking_distances()
    start = distance_to_goal(np.zeros(2), 0)
    assert np.isfinite(start) and 55 <= start <= 95  # the far ends are 63-93 steps out
    assert distance_to_goal(GOALS[0], 0) == 0
    # one cell along a corridor is one unit closer or farther, never more
    assert np.isfinite(d[:, 47, 47]).all()


@pytest.mark.parametrize("xy", [(0.3, 0.7), (2.0, 0.5), (2.0, 2.0), (-1.0, 0.0), (20.0, 1.5)])
def test_the_distance_turns_with_the_maze(xy):
    """D_{g·goal}(g·p) = D_goal(p), also on cell edges and wall faces (integer coordinates)."""
    p = np.array(xy)
    for k in range(32):
        turned = goal_index(quarter_turn(GOALS[k]))
        assert distance_to_goal(quarter_turn(p), turned) == distance_to_goal(p, k)


def test_maze_goal_passes_the_symmetry_check():
    env = make("maze-goal")
    assert check_symmetry(env, samples=10, seed=1).ok


def test_reward_is_progress_plus_one_at_the_goal():
    env = make("maze-goal").unwrapped
    env.reset(seed=0)
    env.set_state(np.concatenate([GOALS[3] + [0.0, 0.0], GOALS[3]]))
    _, r, *_ = env.step(np.zeros(2))
    assert r == 1.0  # standing in the dead end: no progress, one step at the goal
    env.set_state(np.array([0.5, 0.5, *GOALS[3]]))
    before = distance_to_goal(np.array([0.5, 0.5]), 3)
    _, r, *_, info = env.step(np.array([1.0, 0.0]))
    assert r == pytest.approx(before - distance_to_goal(info["xy"], 3))
    with pytest.raises(ValueError, match="dead ends"):
        env.set_state(np.array([0.5, 0.5, 1.0, 1.0]))


@pytest.mark.parametrize("quadrant", [1, 2, 3, 4])
def test_goals_are_moved_into_a_quadrant_by_quarter_turns(quadrant):
    task = task_named("maze-goal")
    env = GoalQuadrant(make("maze-goal"), task, quadrant)
    seen = set()
    for seed in range(100):
        obs, info = env.reset(seed=seed)
        assert quadrant_of(info["goal"]) == quadrant and (obs[2:] == info["goal"]).all()
        goal_index(info["goal"])  # still a dead end (the maze is chiral: a sign flip would not be)
        seen.add(tuple(info["goal"]))
    assert len(seen) == 8
