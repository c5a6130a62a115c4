"""dm_control's Quadruped, seen in pixels from its own mirror plane: symmetric under C2 = {e, s}.

s is the sagittal mirror y → -y followed by relabelling left ↔ right legs. The package in five parts:

* `model`: the suite's quadruped.xml on a floor whose colour depends on the distance from the origin only,
  with a camera on the mirror plane (dm_control is imported when the first model is built);
* `mirror`: s on states, actions, images and positions, read off the model and checked there;
* `rendering`: the headless camera, antialiased so that rendering commutes with the flip;
* `environments`: `QuadrupedEnv` (9×64×64 pixels) and `QuadrupedStateEnv` (qpos ⊕ qvel), registered as
  `quadruped` and `quadruped-state`;
* `goal`: the downstream task on either, `QuadrupedGoalEnv` and `QuadrupedStateGoalEnv` (`quadruped-goal`,
  `quadruped-state-goal`).
"""

from gisd.envs.quadruped.environments import (
    ACTION_REPEAT,
    CONTROL_SUBSTEPS,
    EPISODE_STEPS,
    FRAME_STACK,
    RESET_JOINT_NOISE,
    QuadrupedEnv,
    QuadrupedStateEnv,
)
from gisd.envs.quadruped.goal import GOAL_RADIUS, GOAL_RANGE, QuadrupedGoalEnv, QuadrupedStateGoalEnv
from gisd.envs.quadruped.mirror import (
    C2,
    MIRROR_XY,
    SKILL_IRREPS,
    _partner,
    flip_pixels,
    quadruped_state_groups,
    sagittal_mirror,
    xy_representation,
)
from gisd.envs.quadruped.model import (
    CAMERA,
    FLOOR_HALF_SIZE,
    FLOOR_RADIUS,
    FLOOR_TEXELS,
    IMAGE_SIZE,
    SUPERSAMPLE,
    build_model,
    floor_texture,
)
from gisd.envs.quadruped.rendering import PIXEL_MEAN_TOL, PIXEL_TOL, MirrorCamera

__all__ = [
    "ACTION_REPEAT",
    "C2",
    "CAMERA",
    "CONTROL_SUBSTEPS",
    "EPISODE_STEPS",
    "FLOOR_HALF_SIZE",
    "FLOOR_RADIUS",
    "FLOOR_TEXELS",
    "FRAME_STACK",
    "GOAL_RADIUS",
    "GOAL_RANGE",
    "IMAGE_SIZE",
    "MIRROR_XY",
    "PIXEL_MEAN_TOL",
    "PIXEL_TOL",
    "RESET_JOINT_NOISE",
    "SKILL_IRREPS",
    "SUPERSAMPLE",
    "MirrorCamera",
    "QuadrupedEnv",
    "QuadrupedGoalEnv",
    "QuadrupedStateEnv",
    "QuadrupedStateGoalEnv",
    "_partner",
    "build_model",
    "flip_pixels",
    "floor_texture",
    "quadruped_state_groups",
    "sagittal_mirror",
    "xy_representation",
]
