"""``acgpr evaluate``: the paper's section V from this run's artefacts -> DATA_DIR/RUN/report/."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from pipelines.config import resolve_config

from . import options
from .errors import user_errors


@user_errors
def evaluate(
    preset: str = options.PRESET,
    run: Optional[str] = options.RUN,
    data_dir: Path = options.DATA_DIR,
    report_dir: Optional[Path] = options.REPORT_DIR,
    workers: Optional[int] = options.WORKERS,
    config: List[Path] = options.CONFIG,
    set_: List[str] = options.SET,
    force: bool = typer.Option(False, "--force", help="Redo the report even when it is current."),
) -> None:
    """Figs. 7-10, Table IV, the headline comparison and P-GPR results: report/index.html, report.md,
    metrics.json, figures/."""
    from pipelines.layout import RunLayout
    from pipelines.stages import StageContext, stage

    cfg = resolve_config(preset, config, set_)
    ctx = StageContext(RunLayout(data_dir / (run or preset)), force=force,
                       workers=workers if workers is not None else cfg.evaluate.workers,
                       log=lambda msg: typer.echo(msg, err=True), report_dir=report_dir)
    s = stage("evaluate").run(cfg, ctx).result
    typer.echo(f"evaluate: {'cached' if s['skipped'] else 'written'}: {s['index']}")
