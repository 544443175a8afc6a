"""Typed configurations and presets (smoke, quick, paper) of the pipeline's stages.

Every field can be overridden from the command line (``--set generate.n_traces=32``; a field
of an embedded config by its path, ``--set agent.dqn.epsilon.end=0.1``) or a TOML file
(``[agent.dqn]`` tables); :func:`apply_overrides` does that with type checks and names a bad
field.

The settings layer sits at the ground of acgpr: it imports nothing of acgpr and nothing heavy
(no torch), so every layer above can read it. One module per section; presets are data
(:mod:`.presets`).
"""

from .agents import (EPSILON_SCHEDULES, IMAGE_STORAGE, LOSSES, MOVED_AGENT_FIELDS, NETWORK_KINDS, PAPER_DQN, PAPER_EPISODES,
                     QUICK_DQN, QUICK_EPSILON, QUICK_QLEARNING, RESUMABLE_FIELDS, STAGE_OWNED_DQN_FIELDS, UNITS,
                     AgentConfig, DQNConfig, EpsilonSchedule, QLearningConfig)
from .errors import ConfigError
from .evaluate import EvaluateConfig
from .generate import (FAMILIES, STORE_DTYPES, WALL_TYPES, WINDOW_FIELDS, WINDOW_RULES, GenerateConfig, WallConfig,
                       dataset_fields)
from .overrides import apply_overrides, config_dict, load_overrides, parse_sets, resolve_config
from .perception import (CROP_PLANES, CROP_ROWS, REFINE_KINDS, ROI_REFINE_FIELDS, ClassifierConfig, DetectorConfig,
                         RoiConfig, check_crop_layout)
from .pipeline import PipelineConfig
from .presets import PRESETS, preset
from .world import WORLDS, ScenesConfig
from .survey import BELIEF_PROBABILITIES, REWARD_KINDS, RM_FORMS, START_MODES, SurveyConfig, SurveyStageConfig
