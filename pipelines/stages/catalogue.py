"""Every stage as a :class:`~pipelines.stages.base.Stage`: how each runs on a
:class:`~pipelines.stages.base.StageContext` and what its one-line summary says. A stage's
module is imported when it runs, so listing the stages imports no torch."""

from __future__ import annotations

from pipelines.config import ConfigError, PipelineConfig
from pipelines.layout import RunLayout

from .base import Stage, StageContext, StageSummary
from .scheduler import Task

__all__ = ["STAGES", "RUN_STAGES", "stage"]


def _generate(cfg: PipelineConfig, ctx: StageContext, workers: int = 1, device: str = "cpu",
              shard: tuple[int, int] | None = None, executor: str = "local",
              max_memory: int | None = None) -> StageSummary:
    """``acgpr generate``: the dataset (``workers`` processes, or one job of an array with
    ``shard`` = (K, N))."""
    from .generate import run_generate

    s = run_generate(cfg, ctx.layout.run_dir, workers=workers, device=device, shard=shard, executor=executor,
                     progress=ctx.progress, force=ctx.force, log=ctx.log, max_memory=max_memory)
    if shard is None and not s.complete:
        raise RuntimeError(f"{s.scenes_dir}: dataset incomplete after generate; rerun to resume")
    return StageSummary("generate", s.skipped, f"{s.n_scenes} scenes, {s.n_bscans} B-scans", s)


def _build_roi(cfg: PipelineConfig, ctx: StageContext) -> StageSummary:
    from .build_roi import run_build_roi

    s = run_build_roi(cfg, ctx.layout.run_dir, force=ctx.force, workers=ctx.processes, progress=ctx.progress,
                      log=ctx.log)
    hit = (s.overall or {}).get("hit_rate")
    return StageSummary("build-roi", s.skipped, f"{s.eval_split} hit rate {hit:.1%}" if hit is not None else "", s)


def _train_classifier(cfg: PipelineConfig, ctx: StageContext) -> StageSummary:
    from .train_classifier import run_train_classifier

    s = run_train_classifier(cfg, ctx.layout.run_dir, force=ctx.force, log=ctx.log, workers=ctx.processes)
    return StageSummary("train-classifier", s["skipped"], f"accuracy {s['metrics'].get('accuracy', float('nan')):.1%}", s)


def _train_detector(cfg: PipelineConfig, ctx: StageContext, command: str = "acgpr train-detector") -> StageSummary:
    from .train_detector import run_train_detector

    s = run_train_detector(cfg, ctx.layout.run_dir, force=ctx.force, log=ctx.log, command=command)
    return StageSummary("train-detector", s["skipped"], str(s["stage_dir"]), s)


def _train_agent(cfg: PipelineConfig, ctx: StageContext, policy: str | None = None, reward: str | None = None,
                 epsilon: str = "decay", resume: bool = True) -> StageSummary:
    """Every training run the report needs (:func:`.agent_trainings.run_training`), or with
    ``policy`` the one run ``policy``-``reward``-``epsilon`` (:func:`.train_agent.run_train_agent`)."""
    if policy is None:
        if reward is not None or epsilon != "decay" or not resume:
            raise ConfigError("--reward, --epsilon and --no-resume choose one training run: give --policy too")
        from .agent_trainings import run_training

        jobs = run_training(cfg, ctx.layout.run_dir, force=ctx.force, workers=ctx.workers, log=ctx.log,
                            scheduler=ctx.scheduler)
        return StageSummary("train-agent", all(j["skipped"] for j in jobs), f"{len(jobs)} training runs", jobs)
    from .train_agent import run_train_agent

    s = run_train_agent(cfg, ctx.layout.run_dir, policy, reward or cfg.survey.reward, epsilon, force=ctx.force,
                        resume=resume, log=ctx.log)
    return StageSummary("train-agent", s["skipped"], str(s["stage_dir"]), s)


def _evaluate(cfg: PipelineConfig, ctx: StageContext) -> StageSummary:
    from .evaluate import run_evaluate

    s = run_evaluate(cfg, ctx.layout.run_dir, report_dir=ctx.report_dir, force=ctx.force, workers=ctx.workers,
                     log=ctx.log, scheduler=ctx.scheduler)
    return StageSummary("evaluate", s["skipped"], s["index"], s)


def _sweep_tasks(cfg: PipelineConfig, layout: RunLayout) -> list[Task]:
    from .sweep_datasets import sweep_tasks

    return sweep_tasks(cfg, layout)


#: Every stage, in pipeline order.
STAGES: tuple[Stage, ...] = (
    Stage("generate", "generate", (), _generate, main_cores=1),
    Stage("build-roi", "roi", ("generate",), _build_roi, main_cores=None),
    Stage("train-classifier", "classifier", ("generate", "build-roi"), _train_classifier, main_cores=1),
    Stage("train-detector", "detector", (), _train_detector, in_run=False),
    Stage("train-agent", "agent", ("generate", "build-roi", "train-classifier"), _train_agent, main_cores=0),
    Stage("evaluate", "evaluate", ("generate", "build-roi", "train-classifier", "train-agent"), _evaluate,
          main_cores=0, early_tasks=_sweep_tasks, early_inputs=("generate",)),
)
#: The stages ``acgpr run`` runs, in order.
RUN_STAGES: tuple[Stage, ...] = tuple(s for s in STAGES if s.in_run)


def stage(name: str) -> Stage:
    """The stage called ``name``; ConfigError listing the known ones otherwise."""
    for s in STAGES:
        if s.name == name:
            return s
    raise ConfigError(f"unknown stage '{name}' (known: {', '.join(s.name for s in STAGES)})")
