"""The evaluate stage's controlled-factor datasets (Figs. 7-8): one small generated dataset per
sweep point under ``evaluate/sweeps/<point>/``, made by the generate stage from the run's own
generate section with one factor pinned (:func:`pipelines.evaluate.sweeps.sweep_generate_config`).
Each point's dataset is seeded by its index alone, so it is the same whichever process makes it."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

from pipelines.config import PipelineConfig
from pipelines.evaluate.sweeps import SweepPoint, sweep_generate_config, sweep_points
from pipelines.layout import SWEEPS_DIR, RunLayout
from pipelines.stages.scheduler import Task

__all__ = ["point_dir", "generate_sweep_point", "sweep_point_task", "generate_sweeps", "sweep_tasks", "sweep_keys",
           "SWEEP_PRIORITY"]

#: Behind the training runs in a shared scheduler.
SWEEP_PRIORITY = 1


def sweep_keys(cfg: PipelineConfig) -> list[str]:
    """The scheduler keys of the sweep points' dataset tasks, in point order."""
    return [f"sweep:{i}" for i in range(len(sweep_points(cfg.evaluate)))]


def sweep_tasks(cfg: PipelineConfig, layout: RunLayout) -> list[Task]:
    """One task per sweep point whose dataset is not made yet (:func:`sweep_point_task`): the
    evaluate stage's early work, which needs only the generate stage's dataset."""
    points = sweep_points(cfg.evaluate)
    return [Task(key, sweep_point_task, (cfg, str(layout.run_dir), i), priority=SWEEP_PRIORITY)
            for i, key in enumerate(sweep_keys(cfg)) if not RunLayout(point_dir(layout.run_dir, points[i])).dataset_manifest.exists()]


def point_dir(run_dir: Path, point: SweepPoint) -> Path:
    return Path(run_dir) / SWEEPS_DIR / point.name


def generate_sweep_point(cfg: PipelineConfig, run_dir: str | Path, index: int, force: bool = False) -> dict:
    """Make (or find cached) the dataset of sweep point ``index`` of :func:`sweep_points` with
    the generate stage; its dict (factor, value, medium, name, scenes, skipped, seconds,
    manifest sha256)."""
    from pipelines.artefacts import sha256_of
    from pipelines.stages.generate import run_generate

    p = sweep_points(cfg.evaluate)[index]
    pcfg = replace(cfg, generate=sweep_generate_config(cfg.generate, p, cfg.evaluate, index=index))
    s = run_generate(pcfg, point_dir(Path(run_dir), p), progress=False, force=force)
    if not s.complete:
        raise RuntimeError(f"{point_dir(Path(run_dir), p)}: the sweep dataset is incomplete ({s.messages[-1:]})")
    return {"factor": p.factor, "value": p.value, "medium": p.medium, "name": p.name,
            "scenes": s.n_scenes, "skipped": s.skipped, "seconds": s.wall_seconds,
            "manifest_sha256": sha256_of(s.manifest)}


def sweep_point_task(cfg: PipelineConfig, run_dir: str, index: int) -> dict:
    """Sweep point ``index``'s dataset made in a worker process with one compute thread, from
    the config the evaluate stage reads (the run's own dataset's generate section): what
    run's scheduler runs for each point (:func:`sweep_tasks`)."""
    from pipelines.generate.dataset import with_dataset_config
    from pipelines.generate.executors import set_threads

    set_threads(1)
    return generate_sweep_point(with_dataset_config(cfg, run_dir), run_dir, index)


def generate_sweeps(cfg: PipelineConfig, run_dir: str | Path, force: bool = False,
                    log: Callable[[str], None] | None = None) -> list[dict]:
    """Make (or find cached) the dataset of every sweep point, in this process
    (:func:`generate_sweep_point`); one dict per point."""
    say = log or (lambda msg: None)
    out = []
    n = len(sweep_points(cfg.evaluate))
    t_all = time.perf_counter()
    for i in range(n):
        out.append(o := generate_sweep_point(cfg, run_dir, i, force))
        if not o["skipped"]:
            say(f"  sweep {i + 1}/{n} {o['name']}: {o['scenes']} scenes in {o['seconds']:.1f} s")
    n_new = sum(not o["skipped"] for o in out)
    say(f"sweeps: {n} points ({n_new} generated, {n - n_new} cached) in {time.perf_counter() - t_all:.1f} s")
    return out
