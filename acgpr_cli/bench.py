"""``acgpr bench``: FDTD throughput on this machine (CPU backends, and CUDA when present)."""

from __future__ import annotations

import typer

from pipelines.physics.bench import bench_engine, bench_roofline, format_roofline

from .errors import user_errors


@user_errors
def bench(
    traces: int = typer.Option(60, help="Traces in the benchmark B-scan."),
    repeat: int = typer.Option(3, help="Timed runs per backend (best is reported)."),
    torch_cpu: bool = typer.Option(True, help="Also time the PyTorch CPU backend."),
    roofline: bool = typer.Option(True, help="Measure this machine's roofline (a second or two) and place "
                                  "the native whole-grid run on it."),
    roofline_cache: bool = typer.Option(True, help="Take the best of this run's ceilings and those "
                                        "of earlier runs (kept in the cache directory)."),
) -> None:
    """Time the 60-trace cylinder_Bscan_2D model (120 x 105 cells, 637 iterations): the native
    backend's kernels (trace lanes, the default, and one trace per task) with their light cone and
    over the whole grid, and the torch backend; then the default kernel's whole-grid run's
    fraction of this machine's roofline (docs/roofline.md)."""
    import torch

    runs = [("cpu", "native", k, cone) for k in ("lanes", "trace") for cone in (True, False)]
    if torch_cpu:
        runs.append(("cpu", "torch", "", False))
    if torch.cuda.is_available():
        runs.append(("cuda", "torch", "", False))
    typer.echo(f"{'device':<8}{'backend':<9}{'kernel':<8}{'grid':<12}{'traces':>7}{'seconds':>10}{'Mcells/s':>11}")
    done = {}
    for device, backend, kernel, cone in runs:
        try:
            r = bench_engine(device, backend, traces, repeat, light_cone=cone, kernel=kernel or "auto")
        except Exception as exc:  # a backend that cannot run here is reported, not fatal
            typer.echo(f"{device:<8}{backend:<9}  unavailable: {exc}")
            continue
        done[(device, backend, r.kernel, cone)] = r
        grid = "light cone" if r.light_cone else "whole"
        typer.echo(f"{r.device:<8}{r.backend:<9}{r.kernel or '-':<8}{grid:<12}{r.traces:>7}{r.seconds:>10.3f}"
                   f"{r.mcells_per_second:>11.0f}")
    for cone in (True, False):
        lanes, trace = done.get(("cpu", "native", "lanes", cone)), done.get(("cpu", "native", "trace", cone))
        if lanes and trace and lanes.kernel != trace.kernel:
            typer.echo(f"lanes / trace, {'light cone' if cone else 'whole grid'}: "
                       f"{trace.seconds / lanes.seconds:.2f}x")
    whole = done.get(("cpu", "native", "lanes", False)) or done.get(("cpu", "native", "trace", False))
    typer.echo("Mcells/s: grid cells x iterations x traces / seconds, the whole grid counted also where the "
               "light cone skips nodes (docs/design.md section 3)")
    if roofline and whole is not None:
        typer.echo(format_roofline(bench_roofline(whole, cache=roofline_cache)))
