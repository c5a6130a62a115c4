"""The skill-discovery run: S ≥ 1 seeds of one configuration, on the epoch loop every run shares (`gisd.runs.loop`).

    with Trainer(cfg, "runs/maze") as run:                          # one seed, cfg.seed, into runs/maze
        run.run()
    with Trainer(cfg, "runs/maze-seeds", seeds=[0, 1, 2, 3]) as run:  # four, into runs/maze-seeds/seed<N>
        run.run()

An epoch is `num_envs` episodes per seed collected side by side with one batched policy call per step (METRA:
8 trajectories of 200 steps), then `grad_steps` updates once `learning_starts` transitions are stored. One
learner (`gisd.agents.seeds.SeedAgents`) acts for every seed in one batch of S × num_envs environments (block
k reset as seed k's own batch would be), takes each seed's batch from its own buffer and updates all of them in
one step, and evaluates them in one batch of S × eval_skills (`gisd.training.rollouts`). Each seed samples its
noise from a generator of its own that continues torch's stream after its networks are built, so each seed's
metrics are those of the same seed trained alone: up to rounding on the default plain path, and on a CPU bit
for bit with `seed_identity` (`gisd.agents.seeds.stack_agents`).

Each seed's folder holds config.json, metrics.csv, TensorBoard events (tb/), checkpoints (ckpt_<epoch>.pt,
rotated) and the latest skill plot (skills.png). Everything a resumed run needs is in the checkpoint —
networks, optimisers, λ, α, the RNG states, the counters and the replay buffer — so that `--resume`
continues a CPU run with a fixed seed exactly as if it had never stopped; a seed of a group resumes alone,
and a single run in a group. The environments' randomness needs no saving (`gisd.runs.streams`).

Numerical guards. A NaN or infinite observation, action, loss, reward or weight stops its seed with a
`NonFiniteError` naming the quantity and the env step, before the epoch's checkpoint is written, so the
last checkpoint on disk is always a finite one; the other seeds go on (the stopped seed's members still
compute, unused, so that the batch keeps its shape).

`root/seeds.json` records a group's seed set; a resume with another set is refused. A sweep passes its own
folders (`folders`, one per seed) and keeps no record: it resumes whatever its runs have reached.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from gisd.agents.methods import build_agent
from gisd.agents.seeds import SeedAgents
from gisd.agents.skill_discovery import NonFiniteError, check_finite
from gisd.envs import declared, spec_of
from gisd.envs.vector import GymLoopVectorEnv, make_vector
from gisd.errors import UserError
from gisd.nn.precision import resolve_precision
from gisd.runs.checkpoint import owned
from gisd.runs.device import resolve_device
from gisd.runs.loop import STOP_EXIT_CODES, EpochLoop, SeedRecord
from gisd.training.buffer import EpisodeReplayBuffer, check_memory
from gisd.training.config import Config
from gisd.training.rollouts import Rollouts, epoch_stats, simulator_threads

__all__ = ["METRIC_FIELDS", "RESUMABLE_CHANGES", "STOP_EXIT_CODES", "Trainer", "compile_networks", "seed_folder"]

METRIC_FIELDS = [
    "epoch",
    "env_steps",
    "coverage",
    "coverage_frac",
    "dead_ends",
    "sps",
    "wall_time",
    "loss/phi",
    "loss/dual",
    "loss/critic",
    "loss/actor",
    "loss/alpha",
    "reward",
    "dual_lam",
    "alpha",
    "phi_step",
    "entropy",
]


# fields a resumed run may change: train longer, on another device, in another precision or with other
# threads, with or without a progress bar
RESUMABLE_CHANGES = ("steps", "device", "precision", "threads", "progress", "compile")

SEEDS_FILE = "seeds.json"


def seed_folder(root: Path, seed: int) -> Path:
    return Path(root) / f"seed{seed}"


class Trainer(Rollouts, EpochLoop):
    """The skill-discovery run of the seeds `seeds` (default: `cfg.seed` alone).

    :param out: the run folder of a single run; with `seeds`, the folder of the group (seeds.json, seed<N>/).
    :param folders: the seeds' own folders instead (a sweep's), with no record of the set.
    :param resume: continue each seed's run from its newest usable checkpoint (a folder that holds no run
        yet, as after a kill before its config was written, starts one).
    :ivar learner: the learner of every seed. :ivar records: one `SeedRecord` per seed, in `seeds`' order.
    """

    resumable_changes = RESUMABLE_CHANGES
    command = "gisd train"

    def __init__(self, cfg: Config, out=None, *, seeds=None, folders=None, resume: bool = False):
        cfg.validate()
        if out is None and folders is None:
            raise ValueError("Trainer takes a run folder (out) or the seeds' folders")
        self.root = Path(out) if seeds is not None and folders is None else None
        seeds = [cfg.seed] if seeds is None else list(seeds)
        check_seed_set(seeds)
        if folders is None:
            folders = [Path(out)] if self.root is None else [seed_folder(self.root, s) for s in seeds]
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        device = resolve_device(cfg.device)
        self.precision, self.precision_reason = resolve_precision(cfg.precision, device)  # (build_agent agrees)
        self.env = make_vector(cfg.env, len(seeds) * cfg.num_envs, seed=seeds[0], threads=simulator_threads(cfg))
        self.eval_env = None
        try:
            records, agents = self._build_seeds(cfg, seeds, folders, device)
        except BaseException:
            self.env.close()
            raise
        super().__init__(cfg.override(seed=seeds[0]), records, device, resume)
        self.learner = SeedAgents(agents, [r.generator for r in records], exact=cfg.seed_identity)
        if cfg.compile:
            compile_networks(self.learner.agent)
        self.coverage_region = declared(cfg.env, "coverage_region")
        self.walls = declared(cfg.env, "walls")
        self.dead_ends = declared(cfg.env, "dead_ends")
        # One batch of S × eval_skills environments pays where the batch is stepped natively (the arena, the
        # maze, the Ant's threads); a loop over Gymnasium environments (dm_control's Quadruped) would only
        # multiply its simulators, hundreds of them, so there each seed evaluates alone.
        self.batched_evaluation = not isinstance(self.env, GymLoopVectorEnv)

    def _build_seeds(self, cfg: Config, seeds: list[int], folders: list[Path], device):
        """Each seed's agent, drawn from torch's stream seeded with the seed, and its record."""
        self.symmetry = self.env.symmetry
        obs_shape = self.env.single_observation_space.shape
        action_dim = int(np.prod(self.env.single_action_space.shape))
        self.T = self.env.max_episode_steps
        spec = spec_of(cfg.env)
        records, agents = [], []
        for s, out in zip(seeds, folders):
            torch.manual_seed(s)
            agents.append(build_agent(cfg.override(seed=s), obs_shape, action_dim, self.symmetry, device))
            buffer = EpisodeReplayBuffer(
                cfg.buffer_size,
                self.T,
                obs_shape,
                action_dim,
                agents[-1].skill_dim,
                obs_dtype=np.uint8 if spec.observation == "pixels" else np.float32,
                frame_stack=spec.frame_stack,
                terminal_last_step=cfg.terminal_last_step,
            )
            if len(seeds) > 1 and not records:  # the memory of S buffers, before the others are built
                check_memory(
                    len(seeds) * buffer.nbytes,
                    f"{len(seeds)} replay buffers of {cfg.buffer_size:,} transitions (one per seed)",
                )
            # the seed's noise: a generator that continues torch's stream from here, as the seed alone would
            records.append(SeedRecord(cfg.override(seed=s), out, METRIC_FIELDS, buffer, continued_generator(device)))
        return records, agents

    # ---------------------------------------------------------------- folders and checkpoints
    def open(self) -> None:
        """The seeds' folders (`EpochLoop.open`), refused where a resume finds another seed set or the seeds
        at different epochs; a group's seed record written."""
        if self.root is not None:
            self._check_seed_record()
        super().open()
        epochs = {r.epoch for r in self.records}
        if len(epochs) > 1:
            at = ", ".join(f"seed {r.seed}: epoch {r.epoch}" for r in self.records)
            raise UserError(
                f"--resume: the seeds stand at different epochs ({at}); resume them one by one with "
                f"gisd train --resume --out {self.records[0].out} (and so on)"
            )
        if self.root is not None:
            self._write_seed_record()

    def _check_seed_record(self) -> None:
        path = self.root / SEEDS_FILE
        if not path.exists():
            return
        try:
            recorded = json.loads(path.read_text())["seeds"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UserError(f"{path} is not a seed record ({exc})") from None
        seeds = [r.seed for r in self.records]
        if self.resume and sorted(recorded) != sorted(seeds):
            raise UserError(
                f"--resume: {self.root} holds the seeds {recorded}; --seeds gave {seeds} "
                f"(resume the same set, or train the other seeds into another --out)"
            )

    def _write_seed_record(self) -> None:
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            (self.root / SEEDS_FILE).write_text(json.dumps({"seeds": [r.seed for r in self.records]}) + "\n")
        except OSError as exc:
            raise UserError(f"cannot write to {self.root}: {exc.strerror or exc}") from None

    def learner_state(self, r: SeedRecord) -> dict:
        return {"agent": self.learner.seed_state(self.records.index(r)), "buffer": r.buffer.state_dict()}

    def load_learner_state(self, r: SeedRecord, state: dict) -> None:
        self.learner.load_seed_states({self.records.index(r): owned(state["agent"])})
        r.buffer.load_state_dict(state["buffer"])

    @property
    def provenance_extra(self) -> dict:
        return {"precision": self.precision, "precision_reason": self.precision_reason}

    @property
    def config_threads(self) -> int:
        return self.cfg.threads

    def close(self) -> None:
        self.env.close()
        if self.eval_env is not None:
            self.eval_env.close()
            self.eval_env = None
        super().close()

    # ---------------------------------------------------------------- the epoch's parts
    @property
    def steps_per_epoch(self) -> int:
        return self.cfg.num_envs * self.T

    def begin(self) -> None:
        """The epoch-0 row of each seed that has none: coverage of the untrained skills (deterministic acting
        and its own skill stream, so the training run is the same with or without it)."""
        if not self.cfg.eval_at_start:
            return
        due = [r for r in self.active() if r.epoch == 0 and not _has_epoch_0(r)]
        for r, entries in self.evaluate(due).items():
            self.log_row(r, {"epoch": 0, "env_steps": 0, **entries})

    def update(self, active: list[SeedRecord]) -> dict[SeedRecord, dict]:
        """Every seed's epoch of updates in one batched step each (the active seeds stand at the same epoch, so
        their buffers reach `learning_starts` together); a seed that turns non-finite stops here."""
        cfg = self.cfg
        if not active or any(len(r.buffer) < cfg.learning_starts for r in active):
            return {r: {} for r in active}
        acc: dict[str, list] = {}
        for _ in range(cfg.grad_steps):
            drawn = {r: r.buffer.sample(cfg.batch_size, r.rng) for r in active}
            stand_in = drawn[active[0]]  # a stopped seed's members compute on another's batch, unused
            for k, v in self.learner.update([drawn.get(r, stand_in) for r in self.records]).items():
                acc.setdefault(k, []).append(v)
        series = {k: torch.stack(v) for k, v in acc.items()}  # (updates, S)
        out = {}
        for r in active:
            i = self.records.index(r)
            try:  # the seed's column, contiguous, so that its mean is reduced as a single run's
                out[r] = epoch_stats({k: v[:, i].contiguous() for k, v in series.items()}, r, cfg.grad_steps)
            except NonFiniteError as exc:
                self.stop_seed(r, exc)
        bad = self.learner.nonfinite_weights()  # never logged as an epoch, never checkpointed
        for r in [r for r in out if self.records.index(r) in bad]:
            name = bad[self.records.index(r)]
            self.stop_seed(
                r, NonFiniteError(f"non-finite weights ({name}) after the updates at env step {r.env_steps}")
            )
            del out[r]
        return out

    def check_row(self, r: SeedRecord, row: dict) -> None:
        check_finite({k: v for k, v in row.items() if isinstance(v, float)}, r.env_steps)

    def progress_label(self) -> str:
        return f"{self.cfg.algo}/{self.cfg.env}"

    def progress_postfix(self, row: dict) -> dict:
        return {"sps": row["sps"], "coverage": row.get("coverage")}


def _has_epoch_0(r: SeedRecord) -> bool:
    """Whether r's metrics hold its epoch-0 row (written once: a resume before the first checkpoint finds it)."""
    return r.metrics.path.exists() and any(row["epoch"] == 0 for row in r.metrics.read())


def compile_networks(agent) -> None:
    """torch.compile each network of the agent in place (its state dict keeps its names)."""
    for net in (agent.phi, agent.actor, agent.critic, agent.target):
        net.compile()


def continued_generator(device: torch.device) -> torch.Generator:
    """A generator on `device` whose draws continue torch's global stream there from its present state."""
    g = torch.Generator(device=device)
    g.set_state(torch.get_rng_state() if device.type == "cpu" else torch.cuda.get_rng_state(device))
    return g


def check_seed(seed: int) -> None:
    if not 0 <= seed < 2**32:
        raise UserError(f"seed must be in [0, 2**32), got {seed}")


def check_seed_set(seeds: list[int]) -> None:
    if not seeds:
        raise UserError("--seeds needs at least one seed")
    for s in seeds:
        check_seed(s)
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise UserError(f"--seeds lists {', '.join(map(str, repeated))} more than once: each seed is one run")
