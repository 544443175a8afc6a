"""``acgpr run``: every stage of :data:`~pipelines.stages.catalogue.RUN_STAGES` in order, each
skipped when its cached artefacts are current.

generate -> build-roi -> train-classifier -> train-agent (every run the report needs) ->
evaluate. ``force`` names stages to redo (``"all"`` for every one); a redone stage changes the
hashes its successors read, so they redo themselves where their inputs really changed. One
:class:`~pipelines.stages.scheduler.Scheduler` of ``evaluate.workers`` processes serves the
whole run: a stage's early tasks (the evaluate stage's sweep datasets) are queued as soon as
their inputs exist and run on the cores the stage in the main process leaves idle
(docs/design.md section 2).
"""

from __future__ import annotations

import os
import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pipelines.config import ConfigError, PipelineConfig
from pipelines.layout import RunLayout

from .base import StageContext, StageSummary
from .catalogue import RUN_STAGES
from .scheduler import Scheduler

__all__ = ["STAGE_NAMES", "StageRun", "PipelineResult", "run_pipeline", "format_pipeline_summary", "local_processes"]

#: The names of the stages ``acgpr run`` runs, in order (``--force`` takes these).
STAGE_NAMES: tuple[str, ...] = tuple(s.name for s in RUN_STAGES)


def local_processes(requested: int = 0) -> int:
    """Processes for a stage's independent local work: ``requested`` when above 0, else one
    per CPU core, at most 8."""
    return int(requested) if requested > 0 else max(1, min(8, os.cpu_count() or 1))


@dataclass
class StageRun:
    """What one stage did in a run: its summary and wall seconds."""

    summary: StageSummary
    seconds: float

    @property
    def stage(self) -> str:
        return self.summary.stage

    @property
    def skipped(self) -> bool:
        return self.summary.skipped

    @property
    def detail(self) -> str:
        return self.summary.detail


@dataclass
class PipelineResult:
    run_dir: Path
    stages: list[StageRun] = field(default_factory=list)
    report: Path | None = None

    @property
    def total_seconds(self) -> float:
        return sum(s.seconds for s in self.stages)


def _forced(force: tuple[str, ...] | list[str]) -> set[str]:
    out = set()
    for f in force:
        if f == "all":
            return set(STAGE_NAMES)
        if f not in STAGE_NAMES:
            raise ConfigError(f"--force: unknown stage '{f}' (known: {', '.join(STAGE_NAMES)}, all)")
        out.add(f)
    return out


def run_pipeline(cfg: PipelineConfig, run_dir: str | Path, force: tuple[str, ...] | list[str] = (),
                 report_dir: str | Path | None = None, workers: int | None = None, progress: bool = True,
                 log: Callable[[str], None] | None = None) -> PipelineResult:
    """Run every stage of :data:`STAGE_NAMES` for ``run_dir`` (module doc)."""
    forced = _forced(force)
    layout = RunLayout(run_dir)
    say = log or (lambda msg: None)
    result = PipelineResult(layout.run_dir)
    n_workers = max(1, int(workers if workers is not None else cfg.evaluate.workers))
    cores = local_processes()
    # one worker process = everything in this process, as every stage does alone
    sharing = n_workers > 1 and cores > 1
    done: set[str] = set()
    queued: set[str] = set()
    with (Scheduler(n_workers) if sharing else nullcontext()) as scheduler:
        for st in RUN_STAGES:
            if scheduler is not None:
                for later in RUN_STAGES:
                    if later.early_tasks and later.name not in queued and set(later.early_inputs) <= done:
                        scheduler.submit(later.early_tasks(cfg, layout))
                        queued.add(later.name)
                scheduler.set_limit(n_workers if st.main_cores == 0 else
                                    0 if st.main_cores is None else cores - st.main_cores)
            say(f"== {st.name}")
            ctx = StageContext(layout, force=st.name in forced, processes=cores, workers=n_workers,
                               progress=progress, log=say, scheduler=scheduler,
                               report_dir=Path(report_dir) if report_dir is not None else None)
            t = time.perf_counter()
            summary = st.run(cfg, ctx)
            result.stages.append(StageRun(summary, time.perf_counter() - t))
            done.add(st.name)
    evaluate = result.stages[-1].summary
    result.report = Path(evaluate.result["index"]) if evaluate.stage == "evaluate" else None
    return result


def format_pipeline_summary(r: PipelineResult) -> str:
    lines = [f"acgpr run: {r.run_dir}", f"  {'stage':<18}{'status':<12}{'seconds':>9}  detail"]
    for s in r.stages:
        lines.append(f"  {s.stage:<18}{'cached' if s.skipped else 'ran':<12}{s.seconds:>9.1f}  {s.detail}")
    lines.append(f"  {'total':<30}{r.total_seconds:>9.1f}")
    if r.report:
        lines.append(f"report: {r.report}")
    return "\n".join(lines)
