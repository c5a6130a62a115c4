"""The observation's map under a candidate: the orthogonal ρ_obs(g) with obs(g·s) = ρ_obs(g) obs(s) over sampled
states, a signed permutation where the coordinates allow.

Each coordinate of obs(g·s) is paired with the coordinate of obs(s) that it equals up to sign on every sample (an
optimal assignment, so that the pairing is one to one). Coordinates left unpaired are fitted together by least
squares on the unpaired coordinates of obs(s): vectors turned by 2π/3 land here, and their block of ρ_obs is
an orthogonal matrix when the fit is exact. What no fit explains is reported as having no image (an
observation that breaks the symmetry, such as a sensor on one side) and keeps its nearest partner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass
class ObservationMap:
    matrix: np.ndarray  # ρ_obs(g), orthogonal
    unexplained: list[int]  # coordinates of obs(g·s) that no coordinate of obs(s) accounts for
    error: float  # the largest residual over samples and coordinates

    @property
    def exact(self) -> bool:
        return not self.unexplained


def pairs_of_observations(env, states, actions, state_map: np.ndarray, action_map: np.ndarray):
    """(obs(s), obs(g·s)) stacked over the states as they are set and one step after them."""
    before, after = [], []
    for s, a in zip(states, actions):
        before.append(_flat(env.set_state(s)))
        after.append(_flat(env.set_state(state_map @ s)))
        env.set_state(s)
        before.append(_flat(env.step(a)[0]))
        env.set_state(state_map @ s)
        after.append(_flat(env.step(action_map @ a)[0]))
    return np.stack(before), np.stack(after)


def fit_observation_map(x: np.ndarray, y: np.ndarray, tol: float) -> ObservationMap:
    """ρ with y ≈ x ρᵀ row by row: x, y are (samples, d) observations at s and at g·s."""
    d = x.shape[1]
    scale = tol * (1 + np.abs(np.concatenate([x, y])).max(axis=0))
    # (d_out, d_in): the largest difference, and sum, of each output and input coordinate over the samples
    plus = np.stack([np.abs(y[:, i, None] - x).max(axis=0) for i in range(d)])
    minus = np.stack([np.abs(y[:, i, None] + x).max(axis=0) for i in range(d)])
    cost = np.minimum(plus, minus)
    rows, cols = linear_sum_assignment(cost)
    matrix = np.zeros((d, d))
    paired = cost[rows, cols] <= scale[rows]
    matrix[rows[paired], cols[paired]] = np.where(plus[rows, cols] <= minus[rows, cols], 1.0, -1.0)[paired]
    out_left, in_left = rows[~paired], cols[~paired]
    if len(out_left):
        block = np.linalg.lstsq(x[:, in_left], y[:, out_left], rcond=None)[0].T  # (out, in)
        fitted = np.abs(y[:, out_left] - x[:, in_left] @ block.T).max(axis=0) <= scale[out_left]
        matrix[np.ix_(out_left[fitted], in_left)] = block[fitted]
        # what no fit explains keeps its nearest partner, so that the map stays orthogonal where it can
        rest = ~fitted
        matrix[out_left[rest], in_left[rest]] = np.where(
            plus[out_left, in_left] <= minus[out_left, in_left], 1.0, -1.0
        )[rest]
    residual = np.abs(y - x @ matrix.T)
    unexplained = np.flatnonzero(residual.max(axis=0) > scale).tolist()
    return ObservationMap(matrix, unexplained, float(residual.max()) if residual.size else 0.0)


def _flat(obs) -> np.ndarray:
    return np.asarray(obs, dtype=np.float64).ravel()
