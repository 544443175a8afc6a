"""Engine throughput measurements (Mcells/s = cells x iterations x traces / seconds / 1e6), and
the native kernel's place on this machine's roofline (:mod:`.roofline`)."""

from __future__ import annotations

import time
from dataclasses import dataclass

from .examples import cylinder_bscan_2d
from .roofline import MachineRoofline, RooflineBound, grid_bound, measure_machine
from .simulate import resolve_backend, simulate


@dataclass
class BenchResult:
    device: str
    backend: str
    light_cone: bool
    traces: int
    seconds: float
    mcells_per_second: float


def bench_engine(device: str = "cpu", backend: str = "auto", traces: int = 60,
                 repeat: int = 3, light_cone: bool = True) -> BenchResult:
    """Best of ``repeat`` runs of the 60-trace cylinder B-scan on one device/backend
    (one untimed warm-up run first, to build the kernel and warm caches). Mcells/s counts the
    whole grid at every step, also where the native kernel's light cone (``light_cone``)
    skips nodes: it is the rate at which B-scans come out, comparable across backends."""
    which = resolve_backend(device, backend)  # type: ignore[arg-type]
    model = cylinder_bscan_2d()
    simulate(model, n_traces=1, device=device, backend=which)  # type: ignore[arg-type]
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(model, n_traces=traces, device=device, backend=which,  # type: ignore[arg-type]
                       light_cone=light_cone)
        if device.startswith("cuda"):
            import torch

            torch.cuda.synchronize()
        dt = time.perf_counter() - t0
        if best is None or dt < best[0]:
            best = (dt, res)
    seconds, res = best  # type: ignore[misc]
    mcells = res.traces.size * res.cells / seconds / 1e6
    return BenchResult(device, which, light_cone and which == "native", traces, seconds, mcells)


@dataclass(frozen=True)
class BenchRoofline:
    """The native kernel's whole-grid rate on the benchmark model against this machine's
    roofline (pipelines.physics.roofline; docs/roofline.md).

    gcells: the measured rate, Gcells/s; threads: the kernel's threads that had a trace;
    bound: the roofline of the model's mix of plain and PML node updates; fraction:
    gcells / bound.gcells; machine: the ceilings measured for it."""

    gcells: float
    threads: int
    bound: RooflineBound
    fraction: float
    machine: MachineRoofline


def bench_roofline(result: BenchResult, machine: MachineRoofline | None = None) -> BenchRoofline:
    """Place a whole-grid native :func:`bench_engine` result on the roofline of the benchmark
    model; ``machine`` None measures the ceilings now (:func:`measure_machine`, quick: about 1 s)."""
    from .resources import native_threads

    if result.backend != "native" or result.light_cone:
        raise ValueError("the roofline compares whole-grid native runs (light_cone=False)")
    threads = max(1, min(native_threads(), result.traces))
    machine = machine or measure_machine(threads=(1, threads), quick=True)
    model = cylinder_bscan_2d()
    nx, ny = model.shape
    bound = grid_bound(nx, ny, machine, threads, 0, model.pml_cells)
    gcells = result.mcells_per_second / 1e3
    return BenchRoofline(gcells, threads, bound, gcells / bound.gcells, machine)


def format_roofline(r: BenchRoofline) -> str:
    """One line: the fraction of the roofline, the bound and what limits it."""
    m, b = r.machine, r.bound
    return (f"roofline: native whole grid {r.gcells:.2f} Gcells/s = {r.fraction:.0%} of its "
            f"{b.gcells:.2f} Gcells/s bound ({b.limiter}-bound, working set in {b.level}; "
            f"{b.level} {m.bandwidth(b.level, r.threads):.0f} GB/s, L1 {m.bandwidth('L1', r.threads):.0f} GB/s, "
            f"FP32 {m.peak(r.threads):.0f} GFLOP/s on {r.threads} thread{'s' if r.threads > 1 else ''}; "
            "docs/roofline.md)")
