"""The pipeline's stages, in one place (docs/design.md section 2): :data:`STAGES` (each a
:class:`Stage` with its config section, its inputs and its run), the run loop
(:mod:`.pipeline`), the worker pool they share (:mod:`.scheduler`) and the loaders of a run's
upstream artefacts (:mod:`.upstream`)."""

from .base import Stage, StageContext, StageSummary
from .catalogue import RUN_STAGES, STAGES, stage

__all__ = ["STAGES", "RUN_STAGES", "Stage", "StageContext", "StageSummary", "stage"]
