"""The batched time loop on the CPU through the native kernels (native/fdtd2d_lanes.c and
native/fdtd2d.c).

Same inputs, outputs and arithmetic as :func:`pipelines.physics.solver_torch.run_torch`. The
trace-lanes kernel advances up to :data:`LANES` traces of one model as the lanes of one SIMD
vector, several time steps per sweep of the rows; the trace kernel runs one trace per OpenMP
task. Both give the same bits (docs/roofline.md); "auto" takes lanes where a model has at
least :data:`LANE_KERNEL_MIN_TRACES` traces (below that most lanes would idle).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .compiled import CompiledModel, TraceSet
from .native import (LANE_KERNEL_MIN_TRACES, LANE_WIDTHS, LANES, crew_size, lane_groups, lanes_for,
                     load_kernel, load_lanes_kernel)
from .pml import oriented, slab_regions


#: The native kernels: chosen per run ("auto"), trace lanes (fdtd2d_lanes.c) or one trace per
#: task (fdtd2d.c).
KERNELS: tuple[str, ...] = ("auto", "lanes", "trace")
#: Time steps per sweep of the rows while every running group's fields fit in the last-level
#: cache, and beyond it (docs/roofline.md, "Time blocking").
TIME_BLOCK_CACHED, TIME_BLOCK_STREAMED = 4, 16
#: Time steps per sweep where a crew of threads shares each group's sweeps: the most the kernel
#: takes, so that the members hand rows on less often (docs/roofline.md section 5c).
TIME_BLOCK_CREW = 64
_FALLBACK_L3 = 8 << 20

_threads = 0  # OpenMP threads of the kernel's runs in this process; 0 = the runtime's default


def native_available() -> bool:
    return load_kernel() is not None


def set_native_threads(threads: int) -> None:
    """The OpenMP threads each later :func:`run_native` call of this process uses (0: the
    runtime's default, one per core or ``OMP_NUM_THREADS``)."""
    global _threads
    if int(threads) < 0:
        raise ValueError(f"threads must be >= 0 (got {threads})")
    _threads = int(threads)


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


@lru_cache(maxsize=1)
def last_level_cache() -> int:
    """Bytes of the CPU's largest cache (Linux sysfs), or 8 MiB where the OS does not say."""
    sizes = [0]
    for index in Path("/sys/devices/system/cpu/cpu0/cache").glob("index*"):
        try:
            text = (index / "size").read_text().strip().upper()
        except OSError:
            continue
        unit = {"K": 1 << 10, "M": 1 << 20}.get(text[-1:], 1)
        digits = text.rstrip("KM")
        if digits.isdigit():
            sizes.append(int(digits) * unit)
    return max(sizes) or _FALLBACK_L3


def time_block_for(nx: int, ny: int, poles: int, groups_at_once: int, lanes: int = LANES, crew: int = 1) -> int:
    """Time steps per sweep for ``groups_at_once`` lane groups running together on an
    (nx, ny)-cell grid with ``poles`` Debye poles: :data:`TIME_BLOCK_CACHED` while their fields
    (Ez, Hx, Hy and one array per pole, ``lanes`` float32 per node) fit in half the last-level
    cache, :data:`TIME_BLOCK_STREAMED` when they stream from memory (measured in
    docs/roofline.md); :data:`TIME_BLOCK_CREW` where ``crew`` threads share each group's
    sweeps (docs/roofline.md section 5c)."""
    if crew > 1:
        return TIME_BLOCK_CREW
    field_bytes = (3 + poles) * (nx + 1) * (ny + 1) * 4 * lanes * max(1, groups_at_once)
    return TIME_BLOCK_CACHED if field_bytes <= last_level_cache() // 2 else TIME_BLOCK_STREAMED


@dataclass(frozen=True)
class LanePlan:
    """How the lanes kernel runs a set of traces: ``lanes`` traces per group, the groups'
    boundaries ``starts`` (int32, G + 1: :func:`~pipelines.physics.native.lane_groups`),
    ``crew`` threads sharing each group's sweeps (1: one thread a group), ``time_block`` steps
    a sweep, ``busy_threads`` threads at work (at most the run's)."""

    lanes: int
    starts: np.ndarray
    crew: int
    time_block: int
    busy_threads: int

    @property
    def groups(self) -> int:
        return len(self.starts) - 1


def lane_plan(model_index: np.ndarray, nx: int, ny: int, poles: int, threads: int, lanes: int = 0,
              time_block: int = 0) -> LanePlan:
    """The plan :func:`run_native` follows for traces ``model_index`` (B,) on an (nx, ny)-cell
    grid with ``poles`` Debye poles and ``threads`` threads; ``lanes`` and ``time_block`` 0 =
    chosen (:func:`~pipelines.physics.native.lanes_for`, :func:`time_block_for`)."""
    threads = max(1, int(threads))
    lanes = lanes or lanes_for(model_index, threads)
    starts = lane_groups(model_index, lanes)
    groups = len(starts) - 1
    crew = crew_size(groups, threads, time_block or TIME_BLOCK_CREW)
    time_block = time_block or time_block_for(nx, ny, poles, min(groups, threads), lanes, crew)
    return LanePlan(lanes, starts, crew, time_block, min(threads, groups * crew))


def choose_kernel(traces: TraceSet) -> str:
    """"lanes" when the models average at least :data:`LANE_KERNEL_MIN_TRACES` traces each,
    else "trace" (each model's traces are consecutive, as :func:`trace_set` lays them out)."""
    models = len(set(traces.model_index.tolist()))  # not np.unique: NumPy 2's imports numpy.ma
    return "lanes" if len(traces.model_index) >= LANE_KERNEL_MIN_TRACES * models else "trace"


def run_native(models: list[CompiledModel], traces: TraceSet, light_cone: bool = True,
               kernel: str = "auto", time_block: int = 0, lanes: int = 0,
               threads: int = 0) -> dict[str, np.ndarray]:
    """Run the traces; returns Ez, Hx, Hy at the receivers, float32 (B, iterations).

    light_cone: update, at each step, only the nodes the source can have reached and that can
    still reach the receiver (native/fdtd2d.c; docs/design.md section 3, "Light cone"); the receiver's
    samples are bit for bit those of the whole-grid update (``False``), in fewer node updates.
    kernel: "lanes" (native/fdtd2d_lanes.c: up to ``lanes`` traces of one model per SIMD
    group, 0 = :func:`~pipelines.physics.native.lanes_for`; ``time_block`` time steps per sweep of the rows, 0 =
    :func:`time_block_for`),
    "trace" (native/fdtd2d.c: one trace per task, one step per sweep) or "auto"
    (:func:`choose_kernel`); the samples are the same bits (docs/roofline.md). threads: OpenMP
    threads of this run (0: the process's, :func:`set_native_threads`); the samples do not
    depend on it.
    """
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)} (got '{kernel}')")
    if not 0 <= int(time_block) <= 64:
        raise ValueError(f"time_block must be 1 to 64 time steps, or 0 for the default (got {time_block})")
    if lanes and lanes not in LANE_WIDTHS:
        raise ValueError(f"lanes must be one of {', '.join(map(str, LANE_WIDTHS))}, or 0 to choose (got {lanes})")
    if int(threads) < 0:
        raise ValueError(f"threads must be >= 0 (got {threads})")
    from .resources import native_threads

    asked = int(threads) or _threads
    threads = asked or native_threads()
    chosen = choose_kernel(traces) if kernel == "auto" else kernel
    if chosen == "lanes" and not lanes:
        lanes = lanes_for(traces.model_index, threads)  # before the build check: the width names the build
    if chosen == "lanes" and load_lanes_kernel(lanes) is None and kernel == "auto":
        chosen = "trace"  # the lanes build failed where the trace kernel's did not
    kernel = chosen
    fn = load_kernel() if kernel == "trace" else load_lanes_kernel(lanes)
    if fn is None:
        raise RuntimeError("the native kernel is not available (no C compiler?)")
    a = _kernel_arrays(models, traces)
    B, n_iter = len(traces.model_index), models[0].iterations
    out = np.zeros((B, 3, n_iter), dtype=np.float32)
    shared = (a.nx, a.ny, n_iter, _ptr(a.index), _ptr(a.ca), _ptr(a.cb), a.dbx, a.dby, a.db, a.P,
              _ptr(a.e0eqt2), _ptr(a.eqt), _ptr(a.zt), a.T, _ptr(a.pml), _ptr(a.src), _ptr(a.rx),
              _ptr(a.src_values), a.inv_dx, a.inv_dy, int(bool(light_cone)))
    if kernel == "trace":
        failures = fn(B, *shared, asked, _ptr(out))
    else:
        plan = lane_plan(traces.model_index, a.nx, a.ny, a.P, threads, lanes, time_block)
        starts, time_block = plan.starts, plan.time_block
        cbx, cby = _stack(models, "cbx"), _stack(models, "cby")
        failures = fn(len(starts) - 1, _ptr(starts), *shared[:6], _ptr(cbx), _ptr(cby), *shared[6:],
                      int(time_block), asked, _ptr(out))
    if failures:
        what = "lane groups" if kernel == "lanes" else "traces"
        raise MemoryError(f"the native kernel could not allocate the fields of {failures} {what}")
    return {"Ez": out[:, 0].copy(), "Hx": out[:, 1].copy(), "Hy": out[:, 2].copy()}


@dataclass
class _Arrays:
    """The kernels' shared inputs, contiguous float32 / int32 (layouts in native/fdtd2d.c)."""

    nx: int
    ny: int
    index: np.ndarray
    ca: np.ndarray
    cb: np.ndarray
    dbx: float
    dby: float
    db: float
    P: int
    e0eqt2: np.ndarray
    eqt: np.ndarray
    zt: np.ndarray
    T: int
    pml: np.ndarray
    src: np.ndarray
    rx: np.ndarray
    src_values: np.ndarray
    inv_dx: float
    inv_dy: float


def _stack(models: list[CompiledModel], name: str) -> np.ndarray:
    """One coefficient array of every model, float32 (M, nx + 1, ny + 1), contiguous."""
    return np.ascontiguousarray(np.stack([getattr(m.coeffs, name) for m in models]), dtype=np.float32)


def _kernel_arrays(models: list[CompiledModel], traces: TraceSet) -> _Arrays:
    cm0 = models[0]
    nx, ny = cm0.nx, cm0.ny
    f32 = np.float32

    dispersive = any(m.coeffs.dispersive for m in models)
    P = len(cm0.coeffs.eqt) if dispersive else 0
    if dispersive and len({tuple(m.coeffs.eqt.tolist()) for m in models}) != 1:
        raise ValueError("models batched together must share their Debye relaxation times")
    zt = _stack(models, "zt") if P else np.zeros(1, dtype=f32)
    e0eqt2 = np.ascontiguousarray(cm0.coeffs.e0eqt2, dtype=f32) if P else np.zeros(1, dtype=f32)
    eqt = np.ascontiguousarray(cm0.coeffs.eqt, dtype=f32) if P else np.zeros(1, dtype=f32)
    T = cm0.model.pml_cells if cm0.slabs else 0
    pml = np.zeros(1, dtype=f32)
    if T:
        pml = np.zeros((len(models), 4, 2, 4, T), dtype=f32)
        for k, m in enumerate(models):
            for s, slab in enumerate(m.slabs):
                reverse = slab_regions(slab.side, T, nx, ny)[4]
                pml[k, s, 0] = np.stack(oriented(slab.e, reverse))
                pml[k, s, 1] = np.stack(oriented(slab.h, reverse))

    def i32(a) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.int32)

    return _Arrays(nx, ny, i32(traces.model_index), _stack(models, "ca"), _stack(models, "cb"), cm0.coeffs.dbx,
                   cm0.coeffs.dby, cm0.coeffs.db, P, e0eqt2, eqt, zt, T, pml, i32(traces.src),
                   i32(traces.rx), np.ascontiguousarray(traces.src_values, dtype=f32),
                   float(f32(1.0 / cm0.dx)), float(f32(1.0 / cm0.dy)))
