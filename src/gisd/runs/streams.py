"""Every random stream a run's episodes and evaluations are seeded from, named by purpose in one table.

    purpose                  what it seeds                                        seed of run seed s
    training episodes        the start states of skill epoch e                    (s · 1_000_003 + e) mod 2³¹
    task episodes            the start states and goals of downstream epoch e     s · 1_000_003 + e (a SeedSequence)
    evaluation skills        the skills of the evaluation after epoch e           [10_000 + s, e]; fixed: 10_000 + s
    evaluation starts        the start states of every skill evaluation           20_000 + s
    downstream evaluation    the episodes of every downstream evaluation          10_000 + s
    downstream transfer      the episodes of the final transfer evaluation        20_000 + s
    episode batches          batch b of an evaluation's episodes from seed e      e + 7_919 · b
    figure starts            the start state of the downstream skill figures      30_000 + s
    figure goals             the goals of the figures' goal pairs                 40_000 + s

Each purpose has its own stream, so evaluating never changes the training run, a resumed run draws what
an uninterrupted one drew, and `gisd eval` of a checkpoint draws the trainer's evaluation. The skill and
downstream runs are separate runs, so their offsets may coincide. `seed` in the figures' rows is the
figure's own seed argument. The networks' initial weights come from
`torch.manual_seed(s)`, and the updates' batches and training skills from the run's numpy generator
`default_rng(s)` (`gisd.runs.loop.SeedRecord`).
"""

from __future__ import annotations

EPISODE_STRIDE = 1_000_003
"""Epoch e of seed s starts from s · EPISODE_STRIDE + e: distinct over seeds and epochs."""

BATCH_STRIDE = 7_919
"""An evaluation of more episodes than environments runs them in batches; batch b of the episodes of seed e
starts from e + BATCH_STRIDE · b."""

OFFSETS = {
    "evaluation skills": 10_000,
    "evaluation starts": 20_000,
    "downstream evaluation": 10_000,
    "downstream transfer": 20_000,
    "figure starts": 30_000,
    "figure goals": 40_000,
}


def training_episodes(seed: int, epoch: int) -> int:
    """The reset seed of the skill episodes of epoch `epoch` (counted from 0: the epochs done before it)."""
    return task_episodes(seed, epoch) % 2**31


def task_episodes(seed: int, epoch: int) -> int:
    """The root of the downstream episodes of epoch `epoch` (`gisd.downstream.tasks.episode_seeds`)."""
    return seed * EPISODE_STRIDE + epoch


def evaluation_skills(seed: int, epoch: int, draw: str = "fresh") -> int | list[int]:
    """The seed of the evaluation skills after `epoch` epochs: fresh skills at every evaluation (METRA's
    protocol), or one fixed set (`draw="fixed"`) for lower-variance curves."""
    base = OFFSETS["evaluation skills"] + seed
    return base if draw == "fixed" else [base, epoch]


def evaluation_starts(seed: int) -> int:
    """The start states of every skill evaluation (the same each time, so curves compare skills, not starts)."""
    return OFFSETS["evaluation starts"] + seed


def downstream_evaluation(seed: int) -> int:
    return OFFSETS["downstream evaluation"] + seed


def downstream_transfer(seed: int) -> int:
    return OFFSETS["downstream transfer"] + seed


def episode_batch(seed: int, b: int) -> int:
    return seed + BATCH_STRIDE * b


def figure_starts(seed: int) -> int:
    return OFFSETS["figure starts"] + seed


def figure_goals(seed: int) -> int:
    return OFFSETS["figure goals"] + seed
