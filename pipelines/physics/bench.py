"""Engine throughput measurements (Mcells/s = cells x iterations x traces / seconds / 1e6), and
the native kernel's place on this machine's roofline (:mod:`.roofline`)."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from pipelines.native_build import cache_dir

from .examples import cylinder_bscan_2d
from .roofline import (MachineRoofline, RooflineBound, best_of, grid_bound, machine_from_dict,
                       machine_to_dict, measure_machine)
from .simulate import resolve_backend, simulate


@dataclass
class BenchResult:
    """One backend's best run: ``kernel`` is the native kernel that ran ("lanes" or "trace"),
    "" for torch."""

    device: str
    backend: str
    light_cone: bool
    traces: int
    seconds: float
    mcells_per_second: float
    kernel: str = ""


def bench_engine(device: str = "cpu", backend: str = "auto", traces: int = 60,
                 repeat: int = 3, light_cone: bool = True, kernel: str = "auto") -> BenchResult:
    """Best of ``repeat`` runs of the 60-trace cylinder B-scan on one device/backend
    (one untimed warm-up run first, to build the kernel and warm caches). Mcells/s counts the
    whole grid at every step, also where the native kernel's light cone (``light_cone``)
    skips nodes: it is the rate at which B-scans come out, comparable across backends.
    kernel: the native kernel ("auto", "lanes", "trace"; pipelines.physics.solver_native)."""
    which = resolve_backend(device, backend)  # type: ignore[arg-type]
    model = cylinder_bscan_2d()
    simulate(model, n_traces=1, device=device, backend=which)  # type: ignore[arg-type]
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(model, n_traces=traces, device=device, backend=which,  # type: ignore[arg-type]
                       light_cone=light_cone, native_kernel=kernel)
        if device.startswith("cuda"):
            import torch

            torch.cuda.synchronize()
        dt = time.perf_counter() - t0
        if best is None or dt < best[0]:
            best = (dt, res)
    seconds, res = best  # type: ignore[misc]
    mcells = res.traces.size * res.cells / seconds / 1e6
    ran = ""
    if which == "native":
        from .solver_native import choose_kernel
        from .compiled import compile_model, trace_set

        ran = kernel if kernel != "auto" else choose_kernel(trace_set([compile_model(model)], traces))
    return BenchResult(device, which, light_cone and which == "native", traces, seconds, mcells, ran)


@dataclass(frozen=True)
class BenchRoofline:
    """The native kernel's whole-grid rate on the benchmark model against this machine's
    roofline (pipelines.physics.roofline; docs/roofline.md).

    gcells: the measured rate, Gcells/s; threads: the kernel's threads that had a trace;
    bound: the roofline of the model's mix of plain and PML node updates; fraction:
    gcells / bound.gcells; machine: the ceilings used; ceilings: where they come from."""

    gcells: float
    threads: int
    bound: RooflineBound
    fraction: float
    machine: MachineRoofline
    ceilings: str = "measured now"


def _ceilings_path(threads: tuple[int, ...]) -> Path:
    try:
        cpu = next((ln for ln in Path("/proc/cpuinfo").read_text().splitlines()
                    if ln.startswith("model name")), "")
    except OSError:
        cpu = ""
    from .native.roofline_loader import SOURCE

    key = hashlib.sha256(f"{cpu}|{os.cpu_count()}|{threads}|".encode() + SOURCE.read_bytes()).hexdigest()[:16]
    return cache_dir() / f"roofline-{key}.json"


def remember_ceilings(machine: MachineRoofline) -> MachineRoofline:
    """The best of ``machine`` and of every earlier measurement on this CPU with the same thread
    counts, kept in the cache directory ($ACGPR_CACHE or ~/.cache/acgpr), which it updates:
    other jobs on a shared machine only ever lower a measurement, so the best converges on the
    ceilings (benchmarks/roofline.py adds its longer measurements too)."""
    path = _ceilings_path(machine.threads)
    try:
        best = best_of([machine, machine_from_dict(json.loads(path.read_text()))])
    except (OSError, ValueError, KeyError, TypeError):
        best = machine
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False, suffix=".tmp") as f:
            json.dump(machine_to_dict(best), f)
        os.replace(f.name, path)
    except OSError:
        pass  # a read-only cache: this measurement alone next time too
    return best


def machine_ceilings(threads: int, cache: bool = True) -> MachineRoofline:
    """This machine's ceilings on 1 and ``threads`` threads: measured now (:func:`measure_machine`,
    quick: 1.7 s on the shared 2-core machine of docs/roofline.md) and, with ``cache``, :func:`remember_ceilings`."""
    now = measure_machine(threads=tuple(sorted({1, threads})), quick=True)
    return remember_ceilings(now) if cache else now


def bench_roofline(result: BenchResult, machine: MachineRoofline | None = None,
                   cache: bool = True) -> BenchRoofline:
    """Place a whole-grid native :func:`bench_engine` result on the roofline of the benchmark
    model; ``machine`` None takes :func:`machine_ceilings` (``cache``: with earlier runs' best)."""
    from .resources import native_threads

    if result.backend != "native" or result.light_cone:
        raise ValueError("the roofline compares whole-grid native runs (light_cone=False)")
    threads = max(1, min(native_threads(), result.traces))
    ceilings = "given" if machine else "the best measured here" if cache else "measured now"
    machine = machine or machine_ceilings(native_threads(), cache)
    from .solver_native import lane_plan

    model = cylinder_bscan_2d()
    nx, ny = model.shape
    if result.kernel == "lanes":
        plan = lane_plan([0] * result.traces, nx, ny, 0, native_threads())
        threads = plan.busy_threads
        bound = grid_bound(nx, ny, machine, threads, 0, model.pml_cells, plan.lanes, plan.time_block, "lanes")
    else:
        bound = grid_bound(nx, ny, machine, threads, 0, model.pml_cells)
    gcells = result.mcells_per_second / 1e3
    return BenchRoofline(gcells, threads, bound, gcells / bound.gcells, machine, ceilings)


def format_roofline(r: BenchRoofline) -> str:
    """One line: the fraction of the roofline, the bound and what limits it."""
    m, b = r.machine, r.bound
    return (f"roofline: native whole grid {r.gcells:.2f} Gcells/s = {r.fraction:.0%} of its "
            f"{b.gcells:.2f} Gcells/s bound ({b.limiter}-bound, working set in {b.level}; "
            f"{b.level} {m.bandwidth(b.level, r.threads):.0f} GB/s, L1 {m.bandwidth('L1', r.threads):.0f} GB/s, "
            f"FP32 {m.peak(r.threads):.0f} GFLOP/s on {r.threads} thread{'s' if r.threads > 1 else ''}, "
            f"{r.ceilings}; docs/roofline.md)")
