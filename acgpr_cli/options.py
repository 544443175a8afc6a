"""Options several commands share, declared once (Typer reads them as parameter defaults)."""

from __future__ import annotations

from pathlib import Path

import typer

PRESET = typer.Option("quick", help="Preset: smoke (the whole pipeline in miniature, for tests), quick (the default: "
                                    "the utilities world in about half an hour; docs/results.md), standard (the "
                                    "utilities world as the pipe-physics probe decided: GPU scale), pgpr (the wall "
                                    "family) or paper (the paper's world and dataset: GPU / cluster scale).")
RUN = typer.Option(None, "--run", help="Run name: the run directory is DATA_DIR/RUN (default: the preset name).")
DATA_DIR = typer.Option(Path("data"), help="Artefact root.")
REPORT_DIR = typer.Option(None, help="Where the report goes (default DATA_DIR/RUN/report).")
WORKERS = typer.Option(None, help="Processes for the training runs and sweep evaluations (default "
                                  "evaluate.workers).")
CONFIG = typer.Option([], "--config", help="TOML file of \\[section] field = value overrides (repeatable).")
SET = typer.Option([], "--set", help="Override a field: section.field=value (repeatable).")
