"""Run models: the public entry point of the FDTD engine.

``simulate(model, n_traces)`` runs a B-scan (or an A-scan for one trace) with all traces in
one batched run; ``simulate_many(models, n_traces)`` batches several models of the same grid
size together. Batches are split into chunks that fit a memory budget.

Before anything of the grid's size is allocated, :func:`preflight` estimates the run's
peak memory and cell updates from the grid sizes alone
(:func:`pipelines.physics.resources.estimate_resources`) and refuses, with a ModelError
giving the numbers, a run that needs more than ``max_memory`` bytes (default: half of the
memory available now, :data:`pipelines.physics.resources.DEFAULT_MEMORY_FRACTION`), and
checks that every trace's source and receiver lie inside the domain.
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from . import resources
from .compiled import CompiledModel, TraceSet, compile_model, trace_set
from .model import Model, ModelError

Backend = Literal["auto", "native", "torch"]


@dataclass
class SimulationResult:
    """Receiver output of one model.

    traces: float32 (n_traces, iterations), Ez at the receiver (V/m); hx, hy likewise (A/m).
    dt: time step (s); src_positions, rx_positions: (n_traces, 2) metres.
    n_receivers: receivers per trace (``#rx_array``, several ``#rx``): then each row is one
    receiver of one trace, trace-major (row = trace * n_receivers + receiver), and
    src_positions holds the first source's position of that trace.
    """

    title: str
    traces: np.ndarray
    hx: np.ndarray
    hy: np.ndarray
    dt: float
    src_positions: np.ndarray
    rx_positions: np.ndarray
    cells: int
    seconds: float
    n_receivers: int = 1

    @property
    def iterations(self) -> int:
        return self.traces.shape[1]

    @property
    def mcells_per_second(self) -> float:
        """Cell updates per second / 1e6 (gprMax's throughput metric)."""
        return self.traces.size * self.cells / max(self.seconds, 1e-12) / 1e6


def resolve_backend(device: str, backend: Backend) -> str:
    """The backend that will run: native (CPU kernel) where possible, else torch."""
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise ModelError(f"unknown device '{device}' (use cpu or cuda)")
    if device != "cpu":
        if backend == "native":
            raise ModelError("the native backend runs on the CPU only; use --backend torch for CUDA")
        import torch

        if not torch.cuda.is_available():
            raise ModelError(f"device '{device}' requested but PyTorch sees no CUDA GPU")
        return "torch"
    if backend in ("auto", "native"):
        from .solver_native import native_available

        if native_available():
            return "native"
        if backend == "native":
            raise ModelError("the native CPU kernel could not be built (is a C compiler installed?)")
    return "torch"


def bytes_per_trace(cm: CompiledModel) -> int:
    """Working memory of one trace: fields, Debye histories, PML histories, output."""
    return resources.bytes_per_trace(resources.grid_size(cm))


def preflight(models: list[Model], n_traces: int = 1, backend: str = "native", device: str = "cpu",
              memory_budget: int = 2 << 30, max_memory: int | None = None,
              native_kernel: str = "auto") -> resources.ResourceEstimate:
    """The checks of a run that need no allocation: the resource estimate against
    ``max_memory`` (None: the default share of the available memory) and the first and last
    trace of every model inside its domain. Returns the estimate; raises ModelError."""
    n_traces = _trace_count(n_traces)
    est = resources.estimate_resources(models, n_traces, backend, memory_budget, device=device,
                                       kernel=native_kernel)
    what = f"model '{models[0].title}'" if len(models) == 1 and models[0].title else (
        "the model" if len(models) == 1 else f"the {len(models)} models")
    resources.check_resources(est, max_memory, what)
    for m in models:
        _check_trace_positions(m, n_traces)
    return est


def _trace_count(n_traces) -> int:
    try:
        n = operator.index(n_traces)
    except TypeError:
        raise ModelError(f"the number of traces must be an integer (got {n_traces!r})") from None
    if n < 1:
        raise ModelError(f"the number of traces must be at least 1 (got {n})")
    return n


def _check_trace_positions(m: Model, n_traces: int) -> None:
    if len(m.sources) != 1 or len(m.receivers) != 1:
        raise ModelError(f"model '{m.title}': exactly one source and one receiver are supported "
                         f"(got {len(m.sources)} and {len(m.receivers)})")
    lx, ly = m.domain
    for what, p, step in (("source", m.sources[0], m.src_step), ("receiver", m.receivers[0], m.rx_step)):
        for n in sorted({0, n_traces - 1}):
            x, y = p.x + n * step[0], p.y + n * step[1]
            # a node strictly inside the domain (trace_set checks the exact node index)
            inside = all(math.isfinite(v) and -0.5 * d < v < length + 0.5 * d
                         for v, length, d in ((x, lx, m.cell[0]), (y, ly, m.cell[1])))
            if not inside:
                raise ModelError(f"trace {n + 1}: {what} at ({x:g}, {y:g}) m is outside the domain "
                                 f"{m.domain} m")


def _run(models: list[CompiledModel], traces: TraceSet, device: str, backend: str, light_cone: bool = True,
         native_kernel: str = "auto") -> dict:
    if backend == "native":
        from .solver_native import run_native

        return run_native(models, traces, light_cone, kernel=native_kernel)
    from .solver_torch import run_torch

    return run_torch(models, traces, device)


def _subset(ts: TraceSet, sel: slice | np.ndarray) -> TraceSet:
    return TraceSet(ts.model_index[sel], ts.src[sel], ts.rx[sel], ts.src_values[sel],
                    ts.src_pos[sel], ts.rx_pos[sel])


def simulate_many(models: list[Model], n_traces: int = 1, device: str = "cpu",
                  backend: Backend = "auto", memory_budget: int = 2 << 30,
                  check_resolution: bool = True, max_memory: int | None = None,
                  light_cone: bool = True, native_kernel: str = "auto") -> list[SimulationResult]:
    """Simulate each model's ``n_traces``-trace B-scan; models of equal grid share batches.

    max_memory: bytes the run may use (None: half of the memory available now); a run whose
    estimated peak is larger is refused before anything big is allocated (:func:`preflight`).
    light_cone: the native kernel updates only the nodes that can matter to the receiver
    (the same samples, bit for bit; docs/design.md section 3, "Light cone"); False updates the whole grid
    at every step, as gprMax and the torch backend do. native_kernel: "auto", "lanes" or "trace"
    (:func:`pipelines.physics.solver_native.run_native`; the same samples)."""
    n_traces = _trace_count(n_traces)
    if any(not m.classic for m in models):
        return [simulate_many([m], n_traces, device, backend, memory_budget, check_resolution,
                              max_memory, light_cone, native_kernel)[0] if m.classic else
                _simulate_extended(m, n_traces, device, backend, max_memory) for m in models]
    which = resolve_backend(device, backend)
    if not models:
        return []
    preflight(models, n_traces, which, device, memory_budget, max_memory, native_kernel)
    compiled = [compile_model(m, check_resolution) for m in models]
    resources.return_freed_memory()
    results: list[SimulationResult | None] = [None] * len(models)
    groups: dict[tuple, list[int]] = {}
    for k, cm in enumerate(compiled):
        key = (cm.nx, cm.ny, cm.dx, cm.dy, cm.iterations, cm.model.pml_cells,
               tuple(cm.coeffs.eqt.tolist()) if cm.coeffs.dispersive else ())
        groups.setdefault(key, []).append(k)
    for members in groups.values():
        group = [compiled[k] for k in members]
        ts = trace_set(group, n_traces)
        per_chunk = max(1, memory_budget // bytes_per_trace(group[0]))
        parts: dict[str, list[np.ndarray]] = {"Ez": [], "Hx": [], "Hy": []}
        start = time.perf_counter()
        for lo in range(0, len(ts.model_index), per_chunk):
            sub = _subset(ts, slice(lo, lo + per_chunk))
            used = sorted(set(sub.model_index.tolist()))
            remap = np.searchsorted(used, sub.model_index)
            sub.model_index = remap
            out = _run([group[u] for u in used], sub, device, which, light_cone, native_kernel)
            for name in parts:
                parts[name].append(out[name])
        seconds = time.perf_counter() - start
        full = {name: np.concatenate(v) for name, v in parts.items()}
        for pos, k in enumerate(members):
            sel = slice(pos * n_traces, (pos + 1) * n_traces)
            cm = compiled[k]
            results[k] = SimulationResult(cm.title, full["Ez"][sel], full["Hx"][sel], full["Hy"][sel],
                                          cm.dt, ts.src_pos[sel], ts.rx_pos[sel], cm.cells,
                                          seconds * n_traces / len(ts.model_index))
    return results  # type: ignore[return-value]


def simulate(model: Model, n_traces: int = 1, device: str = "cpu", backend: Backend = "auto",
             memory_budget: int = 2 << 30, check_resolution: bool = True,
             max_memory: int | None = None, light_cone: bool = True,
             native_kernel: str = "auto") -> SimulationResult:
    """Simulate one model: an A-scan (n_traces = 1) or an n_traces B-scan in one batch.

    max_memory, light_cone, native_kernel: as :func:`simulate_many`."""
    return simulate_many([model], n_traces, device, backend, memory_budget, check_resolution,
                         max_memory, light_cone, native_kernel)[0]


def _simulate_extended(m: Model, n_traces: int, device: str, backend: str,
                       max_memory: int | None) -> SimulationResult:
    """A model beyond the batched engines (:attr:`Model.classic` is False): whole-grid,
    one trace at a time, on the CPU (:mod:`.solver_extended`)."""
    from .solver_extended import compile_extended, run_trace, trace_positions

    if device != "cpu" or backend == "native":
        raise ModelError(f"model '{m.title}' uses commands that only acgpr's extended CPU solver "
                         "runs (several sources or receivers, magnetic or voltage sources, Lorentz "
                         "or Drude media, a reduced time step, a CFS PML, a study, 2-D shapes, "
                         "an excitation file): use --device cpu with --backend auto or torch")
    if m.trace_positions is not None:
        if n_traces not in (1, len(m.trace_positions)):
            raise ModelError(f"model '{m.title}': its #study defines {len(m.trace_positions)} "
                             f"traces; -n must be 1 or {len(m.trace_positions)}, got {n_traces}")
        n_traces = len(m.trace_positions)
    est = resources.estimate_resources([m], n_traces, "torch", 2 << 30, device="cpu")
    resources.check_resources(est, max_memory, f"model '{m.title}'" if m.title else "the model")
    start = time.perf_counter()
    ec = compile_extended(m)
    out = np.stack([run_trace(ec, k) for k in range(n_traces)])  # (traces, rx, 3, iterations)
    seconds = time.perf_counter() - start
    n_rx = out.shape[1]
    flat = out.reshape(n_traces * n_rx, 3, ec.iterations)
    pos = [trace_positions(m, k) for k in range(n_traces)]
    src = np.array([next((q for q in p[0] if q is not None), (np.nan, np.nan))
                    for p in pos for _ in range(n_rx)], dtype=np.float64)
    rx = np.array([r for p in pos for r in p[1]], dtype=np.float64)
    return SimulationResult(m.title, flat[:, 0].copy(), flat[:, 1].copy(), flat[:, 2].copy(), ec.dt,
                            src, rx, ec.nx * ec.ny, seconds, n_rx)
