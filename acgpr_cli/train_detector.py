"""``acgpr train-detector``: the learned B-scan detector -> data/<run>/detector (and, with
--ship, into the package as the model ``acgpr detect`` uses by default)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer

from . import options
from .errors import user_errors


def _f(v) -> str:
    return "n/a" if v is None else f"{v:.3f}"


@user_errors
def train_detector(
    preset: str = typer.Option("pgpr", help="Preset: pgpr (simulation pretraining, ~20 min), pgpr-long (the "
                                            "shipped model: real labels only, the dense head, ~1 h) or finetune "
                                            "(the shipped model fine-tuned on the labelled folder "
                                            "detector.pgpr_root, P-GPR's layout, <= 20 min)."),
    run: Optional[str] = typer.Option(None, help="Run name: reads DATA_DIR/RUN/scenes (acgpr generate --preset "
                                                 "pgpr; not needed by pgpr-long), writes DATA_DIR/RUN/detector "
                                                 "(default: the preset name)."),
    data_dir: Path = options.DATA_DIR,
    config: List[Path] = options.CONFIG,
    set_: List[str] = options.SET,
    force: bool = typer.Option(False, "--force", help="Retrain even when the stage is current."),
    ship: bool = typer.Option(False, "--ship", help="Copy the fine-tuned model and its card into the package "
                                                    "(pipelines/detector/models/)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Print training progress."),
    rescore: bool = typer.Option(False, "--rescore", help="Do not train: score the run's trained model on P-GPR "
                                                          "val again as the stage does today (box suppression, "
                                                          "threshold), rewriting its model file, card and metrics."),
) -> None:
    """Train the learned detector on P-GPR train (after pretraining on simulated walls unless
    detector.pretrain_steps = 0) and score every experiment on P-GPR val."""
    from pipelines.config import resolve_config
    from pipelines.layout import RunLayout
    from pipelines.stages import StageContext, stage
    from pipelines.stages.train_detector import ship_model

    if rescore:
        from pipelines.stages.train_detector import rescore_stage

        stage_dir = RunLayout(data_dir / (run or preset)).detector
        rescore_stage(stage_dir, "acgpr " + " ".join(sys.argv[1:]), say=typer.echo)
        if ship:
            typer.echo(f"  shipped -> {ship_model(stage_dir)}")
        return
    cfg = resolve_config(preset, config, set_)
    ctx = StageContext(RunLayout(data_dir / (run or preset)), force=force,
                       log=(lambda msg: typer.echo(msg, err=True)) if progress else (lambda msg: None))
    summary = stage("train-detector").run(cfg, ctx, command="acgpr " + " ".join(sys.argv[1:])).result
    ex = summary["metrics"]["experiments"]
    typer.echo(f"train-detector: {summary['stage_dir']} {'skipped (current)' if summary['skipped'] else 'trained'}")
    for name, e in ex.items():
        v = e["val"]
        typer.echo(f"  {name:22s} val: mAP@0.5 {_f(v['map50'])}, P {_f(v['precision'])}, R {_f(v['recall'])} "
                   f"(IoU 0.5, score {v['score_threshold']:.3f}); one-to-one IoU 0.3: R "
                   f"{_f(v['one_to_one_iou30']['recall'])}, P {_f(v['one_to_one_iou30']['precision'])}")
    if ship:
        typer.echo(f"  shipped -> {ship_model(summary['stage_dir'])}")
