"""The AC-GPR survey environment (docs/design.md section 7): sites, motion, battery, observation.

Importing this package registers ``acgpr/Survey-v0`` with Gymnasium::

    import gymnasium as gym
    import pipelines.survey  # noqa: F401  (registers the id)

    env = gym.make("acgpr/Survey-v0", run_dir="data/quick", split="train")

``gym.make`` passes its keyword arguments to :class:`SurveyEnv` (``run_dir``, ``split``,
``sites``, ``config``, ``perception``, ``n_sites``, ``seed``, ``render_mode``). The env
applies its own step limit (``SurveyConfig.max_steps``), so the id has no
``max_episode_steps``.
"""

import gymnasium

from .belief import Belief, View
from .env import REWARD_KINDS, RM_FORMS, SurveyConfig, SurveyEnv, make_survey_env
from .perception import CLASSES, Percept, Perception
from .judge import judge_belief, judge_window, window_apex
from .sites import Site, make_sites, perpendicular_distance, synthetic_site, trace_at, traces_at

ENV_ID = "acgpr/Survey-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="pipelines.survey.env:SurveyEnv",
                       kwargs={"split": "train"})

__all__ = [
    "Belief",
    "CLASSES",
    "ENV_ID",
    "Percept",
    "Perception",
    "REWARD_KINDS",
    "RM_FORMS",
    "Site",
    "SurveyConfig",
    "SurveyEnv",
    "View",
    "judge_belief",
    "judge_window",
    "make_sites",
    "make_survey_env",
    "perpendicular_distance",
    "synthetic_site",
    "trace_at",
    "traces_at",
    "window_apex",
]
