"""How much memory and work a simulation needs, estimated from grid sizes before anything is allocated.

:func:`estimate_resources` turns models (or compiled models) into a :class:`ResourceEstimate`:
the peak memory of :func:`pipelines.physics.simulate.simulate_many` and its cell updates,
from the grid size, the number of Debye poles, the PML, the iterations and the batch alone,
so that a model of 1e10 cells is refused in milliseconds instead of dying in ``MemoryError``
after allocating tens of GiB. :func:`check_resources` compares an estimate with the memory
the run may use (:func:`memory_limit`: ``max_memory`` bytes, by default
:data:`DEFAULT_MEMORY_FRACTION` of the memory available now) and raises a one-sentence
:class:`~pipelines.physics.model.ModelError` with the numbers.

The estimate (C = nx ny cells, N = (nx+1)(ny+1) nodes, P Debye relaxation times in use,
T PML cells, I iterations, B traces in all, b traces per chunk, k traces in flight; bytes):

* rasterising (:func:`pipelines.physics.compiled.compile_model`, one model at a time):
  ``C (COMPILE_BYTES_PER_CELL + COMPILE_BYTES_PER_CELL_POLE P)``, the peak of the cell and
  node arrays of :mod:`pipelines.physics.grid` and their temporaries (82 + 28 P bytes of numpy
  arrays per cell, measured with tracemalloc; the allocator's slack makes it ~88 + 28 P in RSS);
* kept per compiled model: ``N (16 + 4 P)``, the float32 ca, cb, cbx, cby and Debye zt arrays;
* the time loop of one chunk: the native kernel stacks ca, cb (and zt) of the chunk's models,
  ``N (8 + 4 P)`` per model, and each trace in flight (k = min(b, threads)) has its Ez, Hx,
  Hy and Debye histories, ``4 N (3 + P)``, and PML histories, ``16 T (nx + ny)``; its
  trace-lanes form (chunks of at least 4 traces a model) adds cbx and cby, ``N (16 + 4 P)``
  per model, and keeps L = 8 traces in flight per thread (k = L min(ceil(b / L),
  threads), the idle lanes of a part group included; L = 16 where the kernel runs 16 lanes,
  ``native.lanes_for``); the torch
  backend keeps all b traces in flight and its temporaries, ``N (40 + 8 P)`` per trace;
* the batch: source values and the recorded Ez, Hx, Hy of all B traces (kept, gathered and
  concatenated), ``28 B I``, plus ``12 b I`` for one chunk's output;
* a fixed :data:`OVERHEAD_BYTES` (the kernel, its threads' stacks, allocator pools).

The peak is the larger of the rasterising phase (models already compiled + the one being
compiled) and the time loop (all compiled models + the largest chunk + the batch), plus the
overhead. Measured against the peak RSS of real runs in ``docs/robustness.md`` and
``tests/test_resources.py`` (within 20 %).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import Optional, Sequence, Union

from .native import LANE_KERNEL_MIN_TRACES, lanes_for

from .model import Box, Cylinder, Mask, MaterialMap, Model, ModelError

#: Fraction of the currently available memory a simulation may use by default.
DEFAULT_MEMORY_FRACTION = 0.5
#: Peak bytes per cell while a model is rasterised and its coefficients computed ...
COMPILE_BYTES_PER_CELL = 88
#: ... and the extra bytes per cell for each Debye relaxation time in use.
COMPILE_BYTES_PER_CELL_POLE = 28
#: Bytes per node of one trace in flight on the torch backend (fields and temporaries; its
#: RSS is noisy, 27-70 measured at 1e6 cells on the CPU, so this errs high) ...
TORCH_BYTES_PER_NODE = 40
#: ... and per Debye pole.
TORCH_BYTES_PER_NODE_POLE = 8
#: Peak bytes per cell of a fractal box while its field is drawn, coloured and binned
#: (73 bytes of numpy arrays per cell, measured with tracemalloc; ~85 in RSS).
FRACTAL_BYTES_PER_CELL = 88
#: Fixed memory of a run: the native kernel and its thread stacks, allocator pools.
OVERHEAD_BYTES = 8 << 20
#: Largest number of cells along one axis and of iterations a model may have (the kernel
#: indexes with 32-bit integers; anything near these is far beyond any machine anyway).
MAX_CELLS_PER_AXIS = 1_000_000_000
MAX_ITERATIONS = 1_000_000_000
#: Cell sizes accepted (m): outside them the CFL step 1 / (c sqrt(1/dx^2 + 1/dy^2)) under- or
#: overflows, and no radar model needs them.
MIN_CELL = 1e-9
MAX_CELL = 1e6

_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


@dataclass(frozen=True)
class GridSize:
    """What the estimate needs of one model: cells, Debye poles, PML cells, iterations."""

    nx: int
    ny: int
    poles: int
    pml_cells: int
    iterations: int

    @property
    def cells(self) -> int:
        return self.nx * self.ny

    @property
    def nodes(self) -> int:
        return (self.nx + 1) * (self.ny + 1)


@dataclass(frozen=True)
class ResourceEstimate:
    """The estimated peak memory (bytes) of a run and its work (cell updates).

    compile_bytes: the rasterising phase (0 for models given already compiled);
    materials_bytes, fields_bytes, pml_bytes, batch_bytes: the time loop's parts (per-model
    coefficient arrays, fields and Debye histories of the traces in flight, PML histories,
    source values and recorded traces of all ``n_traces``); bytes: the peak, the larger
    phase plus ``overhead_bytes``. cell_updates: cells x iterations x traces, summed.
    device_bytes: GPU memory of the time loop (fields, PML, gathered coefficients) when the
    run is on a GPU, else 0 (then they are host memory).
    """

    n_models: int
    cells: int
    iterations: int
    n_traces: int
    chunk_traces: int
    in_flight: int
    backend: str
    compile_bytes: int
    materials_bytes: int
    fields_bytes: int
    pml_bytes: int
    batch_bytes: int
    overhead_bytes: int
    cell_updates: int
    device_bytes: int = 0

    @property
    def run_bytes(self) -> int:
        """Host memory of the time loop (on a GPU the fields and PML are in device_bytes)."""
        if self.device_bytes:
            return self.materials_bytes + self.batch_bytes
        return self.materials_bytes + self.fields_bytes + self.pml_bytes + self.batch_bytes

    @property
    def bytes(self) -> int:
        return max(self.compile_bytes, self.run_bytes) + self.overhead_bytes

    def describe(self) -> str:
        """``~X GiB (rasterising ..., time loop: fields ..., materials ..., PML ..., batch of N traces ...)``."""
        loop = (f"fields {format_bytes(self.fields_bytes)}, materials {format_bytes(self.materials_bytes)}, "
                f"PML {format_bytes(self.pml_bytes)}, batch of {self.n_traces} trace(s) "
                f"{format_bytes(self.batch_bytes)}")
        if self.compile_bytes:
            return f"~{format_bytes(self.bytes)} (rasterising {format_bytes(self.compile_bytes)}; time loop: {loop})"
        return f"~{format_bytes(self.bytes)} (time loop: {loop})"


# --------------------------------------------------------------------------- sizes and limits


def format_bytes(n: float) -> str:
    """1536 -> '1.5 KiB'; binary units, three significant digits."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"  # pragma: no cover


def parse_memory_size(text: Union[str, int]) -> int:
    """Bytes of a size such as ``4G``, ``512M``, ``1.5GiB``, ``800k`` or ``1000000``.

    Units are binary (K = 1024); a trailing ``B`` / ``iB`` is optional; case is ignored.
    Raises ValueError (naming the text and the form expected) for anything else or for a
    size that is not positive."""
    if isinstance(text, int) and not isinstance(text, bool):
        value, unit = float(text), ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)(?:i?[bB])?\s*", str(text))
        if m is None:
            raise ValueError(f"memory size '{text}' is not a number of bytes with an optional unit "
                             "K, M, G or T (e.g. 4G, 512M)")
        value, unit = float(m.group(1)), m.group(2).lower()
    size = value * _UNITS[unit]
    if not (math.isfinite(size) and 1 <= size < 2**62):
        raise ValueError(f"memory size '{text}' must be at least 1 byte and below 4 EiB")
    return int(size)


def available_memory() -> Optional[int]:
    """Bytes of memory available now: /proc/meminfo MemAvailable (or the free pages that
    ``os.sysconf`` reports), capped by a cgroup v2 memory limit; None when unknown."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, AttributeError):
            avail = None
    try:  # a container's own limit
        with open("/sys/fs/cgroup/memory.max") as fh:
            cap = fh.read().strip()
        if cap.isdigit():
            with open("/sys/fs/cgroup/memory.current") as fh:
                used = int(fh.read().strip())
            room = max(0, int(cap) - used)
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    return avail


def memory_limit(max_memory: Optional[int] = None) -> tuple[Optional[int], str]:
    """(bytes a run may use, how that was chosen). ``max_memory`` wins when given; else
    :data:`DEFAULT_MEMORY_FRACTION` of :func:`available_memory`; (None, ...) when unknown."""
    if max_memory is not None:
        return int(max_memory), "the memory limit given (--max-memory)"
    avail = available_memory()
    if avail is None:
        return None, "available memory unknown"
    return int(avail * DEFAULT_MEMORY_FRACTION), (f"{DEFAULT_MEMORY_FRACTION:.0%} of the "
                                                  f"{format_bytes(avail)} available; --max-memory to change")


def return_freed_memory() -> None:
    """Hand the C heap's freed pages back to the OS (glibc's malloc_trim; nothing elsewhere).

    Rasterising frees some tens of bytes per cell of temporaries that glibc keeps in its heap;
    the native kernels' field blocks are fresh zero pages from the OS, so without this the
    time loop's peak would sit on top of that residue instead of reusing it (the estimate
    takes the larger of the two phases; tests/test_resources.py)."""
    try:
        import ctypes

        ctypes.CDLL(None).malloc_trim(0)
    except Exception:  # no glibc (or no C library by that call): nothing to hand back
        pass


def native_threads() -> int:
    """Threads the native kernel runs (OMP_NUM_THREADS, else the CPUs this process may use)."""
    env = os.environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------- grid sizes


def grid_cells(length: float, d: float, axis: str = "x") -> int:
    """Whole cells of size d in length (as Model.shape), refusing non-finite or absurd sizes."""
    if not (isinstance(length, (int, float)) and isinstance(d, (int, float))):
        raise ModelError(f"domain and cell size in {axis} must be numbers (got {length!r}, {d!r})")
    if not (math.isfinite(length) and math.isfinite(d) and length > 0 and d > 0):
        raise ModelError(f"domain ({length:g} m) and cell ({d:g} m) in {axis} must be positive finite lengths")
    if not MIN_CELL <= d <= MAX_CELL:
        raise ModelError(f"cell size d{axis} must lie in [{MIN_CELL:g}, {MAX_CELL:g}] m, got {d:g}")
    q = length / d
    if not q <= MAX_CELLS_PER_AXIS + 0.5:
        raise ModelError(f"a domain of {length:g} m in cells of {d:g} m is {q:.3g} cells in {axis}; "
                         f"at most {MAX_CELLS_PER_AXIS:,} cells per axis are allowed")
    return int(round(q))


def time_steps(time_window: float, dx: float, dy: float) -> int:
    """Iterations of a time window at the CFL step (as gprMax), refusing absurd windows."""
    from .grid import cfl_time_step

    dt = cfl_time_step(dx, dy)
    if not (isinstance(time_window, (int, float)) and math.isfinite(time_window) and time_window > 0):
        raise ModelError(f"time window must be a positive finite number of seconds (got {time_window!r})")
    q = time_window / dt
    if not q <= MAX_ITERATIONS - 1:
        raise ModelError(f"a time window of {time_window:g} s is {q:.3g} time steps of {dt:.4g} s; at most "
                         f"{MAX_ITERATIONS:,} iterations are allowed")
    return int(math.ceil(q)) + 1


def _poles(model: Model) -> int:
    """Distinct Debye relaxation times of the materials the geometry uses (as grid.node_materials)."""
    names: set[str] = set()
    for obj in model.geometry:
        if isinstance(obj, MaterialMap):
            names.update(obj.materials)
        elif isinstance(obj, (Box, Cylinder, Mask)):
            names.add(obj.material)
    return len({p.tau for n in names for p in model.material(n).poles})


def grid_size(model) -> GridSize:
    """The :class:`GridSize` of a Model or CompiledModel, without allocating anything."""
    from .compiled import CompiledModel

    if isinstance(model, CompiledModel):
        poles = len(model.coeffs.eqt) if model.coeffs.dispersive else 0
        return GridSize(model.nx, model.ny, poles, model.model.pml_cells if model.slabs else 0, model.iterations)
    if not isinstance(model, Model):
        raise ModelError(f"expected a Model or CompiledModel, got {type(model).__name__}")
    dx, dy = model.cell
    nx = grid_cells(model.domain[0], dx, "x")
    ny = grid_cells(model.domain[1], dy, "y")
    pml = model.pml_cells
    if isinstance(pml, bool) or not isinstance(pml, int) or pml < 0:
        raise ModelError(f"pml_cells must be an integer >= 0 (got {pml!r})")
    return GridSize(nx, ny, _poles(model), pml, time_steps(model.time_window, dx, dy))


def bytes_per_trace(g: GridSize) -> int:
    """Working memory of one trace, the unit simulate_many's ``memory_budget`` chunks by:
    fields, Debye histories, PML histories, output and temporaries."""
    nodes = g.nodes
    pml = 4 * g.pml_cells * (g.nx + g.ny)
    return 4 * ((3 + g.poles) * nodes + pml + 3 * g.iterations) + 16 * nodes


def chunk_traces(g: GridSize, n_traces: int, memory_budget: int) -> int:
    """Traces per chunk of simulate_many for a group of ``n_traces`` traces."""
    return max(1, min(n_traces, memory_budget // bytes_per_trace(g)))


# --------------------------------------------------------------------------- the estimate


def estimate_grids(grids: Sequence[GridSize], n_traces: int = 1, backend: str = "native",
                   memory_budget: int = 2 << 30, threads: Optional[int] = None,
                   compiled: bool = False, device: str = "cpu", kernel: str = "auto") -> ResourceEstimate:
    """The estimate of simulate_many for models of these grid sizes (module doc); kernel: the
    native kernel asked for ("auto", "lanes", "trace")."""
    if isinstance(n_traces, bool) or not isinstance(n_traces, int) or n_traces < 1:
        raise ModelError(f"the number of traces must be an integer >= 1 (got {n_traces!r})")
    if not grids:
        raise ModelError("nothing to simulate: no models")
    threads = threads or native_threads()
    kept = [g.nodes * (16 + 4 * g.poles) for g in grids]
    compile_peak = 0
    if not compiled:
        before = 0
        for g, k in zip(grids, kept):
            compile_peak = max(compile_peak, before + g.cells * (COMPILE_BYTES_PER_CELL
                                                                 + COMPILE_BYTES_PER_CELL_POLE * g.poles))
            before += k
    # simulate_many batches models of equal grid together; the largest group's chunk is the peak
    groups: dict[tuple, int] = {}
    for g in grids:
        key = (g.nx, g.ny, g.iterations, g.pml_cells, g.poles)
        groups[key] = groups.get(key, 0) + 1
    worst = (0, 0, 0, 0, 1, 1)
    for (nx, ny, iters, pml, poles), members in groups.items():
        g = GridSize(nx, ny, poles, pml, iters)
        b = chunk_traces(g, members * n_traces, memory_budget)
        models_in_chunk = min(members, -(-b // n_traces) + 1)
        if backend == "native" and kernel != "trace" and (
                kernel == "lanes" or b >= LANE_KERNEL_MIN_TRACES * max(1, -(-b // n_traces))):
            # the trace-lanes kernel (taken whenever the chunk's fewest possible models average 4
            # traces): each thread's group holds `lanes` traces' fields, full or not; each model's
            # traces form their own groups, at most ceil(b / lanes) + models_in_chunk - 1 of them
            lanes = lanes_for([k // max(1, n_traces) for k in range(b)], threads)  # laid out model by model
            k = min(-(-b // lanes) + models_in_chunk - 1, threads) * lanes
            mats = models_in_chunk * g.nodes * (16 + 4 * poles)
            fields = k * 4 * g.nodes * (3 + poles)
        elif backend == "native":
            k = min(b, threads)
            mats = models_in_chunk * g.nodes * (8 + 4 * poles)
            fields = k * (4 * g.nodes * (3 + poles) + 4 * (ny + 1))
        else:
            k = b
            mats = 0 if members == 1 else (models_in_chunk + b) * g.nodes * (16 + 4 * poles)
            fields = b * g.nodes * (TORCH_BYTES_PER_NODE + TORCH_BYTES_PER_NODE_POLE * poles)
        pml_b = k * 16 * pml * (nx + ny) + models_in_chunk * 128 * pml
        out = 12 * b * iters
        if mats + fields + pml_b + out > sum(worst[:4]):
            worst = (mats, fields, pml_b, out, b, k)
    batch = sum(28 * n_traces * g.iterations for g in grids) + worst[3]
    on_gpu = device != "cpu"
    return ResourceEstimate(
        n_models=len(grids), cells=sum(g.cells for g in grids), iterations=max(g.iterations for g in grids),
        n_traces=n_traces * len(grids), chunk_traces=worst[4], in_flight=worst[5], backend=backend,
        compile_bytes=compile_peak, materials_bytes=sum(kept) + worst[0], fields_bytes=worst[1],
        pml_bytes=worst[2], batch_bytes=batch, overhead_bytes=OVERHEAD_BYTES,
        cell_updates=sum(g.cells * g.iterations * n_traces for g in grids),
        device_bytes=(worst[0] + worst[1] + worst[2] + sum(kept)) if on_gpu else 0)


def estimate_resources(models, n_traces: int = 1, backend: str = "native",
                       memory_budget: int = 2 << 30, threads: Optional[int] = None,
                       device: str = "cpu", kernel: str = "auto") -> ResourceEstimate:
    """The estimated peak memory and cell updates of ``simulate_many(models, n_traces)``.

    models: a Model, a CompiledModel or a list of either (all of one kind); backend:
    "native" or "torch" (as :func:`pipelines.physics.simulate.resolve_backend` returns);
    memory_budget: simulate_many's chunk budget; threads: of the native kernel (default
    :func:`native_threads`); device: "cpu" or a CUDA device (then the time loop's fields go
    to ``device_bytes``); kernel: the native kernel asked for ("auto", "lanes", "trace").
    Nothing proportional to the grid is allocated. Raises
    ModelError for a model whose sizes are not finite or absurd (module constants).
    """
    from .compiled import CompiledModel

    items = list(models) if isinstance(models, (list, tuple)) else [models]
    grids = [grid_size(m) for m in items]
    compiled = bool(items) and all(isinstance(m, CompiledModel) for m in items)
    return estimate_grids(grids, n_traces, backend, memory_budget, threads, compiled=compiled, device=device,
                          kernel=kernel)


def check_resources(estimate: ResourceEstimate, max_memory: Optional[int] = None,
                    what: str = "the model") -> Optional[int]:
    """Raise ModelError when ``estimate`` needs more than :func:`memory_limit` allows (and, on a
    GPU, more than its free memory); returns the limit in bytes (None when the available
    memory is unknown and nothing was checked)."""
    limit, how = memory_limit(max_memory)
    size = (f"{estimate.cells:,} cells" if estimate.n_models == 1
            else f"{estimate.n_models} models of {estimate.cells:,} cells in all")
    work = (f"{size} x {estimate.iterations:,} iterations x {estimate.n_traces:,} trace(s) "
            f"({estimate.cell_updates:.3g} cell updates)")
    if limit is not None and estimate.bytes > limit:
        raise ModelError(f"{what} is too big for this machine: {work} needs {estimate.describe()}, "
                         f"may use {format_bytes(limit)} ({how})")
    if estimate.device_bytes:
        free = _gpu_free_memory()
        if free is not None and estimate.device_bytes > free:
            raise ModelError(f"{what} is too big for the GPU: {work} needs "
                             f"~{format_bytes(estimate.device_bytes)} of GPU memory, "
                             f"{format_bytes(free)} is free")
    return limit


def _gpu_free_memory() -> Optional[int]:
    try:
        import torch

        if torch.cuda.is_available():
            return int(torch.cuda.mem_get_info()[0])
    except Exception:  # no torch, no driver: nothing to check against
        return None
    return None
