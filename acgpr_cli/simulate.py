"""``acgpr simulate MODEL``: run a gprMax .in or acgpr TOML model, write an .npz of traces."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from pipelines.physics.model import ModelError
from pipelines.physics.output import write_result
from pipelines.physics.model_io import read_model
from pipelines.physics.resources import DEFAULT_MEMORY_FRACTION, parse_memory_size
from pipelines.physics.simulate import simulate as run_model

from .errors import user_errors

MAX_MEMORY_HELP = (f"Memory the run may use, e.g. 4G, 512M (units K, M, G, T; binary); default "
                   f"{DEFAULT_MEMORY_FRACTION:.0%} of the memory available now. A model whose "
                   f"estimated peak is larger is refused before anything big is allocated.")


def memory_option(value: Optional[str]) -> Optional[int]:
    """``--max-memory`` text -> bytes (None stays None); a bad size is a usage error."""
    if value is None:
        return None
    try:
        return parse_memory_size(value)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--max-memory") from None


@user_errors
def simulate(
    model: Path = typer.Argument(..., help="Model file: gprMax .in or acgpr .toml."),
    n: int = typer.Option(1, "-n", help="Number of traces (B-scan positions, by src/rx steps)."),
    out: Path = typer.Option(None, "--out", "-o", help="Output .npz (default: MODEL with .npz)."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    backend: str = typer.Option("auto", help="auto, native (CPU C kernel) or torch."),
    max_memory: Optional[str] = typer.Option(None, "--max-memory", help=MAX_MEMORY_HELP),
) -> None:
    """Simulate all N traces of a model in one batched run."""
    if backend not in ("auto", "native", "torch"):
        raise typer.BadParameter(f"unknown backend '{backend}' (auto, native, torch)")
    limit = memory_option(max_memory)
    m = read_model(model, max_memory=limit)
    try:
        result = run_model(m, n_traces=n, device=device, backend=backend,  # type: ignore[arg-type]
                           max_memory=limit)
    except ModelError as exc:  # errors of the run itself: name the file they come from
        msg = str(exc)
        raise ModelError(msg if msg.startswith(str(model)) else f"{model}: {msg}") from None
    path = write_result(out or model.with_suffix(".npz"), result)
    per = result.n_receivers
    rows = (f"{result.traces.shape[0] // per} trace(s) x {per} receivers" if per > 1
            else f"{result.traces.shape[0]} trace(s)")
    typer.echo(f"{rows} x {result.iterations} iterations, "
               f"dt = {result.dt:.6g} s, {result.seconds:.2f} s "
               f"({result.mcells_per_second:.0f} Mcells/s) -> {path}")
