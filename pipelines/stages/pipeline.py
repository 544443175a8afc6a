"""``acgpr run``: every stage in order, each skipped when its cached artefacts are current.

generate -> build-roi -> train-classifier -> train-agent (every run the report needs) ->
evaluate. ``force`` names stages to redo (``"all"`` for every one); a redone stage changes the
hashes its successors read, so they redo themselves where their inputs really changed.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pipelines.config import ConfigError, PipelineConfig

__all__ = ["STAGES", "StageRun", "run_pipeline", "format_pipeline_summary"]

STAGES: tuple[str, ...] = ("generate", "build-roi", "train-classifier", "train-agent", "evaluate")



def local_processes(requested: int = 0) -> int:
    """Processes for a stage's independent local work: ``requested`` when above 0, else one
    per CPU core, at most 8."""
    return int(requested) if requested > 0 else max(1, min(8, os.cpu_count() or 1))

@dataclass
class StageRun:
    """What one stage did: its name, whether it was skipped (current), wall seconds, a detail."""

    stage: str
    skipped: bool
    seconds: float
    detail: str = ""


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
            return set(STAGES)
        if f not in STAGES:
            raise ConfigError(f"--force: unknown stage '{f}' (known: {', '.join(STAGES)}, all)")
        out.add(f)
    return out


def run_pipeline(cfg: PipelineConfig, run_dir: str | Path, force: tuple[str, ...] | list[str] = (),
                 report_dir: str | Path | None = None, workers: int | None = None, progress: bool = True,
                 log: Callable[[str], None] | None = None) -> PipelineResult:
    """Run every stage of :data:`STAGES` for ``run_dir`` (module doc)."""
    from pipelines.stages.train_classifier import run_train_classifier
    from pipelines.evaluate import sweep_points
    from pipelines.stages.agent_trainings import run_training
    from pipelines.stages.evaluate import run_evaluate
    from pipelines.stages.background_sweeps import BackgroundSweeps
    from pipelines.stages.sweep_datasets import point_dir
    from pipelines.stages.generate import run_generate
    from pipelines.stages.build_roi import run_build_roi

    forced = _forced(force)
    run_dir = Path(run_dir)
    say = log or (lambda msg: None)
    result = PipelineResult(run_dir)
    n_workers = workers if workers is not None else cfg.evaluate.workers
    cores = local_processes()

    def stage(name: str, fn) -> None:
        say(f"== {name}")
        t = time.perf_counter()
        skipped, detail = fn(name in forced)
        result.stages.append(StageRun(name, skipped, time.perf_counter() - t, detail))

    def generate(force: bool):
        s = run_generate(cfg, run_dir, progress=progress, force=force, log=say)
        if not s.complete:
            raise RuntimeError(f"{s.scenes_dir}: dataset incomplete after generate; rerun to resume")
        return s.skipped, f"{s.n_scenes} scenes, {s.n_bscans} B-scans"

    def build_roi(force: bool):
        s = run_build_roi(cfg, run_dir, force=force, workers=cores, progress=progress, log=say)
        hit = (s.overall or {}).get("hit_rate")
        return s.skipped, f"{s.eval_split} hit rate {hit:.1%}" if hit is not None else ""

    # evaluate's sweep datasets fill the cores the one-thread classifier and the trainings leave idle
    side: dict = {"left": None, "proc": None}

    def classifier(force: bool):
        points = sweep_points(cfg.evaluate)  # every point: a made one is checked current and skipped
        if cores > 1 and n_workers > 1 and any(not (point_dir(run_dir, p) / "manifest.json").exists() for p in points):
            side["proc"] = BackgroundSweeps(cfg, run_dir, list(range(len(points)))).start()
        try:
            s = run_train_classifier(cfg, run_dir, force=force, log=say, workers=cores)
        except BaseException:
            if side["proc"] is not None:
                side["proc"].stop()
                side["proc"].join()
            raise
        if side["proc"] is not None:
            side["left"] = side["proc"].stop()
        return s["skipped"], f"accuracy {s['metrics'].get('accuracy', float('nan')):.1%}"

    def agents(force: bool):
        try:
            jobs = run_training(cfg, run_dir, force=force, workers=n_workers, log=say, sweeps=True,
                                sweep_indices=side["left"])
        except BaseException:
            if side["proc"] is not None:
                side["proc"].join()
            raise
        if side["proc"] is not None:
            made = side["proc"].join()
            for o in made:
                if not o["skipped"]:
                    say(f"  sweep {o['name']}: {o['scenes']} scenes in {o['seconds']:.1f} s")
            say(f"beside the classifier: {len(made)} sweep datasets ({sum(not o['skipped'] for o in made)} generated)")
            for e in side["proc"].errors:
                say(f"beside the classifier: {e}; the evaluate stage makes what is missing")
        return all(j["skipped"] for j in jobs), f"{len(jobs)} training runs"

    def evaluate(force: bool):
        s = run_evaluate(cfg, run_dir, report_dir=report_dir, force=force, workers=n_workers, log=say)
        result.report = Path(s["index"])
        return s["skipped"], s["index"]

    for name, fn in zip(STAGES, (generate, build_roi, classifier, agents, evaluate)):
        stage(name, fn)
    return result


def format_pipeline_summary(r: PipelineResult) -> str:
    lines = [f"acgpr run: {r.run_dir}", f"  {'stage':<18}{'status':<12}{'seconds':>9}  detail"]
    for s in r.stages:
        lines.append(f"  {s.stage:<18}{'cached' if s.skipped else 'ran':<12}{s.seconds:>9.1f}  {s.detail}")
    lines.append(f"  {'total':<30}{r.total_seconds:>9.1f}")
    if r.report:
        lines.append(f"report: {r.report}")
    return "\n".join(lines)
