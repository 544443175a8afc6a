"""The protocol every stage follows: a :class:`Stage` names its config section and the stages
whose artefacts it reads, and runs on a :class:`StageContext`, returning a
:class:`StageSummary`. ``acgpr run`` is a loop over :data:`pipelines.stages.STAGES`; each
``acgpr <stage>`` command calls the same object (docs/design.md section 2)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from pipelines.config import PipelineConfig
from pipelines.layout import RunLayout

from .scheduler import Scheduler, Task

__all__ = ["Stage", "StageContext", "StageSummary"]


def _quiet(msg: str) -> None:
    return None


@dataclass(frozen=True)
class StageContext:
    """What a stage run gets besides the config."""

    layout: RunLayout
    """The run directory's paths (``data/<run>/``)."""
    force: bool = False
    """Redo the stage even when its manifest says its artefacts are current."""
    processes: int = 1
    """Local processes for the stage's own independent work (calibration grid, survey windows);
    the results do not depend on it."""
    workers: int = 1
    """Processes for the training runs, the comparison's methods and the sweep evaluations
    (``evaluate.workers`` unless the command line says otherwise)."""
    progress: bool = False
    """Show progress bars."""
    log: Callable[[str], None] = _quiet
    """Where progress lines go (the CLI: stderr)."""
    scheduler: Scheduler | None = None
    """The run's worker pool, shared by the stages of one ``acgpr run`` (None: a stage makes its
    own when it needs one)."""
    report_dir: Path | None = None
    """The evaluate stage's report directory (None: ``data/<run>/report``)."""


@dataclass(frozen=True)
class StageSummary:
    """What one stage run did."""

    stage: str
    """The stage's name (its command)."""
    skipped: bool
    """Its artefacts were current: nothing was redone."""
    detail: str
    """One line for the run's summary table."""
    result: Any = field(repr=False, default=None)
    """The stage's own summary (a dataclass or dict its command prints from)."""


@dataclass(frozen=True)
class Stage:
    """One stage of the pipeline (module doc)."""

    name: str
    """Its command and ``--force`` name, e.g. ``"build-roi"``."""
    section: str
    """The config section it reads, e.g. ``"roi"``."""
    inputs: tuple[str, ...]
    """The stages whose artefacts it reads."""
    run: Callable[..., StageSummary]
    """``run(cfg, ctx, **options) -> StageSummary``; ``options`` are the stage's own command-line
    options (generate's shard and executor, train-agent's policy, ...)."""
    in_run: bool = True
    """Whether ``acgpr run`` runs it (train-detector works on another preset and is run alone)."""
    main_cores: int | None = 1
    """Cores its work in the main process keeps busy while it runs (0: its work is the
    scheduler's tasks; None: every core); ``acgpr run`` lets the scheduler use the rest."""
    early_tasks: Callable[[PipelineConfig, RunLayout], list[Task]] | None = None
    """Tasks of this stage that need only the artefacts of ``early_inputs``: ``acgpr run`` gives
    them to the scheduler as soon as those exist, to fill the cores earlier stages leave idle."""
    early_inputs: tuple[str, ...] = ()
