"""``acgpr make-site-bank``: pack a finished run into a site bank, the survey sites and perceptor
that ``gymnasium.make("acgpr/Survey-v0")`` uses without a run directory."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import List, Optional

import typer

from . import options
from .errors import user_errors


@user_errors
def make_site_bank(
    run: str = typer.Option(..., "--run", help="The finished run to pack: DATA_DIR/RUN (generate, build-roi, "
                                               "train-classifier done; its headline agent run gives the survey "
                                               "config when present)."),
    data_dir: Path = options.DATA_DIR,
    out: Optional[Path] = typer.Option(None, help="The bank directory to write (default DATA_DIR/RUN/site-bank; "
                                                  "the package's own: pipelines/survey/bank)."),
    split: List[str] = typer.Option(["train", "test"], "--split",
                                    help="Splits whose scenes the bank holds (repeatable; test: the test split, "
                                         "or val when the dataset has none)."),
    scenes: int = typer.Option(24, "--scenes", help="At most this many scenes per split, balanced over material "
                                                    "and fill (only scenes whose apex lies in the record)."),
    seed: int = typer.Option(0, help="Seeds which scenes are picked."),
) -> None:
    """Write sites.npz, classifier.npz + classifier.json, roi.json, survey.json, card.md and bank.json."""
    from pipelines.stages.site_bank import format_bank_summary, make_site_bank as make

    out = out if out is not None else data_dir / run / "site-bank"
    words = ["acgpr", "make-site-bank", "--run", run, "--data-dir", str(data_dir), "--out", str(out)]
    for s in (split if list(split) != ["train", "test"] else []):
        words += ["--split", s]
    words += ["--scenes", str(scenes)] if scenes != 24 else []
    words += ["--seed", str(seed)] if seed != 0 else []
    facts = make(data_dir / run, out, splits=tuple(split), max_scenes=scenes, seed=seed, command=shlex.join(words))
    typer.echo(format_bank_summary(facts, out))
