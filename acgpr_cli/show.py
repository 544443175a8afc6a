"""``acgpr show``: a PNG of one generated B-scan with its labels and ground-truth box."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from pipelines.config import ConfigError
from pipelines.generate.card import render_bscan
from pipelines.generate.shards import find_scene

from .errors import user_errors


@user_errors
def show(
    source: Path = typer.Argument(..., help="A scenes directory (data/RUN/scenes) or one shard .npz."),
    index: int = typer.Option(0, "--index", "-i", help="Scene index (scene_id) to show."),
    freq: Optional[int] = typer.Option(None, "--freq", "-f", help="Frequency index (default: the middle one)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output PNG (default: scene-INDEX.png)."),
    raw: bool = typer.Option(False, "--raw", help="Draw the traces as stored (default: mean trace removed)."),
) -> None:
    """Draw one B-scan of a generated dataset, with its factors and RoI ground truth."""
    path, data, pos = find_scene(source, index)
    n_freq = data["traces"].shape[1]
    k = n_freq // 2 if freq is None else freq
    if not 0 <= k < n_freq:
        raise ConfigError(f"--freq {k} is out of range: {path} has {n_freq} frequencies (0 to {n_freq - 1})")
    target = out or Path(f"scene-{index:05d}.png")
    render_bscan(data, pos, k, target, source=path.name, raw=raw)
    typer.echo(f"scene {index}, {data['frequencies'][k] / 1e6:g} MHz -> {target}")
