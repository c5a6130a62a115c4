"""Hierarchical control over frozen skills: a high-level SAC π^h(z | s, goal) picks a skill every K steps.

The skill policy π^l(a | s, z) of a finished skill run acts deterministically and is never updated; it
sees the skill environment's observation (the Ant's 29 numbers, the Quadruped's pixels), the high level
the whole task observation, goal included (`tasks`). The high-level action is a tanh-Gaussian sample
a ∈ (-1, 1)^D, passed to the skill policy as the unit skill z = a / ‖a‖ (METRA's skills lie on the unit
sphere). Each high-level step runs K low-level steps and is one transition of the fixed-interval semi-MDP
(`semi_mdp`)

    (s_t, a_t, R_t = Σ_{i<K} r_{t+i}, s_{t+K}),   discounted by γ per high-level step.

Over GISD skills the high level is an Equivariant SAC, which Theorem 2 of the paper makes the right model of
an invariant semi-MDP (`policy`); over METRA's, plain SAC. The run (`run`) trains it on the shared epoch loop
(`gisd.runs.loop`), and the final evaluation (`transfer`) sets its returns on every goal quadrant beside a
random unit skill every K steps and standing still, and tests how a policy trained on one quadrant transfers
to the quadrants the group maps it onto.

This module gathers the public names of those modules.
"""

from gisd.downstream.policy import HighLevelActor, HighLevelCritic, HighLevelSAC, TaskTrunk, build_high_level
from gisd.downstream.run import (
    METRIC_FIELDS,
    RESUMABLE_CHANGES,
    Downstream,
    DownstreamConfig,
    load_downstream,
    uses_equivariant_high_level,
)
from gisd.downstream.semi_mdp import (
    SemiMDPEpisodes,
    SkillRun,
    TransitionBuffer,
    load_skill_run,
    rollout,
    to_tensor,
    unit_skill,
)
from gisd.downstream.tasks import (
    QUADRANT_SIGNS,
    TASKS,
    AntMultiGoalTask,
    GoalQuadrant,
    QuadrupedGoalTask,
    QuadrupedStateGoalTask,
    Task,
    TaskEnvs,
    act_on_task_obs,
    episode_seeds,
    quadrant_label,
    quadrant_of,
    quadrant_orbit,
    stack_obs,
    take_obs,
    task_named,
)
from gisd.downstream.transfer import (
    REFERENCES,
    StandStill,
    evaluate,
    evaluate_transfer,
    orbit_test,
    return_summary,
    returns_p_value,
)

__all__ = [
    "METRIC_FIELDS",
    "QUADRANT_SIGNS",
    "REFERENCES",
    "RESUMABLE_CHANGES",
    "TASKS",
    "AntMultiGoalTask",
    "Downstream",
    "DownstreamConfig",
    "GoalQuadrant",
    "HighLevelActor",
    "HighLevelCritic",
    "HighLevelSAC",
    "QuadrupedGoalTask",
    "QuadrupedStateGoalTask",
    "SemiMDPEpisodes",
    "SkillRun",
    "StandStill",
    "Task",
    "TaskEnvs",
    "TaskTrunk",
    "TransitionBuffer",
    "act_on_task_obs",
    "build_high_level",
    "episode_seeds",
    "evaluate",
    "evaluate_transfer",
    "load_downstream",
    "load_skill_run",
    "orbit_test",
    "quadrant_label",
    "quadrant_of",
    "quadrant_orbit",
    "return_summary",
    "returns_p_value",
    "rollout",
    "stack_obs",
    "take_obs",
    "task_named",
    "to_tensor",
    "unit_skill",
    "uses_equivariant_high_level",
]
