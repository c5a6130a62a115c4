"""A point mass in a C4-symmetric maze: a cheap benchmark for skill discovery on a CPU.

The map (1 unit = one coverage cell), inside the outer wall |x|, |y| ≤ 20:

    * a hub [-4, 4]² around the start at the origin,
    * four spokes of width 4 and length 12 leading out of the hub; the +x spoke is y ∈ [-1, 3], the
      others are its quarter turns, so each spoke is shifted by one unit to its left and the maze is
      chiral (C4 is a symmetry, the mirrors of D4 are not),
    * a ring corridor of width 4 along the outer wall, 16 ≤ max(|x|, |y|) ≤ 20, joining the spokes.

It has 832 free cells: 64 in the hub, 192 in the spokes, 576 in the ring. An action is a velocity
in [-1, 1]², and one step moves the point by that much, so a directed skill reaches the ring in
16 steps and any cell in about 35 of the 100. A uniformly random policy diffuses with a standard
deviation of only √(T/3) ≈ 5.8 per axis after T = 100 steps: 48 random episodes (METRA's evaluation
protocol) cover about 186 cells (161-215 over 20 seeds; `random_policy_coverage`) and only 1.4 % of
random episodes ever reach the ring, while 48 scripted skills that follow a spoke and then the ring
cover 815. State coverage thus separates directed skills from noise, with room to rank methods.

Walls are closed axis-aligned boxes with integer corners, and the point may touch but never enter
their interiors. A step moves along the commanded displacement until the first contact, then slides
along the wall with the blocked component dropped (at most two contacts per step, one per axis).
Both axes are resolved from the same swept segment, with ties blocking both, so the dynamics commute
exactly with every quarter turn (x, y) → (-y, x): negation and the swap of x and y are exact in
floating point, and the box set maps onto itself.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from gisd.envs.spec import EnvSpec, register
from gisd.envs.symmetry import Symmetry
from gisd.groups import CyclicGroup, signed_permutation_representation

HALF_WIDTH = 20.0
"""The outer wall is at |x| = 20 and |y| = 20."""
HUB = 4.0
"""The hub is the square [-HUB, HUB]²."""
RING = 16.0
"""The ring corridor is RING ≤ max(|x|, |y|) ≤ HALF_WIDTH."""
SPOKE = (-1.0, 3.0)
"""The lateral extent (in y) of the +x spoke; it is off-centre, which makes the maze chiral."""
MAX_SPEED = 1.0
"""Each action component is clipped to [-1, 1] and moves the point by up to MAX_SPEED units per step."""
START_NOISE = 0.1
"""Initial position: uniform in [-START_NOISE, START_NOISE]², a square, so a C4-invariant distribution."""
EPISODE_STEPS = 100
"""The fixed horizon; episodes never terminate."""


def _quarter_turn(box: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """The box [x0, x1] × [y0, y1] rotated by +90°: (x, y) → (-y, x)."""
    x0, x1, y0, y1 = box
    return (-y1, -y0, x0, x1)


def box_orbit(box: tuple[float, float, float, float]) -> list[tuple[float, float, float, float]]:
    """The box and its three quarter turns."""
    out = [box]
    for _ in range(3):
        out.append(_quarter_turn(out[-1]))
    return out


def _wall_boxes() -> np.ndarray:
    lo, hi = SPOKE
    # The block between the +x spoke (y ∈ [lo, hi]) and the +y spoke (its quarter turn, x ∈ [-hi, -lo]),
    # as two overlapping boxes forming an L around the hub's corner, and a slab of the outer wall; the
    # other three quarters are their quarter turns. Boxes that touch must overlap: a face shared by two
    # boxes lies in neither box's interior, and a point could slide along it into the wall.
    quarter = [
        (HUB, RING, hi, RING),
        (-lo, RING, HUB, RING),
        (HALF_WIDTH, HALF_WIDTH + 10.0, -HALF_WIDTH - 10.0, HALF_WIDTH + 10.0),
    ]
    return np.array([b for box in quarter for b in box_orbit(box)], dtype=np.float64)


WALLS = _wall_boxes()
"""Wall boxes, one per row as (x0, x1, y0, y1); the set is closed under quarter turns."""


def _corners(walls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The low (x0, y0) and high (x1, y1) corners of wall boxes (W, 4), as (W, 2) views."""
    return walls[:, 0::2], walls[:, 1::2]


def free_cells(walls: np.ndarray = WALLS, half_width: float = HALF_WIDTH) -> np.ndarray:
    """The 1×1 cells of [-half_width, half_width]² outside the walls, as integer (floor(x), floor(y)) rows, in row-major order."""
    k = np.arange(-int(half_width), int(half_width))
    cx, cy = np.meshgrid(k, k, indexing="ij")
    cells = np.stack([cx.ravel(), cy.ravel()], axis=1)
    return cells[~inside_wall(cells + 0.5, walls)]


def inside_wall(xy: np.ndarray, walls: np.ndarray = WALLS) -> np.ndarray:
    """Whether each point (..., 2) lies in the interior of a wall (touching a wall is allowed)."""
    lo, hi = _corners(walls)
    p = np.asarray(xy, dtype=np.float64)[..., None, :]
    return np.any(np.all((lo < p) & (p < hi), axis=-1), axis=-1)


def _first_contact(
    p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the segments p → p + d (N, 2) first enter the interior of a wall with corners lo, hi (W, 2).

    Returns the fraction t ∈ [0, 1] of the segment travelled before contact (1 without contact), the
    axes blocked there (N, 2) and the coordinates of the wall faces met (N, 2; meaningful where blocked).
    """
    P, D = p[:, None, :], d[:, None, :]
    moving = D != 0
    toward = D > 0
    near_face = np.where(toward, lo, hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_near = (near_face - P) / D
        t_far = (np.where(toward, hi, lo) - P) / D
    in_slab = (lo < P) & (P < hi)
    t_near = np.where(moving, t_near, np.where(in_slab, -np.inf, np.inf))
    t_far = np.where(moving, t_far, np.where(in_slab, np.inf, -np.inf))
    enter, leave = t_near.max(axis=-1), t_far.min(axis=-1)  # (N, W): the open interval inside each box
    # enter = -inf: a point that does not move and is inside the box, which only rounding can cause
    hits = (enter < leave) & (enter < 1.0) & (leave > 0.0) & (enter > -np.inf)
    # A contact at t < 0 can only come from rounding (the point is never inside a wall): treat it as t = 0.
    t_box = np.where(hits, np.maximum(enter, 0.0), np.inf)
    t = np.minimum(t_box.min(axis=-1), 1.0)
    first = hits & (t_box == t[:, None])
    normal = first[..., None] & (t_near == enter[..., None])  # (N, W, 2): ties block both axes
    blocked = normal.any(axis=1)
    face = np.where(normal, near_face, -np.inf).max(axis=1)  # only one face per axis can be met first
    return t, blocked, face


def _push_out(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Move points that rounding left a few ulps inside a wall onto its nearest face (ties: both axes)."""
    inside = np.all((lo < p[:, None, :]) & (p[:, None, :] < hi), axis=-1)  # (N, W)
    if not inside.any():
        return p
    to_lo, to_hi = p[:, None, :] - lo, hi - p[:, None, :]
    depth = np.minimum(to_lo, to_hi)
    face = np.where(to_lo < to_hi, lo, np.where(to_hi < to_lo, hi, p[:, None, :]))
    shallow = inside[..., None] & (depth == depth.min(axis=-1, keepdims=True))
    out = p.copy()
    rows, boxes, axes = np.nonzero(shallow)
    out[rows, axes] = face[rows, boxes, axes]
    return out


def point_mass_move(xy: np.ndarray, action: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """One step of N point masses (N, 2) among wall boxes (W, 4): the velocity clipped to [-1, 1]², walls slid along.

    Raises ValueError on NaN or infinite actions.
    """
    action = np.asarray(action, dtype=np.float64)
    if action.shape != np.shape(xy):
        raise ValueError(f"point-mass actions must have shape {np.shape(xy)}, got {action.shape}")
    if not np.all(np.isfinite(action)):
        raise ValueError(f"point-mass action contains NaN or infinite values: {action.tolist()}")
    lo, hi = _corners(walls)
    p = np.array(xy, dtype=np.float64)
    d = np.clip(action, -1.0, 1.0) * MAX_SPEED
    # Each contact blocks one axis for the rest of the step, so two sweeps finish every step.
    for _ in range(2):
        t, blocked, face = _first_contact(p, d, lo, hi)
        p = np.where(blocked, face, p + t[:, None] * d)
        d = np.where(blocked, 0.0, d * (1.0 - t)[:, None])
    return _push_out(p, lo, hi)


def arena_move(xy: np.ndarray, action: np.ndarray) -> np.ndarray:
    """One step of N point masses (N, 2) in the arena under actions (N, 2); see `point_mass_move`."""
    return point_mass_move(xy, action, WALLS)


def initial_positions(rng: np.random.Generator, n: int) -> np.ndarray:
    """N start positions, uniform in the square [-START_NOISE, START_NOISE]² (C4-invariant)."""
    return rng.uniform(-START_NOISE, START_NOISE, size=(n, 2))


def arena_symmetry() -> Symmetry:
    """C4 acting by quarter turns on the position, the observation and the action alike."""
    C4 = CyclicGroup(4)
    # (x, y) → (-y, x): coordinate 0 moves to 1, coordinate 1 moves to 0 with a minus sign.
    rot = signed_permutation_representation(C4, [([1, 0], [1, -1])], name="quarter_turn")
    return Symmetry(C4, action_rep=rot, state_rep=rot, obs_rep=rot, skill_irreps="rot1", xy_rep=rot)


def cell_coverage(xy: np.ndarray, walls: np.ndarray = WALLS) -> int:
    """The number of distinct free 1×1 cells (floor(x), floor(y)) among positions (..., 2).

    A point resting on a wall face whose wall lies on its positive side floors into the wall's cell;
    such cells are not free and are not counted.
    """
    cells = np.unique(np.floor(np.asarray(xy).reshape(-1, 2)).astype(np.int64), axis=0)
    return int(np.count_nonzero(~inside_wall(cells + 0.5, walls)))


def random_policy_coverage(num_trajectories: int = 48, steps: int = EPISODE_STEPS, seed: int = 0) -> int:
    """Cells covered by `num_trajectories` episodes of uniformly random actions: the floor a skill method must beat.

    48 trajectories is METRA's evaluation protocol; compare with `len(free_cells())` (832).
    """
    rng = np.random.default_rng(seed)
    xy = initial_positions(rng, num_trajectories)
    visited = [xy]
    for _ in range(steps):
        xy = arena_move(xy, rng.uniform(-1.0, 1.0, size=xy.shape))
        visited.append(xy)
    return cell_coverage(np.stack(visited))


class PlanarArenaEnv(gym.Env):
    """The arena as a Gymnasium environment: observation and info["xy"] are the position (x, y).

    The reward is 0 (skill discovery brings its own); the horizon comes from the registration
    (`EPISODE_STEPS`), and the environment itself never terminates. Another layout of walls is a subclass
    that sets `half_width`, `coverage_region` and `walls` (`gisd.envs.maze`).
    """

    metadata = {"render_modes": []}
    half_width = HALF_WIDTH
    """The outer wall is at |x| = |y| = half_width."""
    coverage_region = (-HALF_WIDTH, HALF_WIDTH, -HALF_WIDTH, HALF_WIDTH)
    """The square inside the outer wall (1,600 cells, of which 832 are free)."""
    walls = WALLS
    """(xmin, xmax, ymin, ymax) boxes: what the point collides with, and what plots draw."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-self.half_width, self.half_width, shape=(2,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.symmetry = arena_symmetry()
        self._xy = np.zeros(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._xy = initial_positions(self.np_random, 1)[0]
        return self._xy.copy(), {"xy": self._xy.copy()}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,):
            raise ValueError(f"point-mass action must have shape (2,), got {action.shape}")
        self._xy = point_mass_move(self._xy[None], action[None], self.walls)[0]
        return self._xy.copy(), 0.0, False, False, {"xy": self._xy.copy()}

    def get_state(self) -> np.ndarray:
        return self._xy.copy()

    def set_state(self, state: np.ndarray) -> np.ndarray:
        self._xy = check_point_state(state, (2,), self.walls, self.half_width)
        return self._xy.copy()


def check_point_state(
    state: np.ndarray, shape: tuple[int, ...], walls: np.ndarray = WALLS, half_width: float = HALF_WIDTH
) -> np.ndarray:
    """The state as a float64 array, after checking its shape and that every point is inside the outer wall, not in a wall."""
    xy = np.array(state, dtype=np.float64)
    if xy.shape != shape:
        raise ValueError(f"point-mass state must have shape {shape}, got {xy.shape}")
    if not np.all(np.isfinite(xy)) or np.any(np.abs(xy) > half_width):
        raise ValueError(
            f"point-mass state must be finite and inside [-{half_width:g}, {half_width:g}]², got {xy.tolist()}"
        )
    if np.any(inside_wall(xy, walls)):
        raise ValueError(f"point-mass state lies inside a wall: {xy.tolist()}")
    return xy


# The arena is the laptop-sized benchmark: small networks and a higher update ratio learn in minutes. With
# METRA's policy heads at 0.1 of their xavier draw, METRA's init learns faster here than nn.Linear's, which
# the arena used while the heads started at full scale (docs/results/arena-init/: 20k steps, seeds 0 and 1,
# METRA 258 and 348 cells against 226 and 230, GISD 366 and 334 against 211 and 213; random actions ~184).
ARENA_SPEC = register(
    EnvSpec(
        name="arena",
        id="gisd/PlanarArena-v0",
        entry_point="gisd.envs.arena:PlanarArenaEnv",
        horizon=EPISODE_STEPS,
        preset=dict(
            hidden=(128, 128),
            lr=1e-3,
            num_envs=8,
            grad_steps=50,
            learning_starts=1_600,
            buffer_size=200_000,
            steps=40_000,
            eval_every=5,
            checkpoint_every=10,
            partial_free_hidden=(64, 64),
        ),
        gisd=dict(policy="equivariant", irreps="rot1"),
        vector="gisd.envs.vector:ArenaVectorEnv",
        coverage_region=PlanarArenaEnv.coverage_region,
        walls=PlanarArenaEnv.walls,
    )
)
