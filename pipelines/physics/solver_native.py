"""The batched time loop on the CPU through the native kernel (see native/fdtd2d.c).

Same inputs, outputs and arithmetic as :func:`pipelines.physics.solver_torch.run_torch`;
traces run in parallel with OpenMP, one trace per task, each kept in cache.
"""

from __future__ import annotations

import numpy as np

from .compiled import CompiledModel, TraceSet
from .native import load_kernel
from .pml import oriented, slab_regions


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


def run_native(models: list[CompiledModel], traces: TraceSet, light_cone: bool = True) -> dict[str, np.ndarray]:
    """Run the traces; returns Ez, Hx, Hy at the receivers, float32 (B, iterations).

    light_cone: update, at each step, only the nodes the source can have reached and that can
    still reach the receiver (native/fdtd2d.c; docs/design.md section 3, "Light cone"); the receiver's
    samples are bit for bit those of the whole-grid update (``False``), in fewer node updates.
    """
    fn = load_kernel()
    if fn is None:
        raise RuntimeError("the native kernel is not available (no C compiler?)")
    cm0 = models[0]
    nx, ny, n_iter = cm0.nx, cm0.ny, cm0.iterations
    B = len(traces.model_index)
    f32 = np.float32

    def stack(name: str) -> np.ndarray:
        return np.ascontiguousarray(np.stack([getattr(m.coeffs, name) for m in models]), dtype=f32)

    ca, cb = stack("ca"), stack("cb")
    dispersive = any(m.coeffs.dispersive for m in models)
    P = len(cm0.coeffs.eqt) if dispersive else 0
    if dispersive and len({tuple(m.coeffs.eqt.tolist()) for m in models}) != 1:
        raise ValueError("models batched together must share their Debye relaxation times")
    zt = stack("zt") if P else np.zeros(1, dtype=f32)
    e0eqt2 = np.ascontiguousarray(cm0.coeffs.e0eqt2, dtype=f32) if P else np.zeros(1, dtype=f32)
    eqt = np.ascontiguousarray(cm0.coeffs.eqt, dtype=f32) if P else np.zeros(1, dtype=f32)
    T = cm0.model.pml_cells if cm0.slabs else 0
    if T:
        pml = np.zeros((len(models), 4, 2, 4, T), dtype=f32)
        for k, m in enumerate(models):
            for s, slab in enumerate(m.slabs):
                reverse = slab_regions(slab.side, T, nx, ny)[4]
                pml[k, s, 0] = np.stack(oriented(slab.e, reverse))
                pml[k, s, 1] = np.stack(oriented(slab.h, reverse))
    else:
        pml = np.zeros(1, dtype=f32)
    index = np.ascontiguousarray(traces.model_index, dtype=np.int32)
    src = np.ascontiguousarray(traces.src, dtype=np.int32)
    rx = np.ascontiguousarray(traces.rx, dtype=np.int32)
    src_values = np.ascontiguousarray(traces.src_values, dtype=f32)
    out = np.zeros((B, 3, n_iter), dtype=f32)
    failures = fn(B, nx, ny, n_iter, _ptr(index), _ptr(ca), _ptr(cb),
                  cm0.coeffs.dbx, cm0.coeffs.dby, cm0.coeffs.db, P, _ptr(e0eqt2), _ptr(eqt),
                  _ptr(zt), T, _ptr(pml), _ptr(src), _ptr(rx), _ptr(src_values),
                  float(f32(1.0 / cm0.dx)), float(f32(1.0 / cm0.dy)), int(bool(light_cone)), _threads, _ptr(out))
    if failures:
        raise MemoryError(f"the native kernel could not allocate the fields of {failures} traces")
    return {"Ez": out[:, 0].copy(), "Hx": out[:, 1].copy(), "Hy": out[:, 2].copy()}
