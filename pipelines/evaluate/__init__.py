"""Evaluation (docs/design.md section 9): the paper's section V figures and tables from a run's
own artefacts, the headline comparison's tables, real-data results, and the report (the stage
is :mod:`pipelines.stages.evaluate`)."""

from .convergence import convergence_index, moving_average, steps_to_convergence
from .paper import compare_trend, trend
from .sweeps import SweepPoint, sweep_generate_config, sweep_points

__all__ = ["SweepPoint", "sweep_points", "sweep_generate_config", "moving_average", "convergence_index",
           "steps_to_convergence", "trend", "compare_trend"]
