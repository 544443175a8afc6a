"""``acgpr build-roi``: calibrate the RoI detector on the training split, score it, draw Fig. 5."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from pipelines.config import resolve_config
from pipelines.layout import RunLayout
from pipelines.stages import StageContext, stage
from pipelines.stages.pipeline import local_processes

from . import options
from .errors import user_errors


@user_errors
def build_roi(
    preset: str = options.PRESET,
    run: Optional[str] = typer.Option(None, help="Run name: reads DATA_DIR/RUN/scenes, writes DATA_DIR/RUN/roi "
                                                 "(default: the preset name)."),
    data_dir: Path = options.DATA_DIR,
    workers: int = typer.Option(0, help="Processes for the calibration grid (0: one per CPU core, at most 8)."),
    config: List[Path] = options.CONFIG,
    set_: List[str] = options.SET,
    force: bool = typer.Option(False, "--force", help="Redo the stage even when its artefacts are current."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress bars."),
) -> None:
    """Calibrate the Renyi/Otsu RoI detector and reward weights on the training split; score it on the
    test split: roi.json, metrics.json, fig5_examples.png, hit_rate_by_medium_material.png."""
    from pipelines.stages.build_roi import format_summary

    cfg = resolve_config(preset, config, set_)
    ctx = StageContext(RunLayout(data_dir / (run or preset)), force=force, processes=local_processes(workers),
                       progress=progress, log=lambda msg: typer.echo(msg, err=True))
    typer.echo(format_summary(stage("build-roi").run(cfg, ctx).result))
