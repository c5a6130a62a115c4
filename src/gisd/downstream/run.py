"""A downstream run: the high-level SAC trained over a skill run's frozen skills, on the shared epoch loop.

One epoch collects `num_envs` task episodes side by side (one batched high-level call every K steps, one
batched skill-policy call every step), then takes `grad_steps` SAC updates (METRA: 8 episodes, 50 updates).

The run folder holds config.json, metrics.csv (one row per epoch), TensorBoard events (tb/), checkpoints
(ckpt_<epoch>.pt, the newest `keep_checkpoints` kept), and at the end highlevel.pt (the trained policy, read
by `load_downstream`) and transfer.json. Checkpoints, stop signals and `--resume` are the epoch loop's
(`gisd.runs.loop`); a checkpoint holds the high-level SAC (networks, targets, optimisers, α) and the
transition buffer's filled part beside the loop's RNG states and counters. Nothing else needs saving: the
training episodes are reset with seeds derived from (seed, epoch), every evaluation with fixed seeds, the task
environments draw all their randomness (start pose, goals) at reset, and the skill policy acts
deterministically. A stopped-and-resumed run writes the rows of an uninterrupted one, `sps` and `wall_time`
aside.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from gisd.downstream.policy import HighLevelSAC, build_high_level
from gisd.downstream.semi_mdp import SemiMDPEpisodes, SkillRun, TransitionBuffer, load_skill_run, rollout
from gisd.downstream.tasks import TaskEnvs, episode_seeds, task_named
from gisd.downstream.transfer import evaluate as evaluate_returns
from gisd.downstream.transfer import evaluate_transfer
from gisd.errors import UserError
from gisd.runs import checkpoint as ckpt
from gisd.runs import folder as run_folder
from gisd.runs import streams
from gisd.runs.checkpoint import owned, writing
from gisd.runs.config import RunConfig, check_positive
from gisd.runs.device import resolve_device
from gisd.runs.loop import EpochLoop, SeedRecord

HIGH_LEVELS = ("auto", "equivariant", "plain")
"""The high-level policy: equivariant over equivariant GISD skills and plain otherwise (`auto`), or either."""


@dataclass
class DownstreamConfig(RunConfig):
    """A downstream run. Saved as `config.json` in its folder. METRA's protocol; smaller networks by default.

    The loop's and the SAC's fields are those of every run (`gisd.runs.config`); these are the task's, and the
    defaults that differ from the skill trainer's."""

    config_name: ClassVar[str] = "downstream config"
    folder_name: ClassVar[str] = "downstream run folder"

    run: str = ""
    """The skill run folder whose (frozen) skill policy the high level commands."""
    task: str = "ant-multigoal"
    """`ant-multigoal` (needs an `ant` skill run), `quadruped-goal` (a `quadruped` one) or `quadruped-state-goal`
    (a `quadruped-state` one)."""
    k: int = 25
    """Low-level steps per high-level step (METRA: 25)."""
    goal_quadrant: int = 0
    """Train on goals in this quadrant only (1: x > 0, y > 0, counter-clockwise to 4); 0: everywhere."""
    high_level: str = "auto"
    """`auto` (equivariant over equivariant GISD skills, plain otherwise), `equivariant` or `plain`."""
    eval_episodes: int = 16
    """Episodes of each evaluation of the deterministic high-level policy (every `eval_every` epochs)."""
    transfer_episodes: int = 64
    """Episodes per quadrant in the final evaluation (transfer.json), the same ones for the policy and for each of
    its references (random skills, standing still)."""
    torch_threads: int = 1
    """CPU threads for torch: small networks gain little from more, and cores shared with other runs lose a lot."""

    steps: int = 100_000
    """Total low-level environment steps of training."""
    learning_starts: int = 256
    hidden: tuple[int, ...] = (256, 256)
    """Widths of the actor and critics (METRA: 1024, 1024)."""
    lr: float = 3e-4
    """Adam's step size for every network and α (METRA: 1e-4 with its wider networks)."""
    alpha_init: float = 0.1

    def validate(self) -> None:
        super().validate()
        task_named(self.task)
        if self.high_level not in HIGH_LEVELS:
            raise UserError(f"unknown high_level {self.high_level!r}; valid: {', '.join(HIGH_LEVELS)}")
        if self.goal_quadrant not in (0, 1, 2, 3, 4):
            raise UserError(f"goal_quadrant must be 0 (everywhere) or 1-4, got {self.goal_quadrant}")
        check_positive(self, ("k", "eval_episodes", "transfer_episodes", "torch_threads"))


# fields a resumed run may change: train longer, on another device or with other threads, with or without a bar
RESUMABLE_CHANGES = ("steps", "device", "torch_threads", "progress")

METRIC_FIELDS = [
    "epoch",
    "env_steps",
    "episodes",
    "return",
    "return_std",
    "eval_return",
    "sps",
    "wall_time",
    "loss/critic",
    "loss/actor",
    "loss/alpha",
    "alpha",
    "q",
    "entropy",
]


def uses_equivariant_high_level(cfg: DownstreamConfig, skills: SkillRun) -> bool:
    if cfg.high_level == "plain":
        return False
    if cfg.high_level == "equivariant" or skills.equivariant:
        if skills.space is None:
            raise UserError(
                f"an equivariant high-level policy needs GISD skills; {skills.path} is a {skills.config.algo} run"
            )
        return True
    return False


class Downstream(EpochLoop):
    """A downstream run: the frozen skills of `cfg.run`, the task envs, the high-level SAC, its folder `out`
    (one seed, `record`, on the loop every run shares).

    :param resume: continue the run in `out` from its newest usable checkpoint (a folder that holds no run
        yet starts one); a folder made with another config (RESUMABLE_CHANGES aside) is refused before the
        skills are loaded.
    """

    resumable_changes = RESUMABLE_CHANGES
    what = "downstream run"
    command = "gisd downstream"

    def __init__(self, cfg: DownstreamConfig, out: Path, *, skills: SkillRun | None = None, resume: bool = False):
        cfg.validate()
        super().__init__(cfg, [], resolve_device(cfg.device), resume)
        if resume:  # a look before the work of loading (entering checks again, under the folder's lock)
            self._check_folder(Path(out))
        self.task = task_named(cfg.task)
        self.skills = skills or load_skill_run(cfg.run, self.device)
        if self.skills.config.env != self.task.skill_env:
            raise UserError(
                f"task {cfg.task} runs on skills learnt on {self.task.skill_env}; "
                f"{self.skills.path} was trained on {self.skills.config.env}"
            )
        torch.manual_seed(cfg.seed)
        self.envs = TaskEnvs(self.task, cfg.num_envs, cfg.goal_quadrant or None)
        if cfg.k > self.envs.horizon:
            self.envs.close()
            raise UserError(f"k must be at most the episode length {self.envs.horizon}, got {cfg.k}")
        self.equivariant = uses_equivariant_high_level(cfg, self.skills)
        self.agent = self._high_level()
        per_epoch = cfg.num_envs * math.ceil(self.envs.horizon / cfg.k)  # high-level steps
        capacity = min(cfg.buffer_size, self.total_epochs * per_epoch)
        buffer = TransitionBuffer(capacity, self.envs.observation_space.sample(), self.agent.skill_dim)
        self.records.append(SeedRecord(cfg, out, METRIC_FIELDS, buffer))  # its noise: torch's global stream

    @property
    def record(self) -> SeedRecord:
        return self.records[0]

    @property
    def out(self) -> Path:
        return self.record.out

    def _high_level(self) -> HighLevelSAC:
        cfg, D = self.cfg, self.skills.skill_dim
        rep = self.skills.space.representation if self.equivariant else None
        actor, critic = build_high_level(self.envs.observation_space, self.envs.symmetry, D, rep, tuple(cfg.hidden))
        return HighLevelSAC(
            actor,
            critic,
            skill_dim=D,
            **cfg.sac_arguments(D),
            device=self.device,
        )

    # ---------------------------------------------------------------- folder
    def check_resumable(self, r: SeedRecord) -> bool:
        return self._check_folder(r.out)

    def _check_folder(self, out: Path) -> bool:
        """Whether `out` holds a downstream run made with this config (False: none yet); UserError if it
        holds another run, or a finished one that has no checkpoint to continue from."""
        if not run_folder.check_resumable(out, self.cfg, self.resumable_changes, what=self.what):
            return False
        if not ckpt.checkpoint_paths(out) and (out / "highlevel.pt").exists():
            raise UserError(
                f"--resume: {out} holds a finished run without checkpoints to continue from; choose another --out"
            )
        return True

    def open_folder(self, r: SeedRecord) -> None:
        """The loop's folder (config.json; an empty metrics.csv); a resumed run updates config.json, where
        only RESUMABLE_CHANGES can differ."""
        super().open_folder(r)
        if r.resumed:
            with writing(r.out / run_folder.CONFIG):
                self.cfg.save(r.out / run_folder.CONFIG)
        else:
            r.metrics.start()

    def save(self) -> Path:
        """highlevel.pt, the trained policy that `load_downstream` reads."""
        path = self.out / "highlevel.pt"
        state = {
            "highlevel": self.agent.training_state(),
            "config": self.cfg.to_dict(),
            "equivariant": self.equivariant,
        }
        with writing(path):
            ckpt.save_checkpoint(path, {**state, "epoch": self.record.epoch, "env_steps": self.record.env_steps})
        return path

    def learner_state(self, r: SeedRecord) -> dict:
        return {
            "highlevel": self.agent.training_state(),
            "buffer": r.buffer.state_dict(),
            "equivariant": self.equivariant,
        }

    def load_learner_state(self, r: SeedRecord, state: dict) -> None:
        self.agent.load_training_state(owned(state["highlevel"]))
        r.buffer.load_state_dict(state["buffer"])

    @property
    def config_threads(self) -> int:
        return self.cfg.torch_threads

    # ---------------------------------------------------------------- one epoch
    @property
    def steps_per_epoch(self) -> int:
        return self.cfg.num_envs * self.envs.horizon

    def collect(self, active: list[SeedRecord]) -> SemiMDPEpisodes:
        (r,) = active
        obs = self.envs.reset(episode_seeds(streams.task_episodes(self.cfg.seed, r.epoch), self.cfg.num_envs))
        ep = rollout(self.envs, self.skills, lambda o: self.agent.act(o), self.cfg.k, obs)
        r.buffer.add_episodes(ep)
        r.env_steps += self.steps_per_epoch
        return ep

    def update(self, active: list[SeedRecord]) -> dict[SeedRecord, dict]:
        (r,) = active
        if len(r.buffer) < max(self.cfg.learning_starts, 1):
            return {r: {}}
        acc: dict[str, list] = {}
        for _ in range(self.cfg.grad_steps):
            for key, v in self.agent.update(r.buffer.sample(self.cfg.batch_size, r.rng, self.device)).items():
                acc.setdefault(key, []).append(v)
        return {r: {key: float(torch.stack(v).mean()) for key, v in acc.items()}}

    def entries(self, r: SeedRecord, collected: SemiMDPEpisodes, stats: dict) -> dict:
        returns = collected.returns
        episodes = r.epoch * self.cfg.num_envs
        return {"episodes": episodes, "return": float(returns.mean()), "return_std": float(returns.std()), **stats}

    def evaluate(self, due: list[SeedRecord]) -> dict[SeedRecord, dict]:
        """The deterministic high-level policy's mean return, on the same episodes at every evaluation."""
        cfg = self.cfg
        seed = streams.downstream_evaluation(cfg.seed)
        return {r: {"eval_return": float(self._returns(cfg.eval_episodes, seed).mean())} for r in due}

    def _returns(self, episodes: int, seed: int) -> np.ndarray:
        return evaluate_returns(self.agent, self.skills, self.envs, k=self.cfg.k, episodes=episodes, seed=seed)

    def progress_label(self) -> str:
        return f"downstream/{self.cfg.task}"

    def progress_postfix(self, row: dict) -> dict:
        return {"ret": f"{row['return']:.1f}"}

    def run(self) -> dict[int, dict]:
        """Train until `cfg.steps`, logging to metrics.csv and TensorBoard and checkpointing, then write
        highlevel.pt; a stop signal ends it after the current epoch with a checkpoint and `stopped_by` set
        (no highlevel.pt). The last row (a run with nothing left to train: the last one logged)."""
        rows = super().run()
        if self.stopped_by is None:
            self.save()
        last = rows[self.cfg.seed] or self.record.metrics.last_row(counts=("epoch", "env_steps", "episodes"))
        return {self.cfg.seed: last}

    # ---------------------------------------------------------------- after training
    def transfer(self) -> dict:
        """`evaluate_transfer` of the trained policy, written to transfer.json."""
        result = evaluate_transfer(
            self.agent,
            self.skills,
            self.envs,
            k=self.cfg.k,
            episodes=self.cfg.transfer_episodes,
            seed=streams.downstream_transfer(self.cfg.seed),
            trained_quadrant=self.cfg.goal_quadrant,
            equivariant=self.equivariant,
        )
        with writing(self.out / "transfer.json"):
            ckpt.atomic_write_text(self.out / "transfer.json", json.dumps(result, indent=2) + "\n")
        return result

    def close(self) -> None:
        self.envs.close()
        super().close()


def load_downstream(folder, device: str | None = None) -> Downstream:
    """A finished downstream run (config.json and highlevel.pt in the folder), built and its policy restored
    (read only: it is not entered, so its folder is neither locked nor written)."""
    folder = Path(folder)
    cfg = DownstreamConfig.load(folder / run_folder.CONFIG)
    if device is not None:
        cfg = dataclasses.replace(cfg, device=device)
    state = ckpt.load_checkpoint(folder / "highlevel.pt")
    run = Downstream(cfg, folder)
    run.agent.load_training_state(state["highlevel"])
    run.record.epoch, run.record.env_steps = int(state["epoch"]), int(state["env_steps"])
    return run
