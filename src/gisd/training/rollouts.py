"""The skill run's collection and evaluation: every seed's episodes in one batch, acted on by one learner.

`Rollouts` is the part of `gisd.training.trainer.Trainer` that steps environments: it reads the trainer's
`learner`, `records`, `env` and config, and stops a seed (`stop_seed`) whose observations or actions turn
non-finite. The start states and skills come from the streams of `gisd.runs.streams`.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np
import torch

from gisd.agents.skill_discovery import NonFiniteError
from gisd.envs import spec_of
from gisd.envs.vector import make_vector
from gisd.runs import streams
from gisd.runs.checkpoint import writing
from gisd.runs.loop import SeedRecord
from gisd.training.coverage import coverage, dead_ends_reached, region_coverage
from gisd.training.skill_plot import plot_skills


class Rollouts:
    """Collection and evaluation over the seed axis (S, ·) of `learner` (see the module docstring)."""

    def collect(self, active: list[SeedRecord]) -> None:
        """One episode in each of every seed's num_envs environments, all S × num_envs in one batch (each seed's
        skills from its own stream, its noise from its own generator); into the active seeds' buffers."""
        S, N, T = len(self.records), self.cfg.num_envs, self.T
        z = np.stack([self.learner.sample_skills(N, r.rng) for r in self.records])
        obs, _ = self.env.reset(seed=[streams.training_episodes(r.seed, r.epoch) for r in self.records])
        obs = obs.reshape(S, N, *obs.shape[1:])
        self._check(active, "observation", obs, lambda r: r.env_steps)
        traj = np.empty((S, N, T + 1, *obs.shape[2:]), dtype=self.records[0].buffer.obs_dtype)
        actions = np.empty((S, N, T, self.env.single_action_space.shape[0]), dtype=np.float32)
        traj[:, :, 0] = obs
        with inference_threads(self.device):
            for t in range(T):
                a = self.learner.act(obs, z)
                self._check(active, "action", a, lambda r: r.env_steps + N * t)
                obs, _ = self.env.step(np.nan_to_num(a).reshape(S * N, -1))  # a stopped seed's actions, unused
                obs = obs.reshape(S, N, *obs.shape[1:])
                self._check(active, "observation", obs, lambda r: r.env_steps + N * (t + 1))
                traj[:, :, t + 1] = obs
                actions[:, :, t] = a
        for i, r in enumerate(self.records):
            if r in active and r.stopped is None:
                r.buffer.add_episodes(traj[i], actions[i], z[i])
                r.env_steps += N * T

    def _check(self, records, name: str, x: np.ndarray, step, detail: str = "") -> None:
        """Stop each of `records` whose part x[s] of a batch holds a NaN or infinity."""
        for i, r in enumerate(self.records):
            if r in records and r.stopped is None:
                try:
                    check_finite_array(name, x[i], step(r), detail)
                except NonFiniteError as exc:
                    self.stop_seed(r, exc)

    def evaluation_skills(self, r: SeedRecord) -> np.ndarray:
        """Skills from the prior: fresh at every evaluation (METRA's protocol), or the same set every time
        (`eval_skill_draw=fixed`), from their own stream of (seed, epochs done), so evaluating never changes
        the training run and a resumed run draws the same skills."""
        seed = streams.evaluation_skills(r.seed, r.epoch, self.cfg.eval_skill_draw)
        return self.learner.sample_skills(self.cfg.eval_skills, np.random.default_rng(seed))

    def evaluate(self, due: list[SeedRecord]) -> dict[SeedRecord, dict]:
        """The coverage numbers of each seed in `due`, its skills rolled out from the same start states every
        time: every seed in one batch of S × eval_skills, or (`batched_evaluation` off) one seed after another."""
        if not due:
            return {}
        z = np.stack([self.evaluation_skills(r) for r in self.records])
        starts = [streams.evaluation_starts(r.seed) for r in self.records]
        if self.batched_evaluation:
            xy = self.rollout(z, starts, due)
        else:
            xy = {i: self.rollout(z, [starts[i]], due, only=i)[0] for i, r in enumerate(self.records) if r in due}
        return {r: self.evaluation_metrics(r, z[i], xy[i]) for i, r in enumerate(self.records) if r in due}

    def rollout(self, z: np.ndarray, starts: list[int], due, only: int | None = None) -> np.ndarray:
        """Deterministic episodes of the skills z (S, K, D) from the start states `starts` (one per block of K
        environments): every seed's, or seed `only`'s; xy (blocks, K, T + 1, 2)."""
        S, K = z.shape[:2]
        n = len(starts) * K
        if self.eval_env is None or self.eval_env.num_envs != n:
            if self.eval_env is not None:
                self.eval_env.close()
            self.eval_env = make_vector(self.cfg.env, n, seed=starts[0], threads=simulator_threads(self.cfg))
        obs, info = self.eval_env.reset(seed=starts)
        xy = [info["xy"]]
        checked = due if only is None else [self.records[only]]
        with inference_threads(self.device):
            for t in range(self.T):
                o = obs.reshape(len(starts), K, *obs.shape[1:])
                o = o if only is None else np.broadcast_to(o, (S, *o.shape[1:]))  # each seed's members see it
                self._check(checked, "evaluation observation", o, lambda r: r.env_steps, f"evaluation step {t}")
                a = self.learner.act(o, z, deterministic=True)
                a = a if only is None else a[only : only + 1]
                obs, info = self.eval_env.step(np.nan_to_num(a).reshape(n, -1))
                xy.append(info["xy"])
        return np.stack(xy, axis=1).reshape(len(starts), K, self.T + 1, 2)

    def evaluation_metrics(self, r: SeedRecord, z: np.ndarray, xy: np.ndarray) -> dict:
        """Coverage (and dead ends reached) of the skills z's trajectories xy (skills, T + 1, 2), and r's plot."""
        region = self.coverage_region
        out = {
            "coverage": coverage(xy),
            "coverage_frac": region_coverage(xy, region) if region is not None else None,
            "dead_ends": dead_ends_reached(xy, self.dead_ends) if self.dead_ends is not None else None,
        }
        with writing(r.out / "skills.png"):
            plot_skills(
                xy,
                z,
                r.out / "skills.png",
                title=f"{self.cfg.algo} on {self.cfg.env}, {r.env_steps:,} env steps",
                region=region,
                walls=self.walls,
            )
        return out


def epoch_stats(series: dict[str, torch.Tensor], r: SeedRecord, grad_steps: int) -> dict:
    """The epoch's mean of each logged scalar over its updates (`series`: one value per update); NonFiniteError
    naming the first update that went wrong and what it broke (found only now: no device sync per update)."""
    stats = {k: float(v.mean()) for k, v in series.items()}
    bad = [k for k, v in stats.items() if not math.isfinite(v)]
    if bad:
        first = min(int((~torch.isfinite(series[k])).nonzero()[0]) for k in bad)
        names = [k for k in bad if not math.isfinite(float(series[k][first]))]
        raise NonFiniteError(
            f"non-finite {', '.join(names)} at env step {r.env_steps} "
            f"(update {first + 1} of {grad_steps} in epoch {r.epoch + 1})"  # the epoch under way, not yet counted
        )
    return stats


def check_finite_array(name: str, x: np.ndarray, step: int, detail: str = "") -> None:
    """NonFiniteError naming `name`, the env step and the first environment with a NaN or infinite entry."""
    if x.dtype == np.uint8 or np.isfinite(x).all():
        return
    env = int(np.flatnonzero(~np.isfinite(x.reshape(len(x), -1)).all(axis=1))[0])
    where = f"environment {env}" + (f", {detail}" if detail else "")
    raise NonFiniteError(f"non-finite {name} at env step {step} ({where})")


@contextmanager
def inference_threads(device: torch.device):
    """One torch thread while acting on a CPU: a small-batch forward gains nothing from more, and extra
    threads contend with the simulator's (measured: 0.9 ms per batched call with one, 17 ms with two)."""
    if device.type != "cpu":
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def simulator_threads(cfg) -> int | None:
    """The run's thread budget for a batch that steps in threads (the Ant's); None: its default."""
    return (cfg.threads or None) if spec_of(cfg.env).vector_threads else None
