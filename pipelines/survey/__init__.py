"""The AC-GPR survey environment (docs/design.md section 7): sites, motion, battery, observation.

Importing ``pipelines`` registers ``acgpr/Survey-v0`` with Gymnasium::

    import gymnasium as gym
    import pipelines  # noqa: F401  (registers the id)

    env = gym.make("acgpr/Survey-v0")                                   # the shipped site bank (bank/)
    env = gym.make("acgpr/Survey-v0", run_dir="data/quick", split="train")  # a run's sites

``gym.make`` passes its keyword arguments to :func:`pipelines.stages.upstream.survey_env`
(``run_dir``, ``bank``, ``config_hash``, ``split``, ``sites``, ``config``, ``perception``,
``n_sites``, ``seed``, ``render_mode``), which opens the run, or without one a site bank
(:mod:`pipelines.stages.site_bank`; default: the one shipped in ``bank/`` beside this module), and
builds a :class:`SurveyEnv`. The env applies its own
step limit (``SurveyConfig.max_steps``), so the id has no ``max_episode_steps``.
"""

from .belief import Belief, View
from pipelines.vocabulary import CLASSES, ENV_ID

from .env import REWARD_KINDS, RM_FORMS, SurveyConfig, SurveyEnv
from .perception import Percept, Perception
from .judge import judge_belief, judge_window, window_apex
from .sites import Site, make_sites, perpendicular_distance, synthetic_site, trace_at, traces_at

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
    "perpendicular_distance",
    "synthetic_site",
    "trace_at",
    "traces_at",
    "window_apex",
]
