"""``acgpr simulate MODEL``: run a gprMax .in or acgpr TOML model, write an .npz of traces."""

from __future__ import annotations

from pathlib import Path

import typer

from pipelines.physics.output import write_result
from pipelines.physics.model_io import read_model
from pipelines.physics.simulate import simulate as run_model

from .errors import user_errors


@user_errors
def simulate(
    model: Path = typer.Argument(..., help="Model file: gprMax .in or acgpr .toml."),
    n: int = typer.Option(1, "-n", help="Number of traces (B-scan positions, by src/rx steps)."),
    out: Path = typer.Option(None, "--out", "-o", help="Output .npz (default: MODEL with .npz)."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    backend: str = typer.Option("auto", help="auto, native (CPU C kernel) or torch."),
) -> None:
    """Simulate all N traces of a model in one batched run."""
    if backend not in ("auto", "native", "torch"):
        raise typer.BadParameter(f"unknown backend '{backend}' (auto, native, torch)")
    m = read_model(model)
    result = run_model(m, n_traces=n, device=device, backend=backend)  # type: ignore[arg-type]
    path = write_result(out or model.with_suffix(".npz"), result)
    typer.echo(f"{result.traces.shape[0]} trace(s) x {result.iterations} iterations, "
               f"dt = {result.dt:.6g} s, {result.seconds:.2f} s "
               f"({result.mcells_per_second:.0f} Mcells/s) -> {path}")
