"""``acgpr generate``: simulate the scene dataset into data/<run>/scenes (resumable)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from pipelines.config import resolve_config
from pipelines.layout import RunLayout
from pipelines.stages import StageContext, stage
from pipelines.stages.generate import format_summary
from pipelines.generate.shards import parse_shard

from . import options
from .errors import user_errors
from .simulate import MAX_MEMORY_HELP, memory_option


@user_errors
def generate(
    preset: str = options.PRESET,
    run: Optional[str] = typer.Option(None, help="Run name: writes DATA_DIR/RUN/scenes (default: the preset name)."),
    data_dir: Path = options.DATA_DIR,
    workers: int = typer.Option(1, help="Worker processes (the CPU threads are split between them)."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    shard: Optional[str] = typer.Option(None, help="Do only job K of N (K/N, 1-based), for job arrays."),
    executor: str = typer.Option("local", help="local (process pool) or ray (one Ray task per shard)."),
    config: List[Path] = options.CONFIG,
    set_: List[str] = options.SET,
    force: bool = typer.Option(False, "--force", help="Discard what is there and regenerate."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    max_memory: Optional[str] = typer.Option(None, "--max-memory", help=MAX_MEMORY_HELP + " Shared by the "
                                             "worker processes; checked on the largest scene before any runs."),
) -> None:
    """Generate the B-scan dataset: npz shards, manifest.json, scenes.csv, card.md, examples.png."""
    cfg = resolve_config(preset, config, set_)
    limit = memory_option(max_memory)
    ctx = StageContext(RunLayout(data_dir / (run or preset)), force=force, progress=progress,
                       log=lambda msg: typer.echo(msg, err=True))
    s = stage("generate").run(cfg, ctx, workers=workers, device=device, shard=parse_shard(shard), executor=executor,
                              max_memory=limit)
    typer.echo(format_summary(s.result))
