"""Reference coverages, drawn as lines beside the trained skills: what skills that learnt nothing reach.

    refs = reference_coverage("maze")     # {"random": {"mean", "std", "frac_mean", …}, "straight-line": {…}}
    refs = reference_coverage("ant")      # {"random": {…}, "constant-action": {…}}
    best = scripted_coverage("maze")      # the maze's own skill set that drives every corridor

* random: uniformly random actions, drawn afresh at every step;
* straight-line: open-loop skills whose action is z at every step, z uniform on the unit circle of the
  action plane and fixed per episode, the trivial skills of a point mass; defined only where the action
  space is 2-D (not the Ant's 8 joint torques), whatever the dimension of the skill space;
* constant-action: their counterpart where the action space is not 2-D (a robot's joints): open-loop skills
  that each hold one action, drawn uniformly in the action box, for the whole episode; what a skill policy
  that ignores the state reaches by pushing one way (the Ant mostly settles into a pose where it stands);
* scripted: the skill set an environment declares as `scripted_waypoints` (the maze's), followed in
  closed loop, the coverage that directed, branching skills can reach.

They are measured as trained skills are (`gisd.evaluation.evaluate`): trajectories of one episode each from
the environment's resets, METRA's count of the distinct 1×1 cells visited (`mean`, `std` over draws) and the
fraction of the coverage region (`frac_mean`, `frac_std`). Where the environment declares walls, also the
fraction of its free cells (METRA's count takes in the wall cell that a point resting on a wall's lower face
floors into, which wall-sliding skills do all the time), and where it declares dead ends, how many of them
the skills reach.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gisd.envs import make, spec_of, symmetry_of
from gisd.envs.arena import cell_coverage, free_cells
from gisd.envs.vector import make_vector
from gisd.errors import UserError
from gisd.evaluation.coverage import coverage, dead_ends_reached, region_coverage

Policy = Callable[[np.ndarray, int], np.ndarray]
"""(positions (N, 2), step t) -> actions (N, A)."""


def _declared(env: str) -> dict:
    """What `env` declares that the references need (its spec's region, walls, dead ends and scripted skills, and
    from one environment its symmetry and actions); UserError when it has no skill space or no (x, y)."""
    try:
        spec = spec_of(env)
        e = make(env)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        if symmetry_of(e) is None:
            raise UserError(f"{env} declares no symmetry, so no skill space: reference skills are undefined there")
        _, info = e.reset(seed=0)
        if "xy" not in info:
            raise UserError(f"{env} reports no (x, y) position (info['xy']): coverage is undefined there")
        region, half_width = spec.coverage_region, getattr(e.unwrapped, "half_width", None)
        point_mass = spec.walls is not None and half_width is not None
        return {
            "region": None if region is None else tuple(float(v) for v in region),
            "walls": spec.walls if point_mass else None,
            "free_cells": len(free_cells(spec.walls, half_width)) if point_mass else None,
            "dead_ends": spec.dead_ends,
            "scripted_waypoints": spec.scripted_waypoints,
            "action_shape": e.action_space.shape,
            "action_bounds": (e.action_space.low.astype(np.float64), e.action_space.high.astype(np.float64)),
        }
    finally:
        e.close()


def rollout(env: str, policy: Policy, n: int, seed: int) -> np.ndarray:
    """Positions (n, T+1, 2) of n episodes side by side, the start included, acting by `policy`."""
    with make_vector(env, n, seed=seed) as venv:
        _, info = venv.reset()
        xy = [info["xy"]]
        for t in range(venv.max_episode_steps):
            _, info = venv.step(policy(xy[-1], t))
            xy.append(info["xy"])
    return np.stack(xy, axis=1)


def _measure(xy: np.ndarray, d: dict) -> dict:
    return {
        "cells": coverage(xy),
        "frac": region_coverage(xy, d["region"]) if d["region"] is not None else None,
        "free_frac": cell_coverage(xy, d["walls"]) / d["free_cells"] if d["free_cells"] else None,
        "dead_ends": dead_ends_reached(xy, d["dead_ends"]) if d["dead_ends"] is not None else None,
    }


def _summary(measures: list[dict], d: dict, skills: int) -> dict:
    """Mean and standard deviation over draws (0 for one draw) of every measure that is defined."""
    out = {
        "skills": skills,
        "draws": len(measures),
        "free_cells": d["free_cells"],
        "dead_ends_total": len(d["dead_ends"]) if d["dead_ends"] is not None else None,
    }
    for key, name in (("cells", ""), ("frac", "frac_"), ("free_frac", "free_frac_"), ("dead_ends", "dead_ends_")):
        values = [m[key] for m in measures]
        if values[0] is None:
            out[f"{name}mean"] = out[f"{name}std"] = None
        else:
            out[f"{name}mean"] = float(np.mean(values))
            out[f"{name}std"] = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
    return out


def _draw_seeds(seed: int, draws: int) -> list[tuple[int, np.random.Generator]]:
    """(reset seed, action generator) of each draw, independent across draws."""
    children = np.random.SeedSequence(seed).spawn(draws)
    return [(int(c.generate_state(1)[0]), np.random.default_rng(c)) for c in children]


def reference_coverage(env: str, skills: int = 48, draws: int = 10, seed: int = 0) -> dict[str, dict]:
    """The coverage of `skills` random-action episodes and of `skills` open-loop trivial skills, over `draws` draws.

    Returns {"random": …, "straight-line": …} where the action space is 2-D, {"random": …, "constant-action": …}
    elsewhere, each with
    `mean`, `std` (cells), `frac_mean`, `frac_std` (of the coverage region), `free_frac_mean`, `free_frac_std`
    (of the `free_cells`), `dead_ends_mean`, `dead_ends_std`, `dead_ends_total`, `skills` and `draws`; a measure
    the environment does not define is None. Raises UserError for an environment without a skill space or (x, y).
    """
    if skills < 1 or draws < 1:
        raise UserError(f"skills and draws must be >= 1, got skills={skills}, draws={draws}")
    d = _declared(env)
    low, high = d["action_bounds"]
    trivial = "straight-line" if d["action_shape"] == (2,) else "constant-action"
    measures: dict[str, list[dict]] = {"random": [], trivial: []}
    for reset_seed, rng in _draw_seeds(seed, draws):
        measures["random"].append(_measure(rollout(env, random_actions(low, high, rng), skills, reset_seed), d))
        if trivial == "straight-line":
            z = rng.standard_normal((skills, 2))
            z /= np.linalg.norm(z, axis=1, keepdims=True)
        else:
            z = rng.uniform(low, high, size=(skills, *low.shape))
        measures[trivial].append(_measure(rollout(env, straight_lines(z), skills, reset_seed), d))
    return {name: _summary(m, d, skills) for name, m in measures.items()}


def random_actions(low: np.ndarray, high: np.ndarray, rng: np.random.Generator) -> Policy:
    """Uniformly random actions in the box [low, high], drawn afresh at every step."""
    return lambda xy, t: rng.uniform(low, high, size=(len(xy), *low.shape))


def straight_lines(z: np.ndarray) -> Policy:
    """The action z (N, A) at every step, whatever the position (a straight line for a point mass)."""
    return lambda xy, t: z


def follow_waypoints(waypoints: list[np.ndarray]) -> Policy:
    """Closed-loop following: each point heads for its next waypoint at full speed, and on reaching it takes the next."""
    ends = np.array([len(w) - 1 for w in waypoints])
    padded = np.stack([np.concatenate([w, np.repeat(w[-1:], ends.max() - len(w) + 1, axis=0)]) for w in waypoints])
    rows = np.arange(len(waypoints))
    k = np.zeros(len(waypoints), dtype=np.int64)

    def act(xy: np.ndarray, t: int) -> np.ndarray:
        if t == 0:  # a new episode starts from the first waypoint
            k[:] = 0
        k[:] = np.minimum(k + (np.abs(padded[rows, k] - xy).max(axis=1) < 1e-9), ends)
        return np.clip(padded[rows, k] - xy, -1.0, 1.0)

    return act


def scripted_coverage(env: str = "maze", seed: int = 0) -> dict:
    """The coverage of the skill set `env` declares (`scripted_waypoints`), one episode per skill from its resets.

    Returns what one entry of `reference_coverage` holds, for one draw (its std are 0). Raises UserError
    where the environment declares no scripted skills.
    """
    d = _declared(env)
    waypoints = d["scripted_waypoints"]
    if waypoints is None:
        raise UserError(f"{env} declares no scripted skill set (scripted_waypoints); the maze does")
    ((reset_seed, _),) = _draw_seeds(seed, 1)
    xy = rollout(env, follow_waypoints(list(waypoints)), len(waypoints), reset_seed)
    return _summary([_measure(xy, d)], d, len(waypoints))
