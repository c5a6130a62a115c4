"""MazeGoal: drive the maze's point mass from the hub to one of its 32 dead ends, a downstream task for skills
learnt in the maze (`gisd.envs.maze`).

At reset the goal is one dead end's centre, uniform over the 32 (8 per quadrant, a C4 orbit of each). The
observation is (x, y, goal x, goal y), on which a quarter turn acts on both pairs alike; the state is the same
four numbers. The reward of a step is its progress along the corridors, D(s) − D(s′) with D the walking
distance to the goal in cells (breadth-first over the free cells, 4-neighbour moves), plus 1 for a step that
ends in the goal's dead end (its 3 × 3 square). D is invariant under the quarter turns, since the free cells
are: a point on the edge between cells takes the smallest D of the cells whose closed squares hold it, so that
a point resting on a wall face (integer coordinates) gets the same D as its turned image. The return of an
episode is the distance covered towards the goal, plus the steps spent at it.
"""

from __future__ import annotations

from collections import deque
from functools import cache

import gymnasium as gym
import numpy as np

from gisd.envs.arena import check_point_state, initial_positions, point_mass_move
from gisd.envs.maze import DEAD_ENDS, EPISODE_STEPS, HALF_WIDTH, WALLS, BranchingMazeEnv
from gisd.envs.spec import EnvSpec, register
from gisd.envs.symmetry import Symmetry
from gisd.groups import CyclicGroup, signed_permutation_representation

GOALS = np.stack([(DEAD_ENDS[:, 0] + DEAD_ENDS[:, 1]) / 2, (DEAD_ENDS[:, 2] + DEAD_ENDS[:, 3]) / 2], axis=1)
"""The 32 dead ends' centres (32, 2), the goals."""
GOAL_HALF_SIDE = 1.5
"""A step ends at the goal inside its dead end's square: |x − gx| ≤ 1.5 and |y − gy| ≤ 1.5."""
_LOW = -int(HALF_WIDTH)
_SIZE = 2 * int(HALF_WIDTH)


def _free_cells() -> np.ndarray:
    """(size, size) booleans: cell (i, j), the square [i + low, i + low + 1) × [j + low, j + low + 1), is free."""
    centres = np.arange(_SIZE) + _LOW + 0.5
    x, y = np.meshgrid(centres, centres, indexing="ij")
    lo, hi = WALLS[:, [0, 2]], WALLS[:, [1, 3]]
    p = np.stack([x.ravel(), y.ravel()], axis=1)[:, None, :]
    inside = ((p > lo) & (p < hi)).all(-1).any(-1)
    return ~inside.reshape(_SIZE, _SIZE)


@cache
def walking_distances() -> np.ndarray:
    """(32, size, size): the walking distance in cells from every free cell to each goal's dead end (inf for
    walls), by breadth-first search over 4-neighbour moves between free cells."""
    free = _free_cells()
    out = np.full((len(GOALS), _SIZE, _SIZE), np.inf)
    for k, (x0, x1, y0, y1) in enumerate(DEAD_ENDS.astype(int)):
        dist = out[k]
        queue = deque()
        for i in range(x0 - _LOW, x1 - _LOW):
            for j in range(y0 - _LOW, y1 - _LOW):
                dist[i, j] = 0
                queue.append((i, j))
        while queue:
            i, j = queue.popleft()
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if 0 <= a < _SIZE and 0 <= b < _SIZE and free[a, b] and dist[a, b] == np.inf:
                    dist[a, b] = dist[i, j] + 1
                    queue.append((a, b))
    return out


def goal_index(goal: np.ndarray) -> int:
    """Which of the 32 goals `goal` is; ValueError if none."""
    hits = np.flatnonzero(np.abs(GOALS - goal).max(axis=1) < 1e-9)
    if hits.size != 1:
        raise ValueError(f"{np.asarray(goal).tolist()} is not the centre of one of the maze's dead ends")
    return int(hits[0])


def distance_to_goal(xy: np.ndarray, goal: int) -> float:
    """D(xy): the smallest walking distance of the free cells whose closed squares hold the point."""
    cells = []
    for v in xy:
        f = int(np.floor(v)) - _LOW
        cells.append({f - 1, f} if float(v).is_integer() else {f})
    table = walking_distances()[goal]
    return min(float(table[i, j]) for i in cells[0] for j in cells[1] if 0 <= i < _SIZE and 0 <= j < _SIZE)


def maze_goal_symmetry() -> Symmetry:
    """C4 turning the position and the goal alike: (x, y, gx, gy) → (−y, x, −gy, gx)."""
    C4 = CyclicGroup(4)
    rot = signed_permutation_representation(C4, [([1, 0], [1, -1])], name="quarter_turn")
    both = signed_permutation_representation(C4, [([1, 0, 3, 2], [1, -1, 1, -1])], name="quarter_turn ⊕ quarter_turn")
    return Symmetry(C4, action_rep=rot, state_rep=both, obs_rep=both, skill_irreps="rot1", xy_rep=rot)


class MazeGoalEnv(BranchingMazeEnv):
    """The maze with one goal: observation and state (x, y, goal x, goal y), reward the progress towards it."""

    def __init__(self):
        super().__init__()
        bound = self.half_width
        self.observation_space = gym.spaces.Box(-bound, bound, shape=(4,), dtype=np.float64)
        self.symmetry = maze_goal_symmetry()
        self.goal = GOALS[0].copy()
        self._goal = 0

    @property
    def xy(self) -> np.ndarray:
        return self._xy.copy()

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._xy, self.goal])

    def _info(self) -> dict:
        return {"xy": self._xy.copy(), "goal": self.goal.copy(), "at_goal": self._at_goal()}

    def _at_goal(self) -> bool:
        return bool(np.abs(self._xy - self.goal).max() <= GOAL_HALF_SIDE)

    def set_goal(self, goal: np.ndarray) -> None:
        self._goal = goal_index(np.asarray(goal, dtype=np.float64))
        self.goal = GOALS[self._goal].copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        gym.Env.reset(self, seed=seed)
        self._xy = initial_positions(self.np_random, 1)[0]
        self.set_goal(GOALS[int(self.np_random.integers(len(GOALS)))])
        return self._obs(), self._info()

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,):
            raise ValueError(f"point-mass action must have shape (2,), got {action.shape}")
        before = distance_to_goal(self._xy, self._goal)
        self._xy = point_mass_move(self._xy[None], action[None], self.walls)[0]
        reward = before - distance_to_goal(self._xy, self._goal) + float(self._at_goal())
        return self._obs(), reward, False, False, self._info()

    def get_state(self) -> np.ndarray:
        return self._obs()

    def set_state(self, state: np.ndarray) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (4,):
            raise ValueError(f"a MazeGoal state is (x, y, goal x, goal y), got shape {state.shape}")
        self._xy = check_point_state(state[:2], (2,), self.walls, self.half_width)
        self.set_goal(state[2:])
        return self._obs()


register(
    EnvSpec(
        name="maze-goal",
        id="gisd/MazeGoal-v0",
        entry_point="gisd.envs.maze_goal:MazeGoalEnv",
        horizon=EPISODE_STEPS,
        coverage_region=BranchingMazeEnv.coverage_region,
        walls=BranchingMazeEnv.walls,
        dead_ends=BranchingMazeEnv.dead_ends,
        scripted_waypoints=BranchingMazeEnv.scripted_waypoints,
    )
)
