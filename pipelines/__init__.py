"""acgpr: the autonomous cognitive GPR (docs/design.md).

Importing the package registers the survey environment's Gymnasium id ``acgpr/Survey-v0``
(:data:`pipelines.vocabulary.ENV_ID`) as soon as Gymnasium is imported, before or after this
package (:mod:`pipelines.gym_registration`); ``gym.make`` calls
:func:`pipelines.stages.upstream.survey_env` with its keyword arguments.
"""

from pipelines.gym_registration import register_when_gymnasium_loads as _register

_register()
