"""``acgpr run``: the whole pipeline, each stage skipped when its artefacts are current."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from pipelines.config import resolve_config

from . import options
from .errors import user_errors


@user_errors
def run(
    preset: str = options.PRESET,
    run_name: Optional[str] = options.RUN,
    data_dir: Path = options.DATA_DIR,
    report_dir: Optional[Path] = options.REPORT_DIR,
    workers: Optional[int] = options.WORKERS,
    config: List[Path] = options.CONFIG,
    set_: List[str] = options.SET,
    force: List[str] = typer.Option([], "--force", help="Redo a stage even when current: generate, build-roi, "
                                                        "train-classifier, train-agent, evaluate, or all "
                                                        "(repeatable)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
) -> None:
    """generate -> build-roi -> train-classifier -> train-agent -> evaluate, with a summary."""
    from pipelines.stages.pipeline import format_pipeline_summary, run_pipeline

    cfg = resolve_config(preset, config, set_)
    r = run_pipeline(cfg, data_dir / (run_name or preset), force=force, report_dir=report_dir, workers=workers,
                     progress=progress, log=lambda msg: typer.echo(msg, err=True))
    typer.echo(format_pipeline_summary(r))
