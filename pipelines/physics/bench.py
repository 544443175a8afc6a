"""Engine throughput measurements (Mcells/s = cells x iterations x traces / seconds / 1e6)."""

from __future__ import annotations

import time
from dataclasses import dataclass

from .examples import cylinder_bscan_2d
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
