"""``acgpr train-classifier``: train the Table II material CNN on RoI crops -> data/<run>/classifier."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from pipelines.layout import RunLayout
from pipelines.stages import StageContext, stage
from pipelines.config import resolve_config
from pipelines.stages.pipeline import local_processes

from . import options
from .errors import user_errors


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


@user_errors
def train_classifier(
    preset: str = options.PRESET,
    run: Optional[str] = typer.Option(None, help="Run name: reads DATA_DIR/RUN/scenes and roi, writes "
                                                 "DATA_DIR/RUN/classifier (default: the preset name)."),
    data_dir: Path = options.DATA_DIR,
    config: List[Path] = options.CONFIG,
    set_: List[str] = options.SET,
    force: bool = typer.Option(False, "--force", help="Retrain even when the stage is current."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Print per-epoch progress."),
    workers: int = typer.Option(0, help="Processes that cut the survey windows (classifier.survey_sites > 0; "
                                        "0: one per CPU core, at most 8)."),
) -> None:
    """Train the material classifier: model.pt, classifier.json, history.csv, metrics.json, figures."""
    cfg = resolve_config(preset, config, set_)
    log = (lambda msg: typer.echo(msg, err=True)) if progress else None
    ctx = StageContext(RunLayout(data_dir / (run or preset)), force=force, processes=local_processes(workers),
                       log=log or (lambda msg: None))
    summary = stage("train-classifier").run(cfg, ctx).result
    m = summary["metrics"]
    state = "skipped (current)" if summary["skipped"] else f"trained in {summary['timings'].get('total_s', 0):.1f} s"
    typer.echo(f"train-classifier: {summary['stage_dir']} {state}")
    typer.echo(f"  {m['evaluated_split']} split, n = {m['n']}: accuracy {_pct(m['accuracy'])}, "
               f"metal vs non-metal {_pct(m['metal_vs_nonmetal_accuracy'])}, "
               f"PVC vs concrete {_pct(m['pvc_vs_concrete_accuracy'])}")
    if m.get("on_truth_crops"):
        t = m["on_truth_crops"]
        typer.echo(f"  same model on truth-box crops: accuracy {_pct(t['accuracy'])}, "
                   f"metal vs non-metal {_pct(t['metal_vs_nonmetal_accuracy'])}")
    sw = m.get("survey_windows")
    if sw:
        typer.echo("  survey windows: " + ", ".join(
            f"{split} {w['n']} with an RoI, accuracy {_pct(w.get('accuracy'))}" for split, w in sw.items()
            if split in ("train", "val", "test") and w["n"]))
    if m["evaluated_split"] != "test":
        typer.echo(f"  note: {m['note']}")
