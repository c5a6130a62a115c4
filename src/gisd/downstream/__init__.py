"""Downstream tasks over frozen skills: a high-level SAC that picks a skill every K steps, the transfer
of a policy trained on one quadrant of goals to the others, and the Fourier-skill figure."""

from gisd.downstream.hierarchical import (
    TASKS,
    Downstream,
    DownstreamConfig,
    GoalQuadrant,
    HighLevelSAC,
    SemiMDPEpisodes,
    SkillRun,
    TaskEnvs,
    build_high_level,
    evaluate,
    evaluate_transfer,
    load_downstream,
    load_skill_run,
    rollout,
    unit_skill,
)

__all__ = [
    "TASKS",
    "Downstream",
    "DownstreamConfig",
    "GoalQuadrant",
    "HighLevelSAC",
    "SemiMDPEpisodes",
    "SkillRun",
    "TaskEnvs",
    "build_high_level",
    "evaluate",
    "evaluate_transfer",
    "load_downstream",
    "load_skill_run",
    "rollout",
    "unit_skill",
]
