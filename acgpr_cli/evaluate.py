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
    from pipelines.stages.evaluate import run_evaluate

    cfg = resolve_config(preset, config, set_)
    s = run_evaluate(cfg, data_dir / (run or preset), report_dir=report_dir, force=force, workers=workers,
                     log=lambda msg: typer.echo(msg, err=True))
    typer.echo(f"evaluate: {'cached' if s['skipped'] else 'written'}: {s['index']}")
