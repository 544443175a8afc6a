"""acgpr: the autonomous cognitive GPR (docs/design.md).

Importing the package registers the survey environment's Gymnasium id ``acgpr/Survey-v0``
(:data:`pipelines.vocabulary.ENV_ID`); ``gym.make`` calls
:func:`pipelines.stages.upstream.survey_env` with its keyword arguments.
"""

import gymnasium as _gymnasium

from pipelines.vocabulary import ENV_ID as _ENV_ID

if _ENV_ID not in _gymnasium.registry:
    _gymnasium.register(id=_ENV_ID, entry_point="pipelines.stages.upstream:survey_env", kwargs={"split": "train"})
