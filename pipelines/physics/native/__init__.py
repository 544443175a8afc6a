"""Build and load the native CPU kernel (fdtd2d.c) with the system C compiler.

The shared library is compiled once per kernel source, compiler and CPU into the cache
directory ($ACGPR_CACHE or ~/.cache/acgpr; :mod:`pipelines.native_build`) and loaded with
ctypes. When no compiler is available, :func:`load_kernel` returns None and the solver falls
back to PyTorch.
"""

from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np

from pipelines.native_build import load_library

SOURCE = Path(__file__).with_name("fdtd2d.c")
LANES_SOURCE = Path(__file__).with_name("fdtd2d_lanes.c")
#: Traces per SIMD group of the trace-lanes kernel (``LANES`` in fdtd2d_lanes.c), and the
#: traces a model needs (on average in a run) for the lanes kernel to be chosen.
LANES = 8
LANE_KERNEL_MIN_TRACES = LANES // 2
#: Lane counts the lanes kernel may be built for (``lanes`` of :func:`load_lanes_kernel`); 16
#: (one 512-bit vector) is chosen where the CPU has AVX-512 (:func:`wide_lanes`).
LANE_WIDTHS: tuple[int, ...] = (4, 8, 16)
#: -ffp-contract=off: no multiply-add is fused into an FMA by any compiler (GCC's ISO mode
#: already does not; clang's default does), so every kernel rounds as the torch solver does.
FLAGS = ["-O3", "-march=native", "-fopenmp", "-std=c99", "-ffp-contract=off"]


@lru_cache(maxsize=1)
def load_kernel():
    """The ctypes function ``acgpr_fdtd2d_run``, or None when it cannot be built."""
    lib = load_library(SOURCE, FLAGS)
    if lib is None:
        return None
    fn = lib.acgpr_fdtd2d_run
    f, i, p = ctypes.c_float, ctypes.c_int, ctypes.c_void_p
    fn.argtypes = [i, i, i, i, p, p, p, f, f, f, i, p, p, p, i, p, p, p, p, f, f, i, i, p]
    fn.restype = ctypes.c_int
    return fn


@lru_cache(maxsize=None)
def load_lanes_kernel(lanes: int = LANES):
    """The ctypes function ``acgpr_fdtd2d_lanes_run`` (fdtd2d_lanes.c) built for ``lanes``
    traces per group (one of :data:`LANE_WIDTHS`), or None."""
    if lanes not in LANE_WIDTHS:
        raise ValueError(f"lanes must be one of {', '.join(map(str, LANE_WIDTHS))} (got {lanes})")
    lib = load_library(LANES_SOURCE, [*FLAGS, f"-DLANES={int(lanes)}"])
    if lib is None:
        return None
    fn = lib.acgpr_fdtd2d_lanes_run
    f, i, p = ctypes.c_float, ctypes.c_int, ctypes.c_void_p
    fn.argtypes = [i, p, i, i, i, p, p, p, p, p, f, f, f, i, p, p, p, i, p, p, p, p, f, f, i, i, i, p]
    fn.restype = ctypes.c_int
    return fn


@lru_cache(maxsize=1)
def wide_lanes() -> int:
    """16 where the lanes kernel's build has 512-bit vectors (``-march=native`` on a CPU with
    AVX-512), else :data:`LANES`; a group of 16 traces then takes one register per field where
    8 took half of one (docs/roofline.md section 5b). :data:`LANES` when it cannot be built."""
    lib = load_library(LANES_SOURCE, [*FLAGS, f"-DLANES={LANES}"])
    if lib is None:
        return LANES
    fn = lib.acgpr_fdtd2d_lanes_vector_floats
    fn.argtypes, fn.restype = [], ctypes.c_int
    return 16 if fn() >= 16 else LANES


def lane_groups(model_index: Sequence[int], lanes: int) -> np.ndarray:
    """Group boundaries, int32 (G + 1,): runs of consecutive traces of one model, cut into
    groups of at most ``lanes`` traces of as even a size as the run allows (a run of 12
    traces gives 6 + 6, not 8 + 4)."""
    index = np.asarray(model_index)
    cuts = [0] + [k for k in range(1, len(index)) if index[k] != index[k - 1]] + [len(index)]
    starts = [0]
    for a, b in zip(cuts[:-1], cuts[1:]):
        groups = -(-(b - a) // lanes)
        starts.extend(a + ((b - a) * (g + 1)) // groups for g in range(groups))
    return np.array(starts, dtype=np.int32)


def crew_size(groups: int, threads: int, steps: int = 64) -> int:
    """Threads that share each lane group's sweeps when a run of ``groups`` groups has
    ``threads`` threads and ``steps`` time steps a sweep: ``threads // groups`` where that is at
    least 2, at most ``steps`` (a member needs a step of each sweep), else 1 (one thread per
    group at a time). The kernel's own rule (fdtd2d_lanes.c, docs/roofline.md section 5c); the
    samples do not depend on it."""
    groups, threads, steps = max(1, int(groups)), max(1, int(threads)), max(1, min(int(steps), 64))
    return min(threads // groups, steps) if threads >= 2 * groups else 1


def lanes_for(model_index: Sequence[int], threads: int) -> int:
    """Traces per lane group for a run of the traces ``model_index`` (B,) on ``threads``
    threads: :func:`wide_lanes` (16 on a CPU with AVX-512) when its groups are three quarters
    full on average (idle lanes cost as much as busy ones) and either give every thread one or
    are few enough for the threads to share them (:func:`crew_size`), else :data:`LANES`, so
    that no thread waits for want of a group. Every lane does the same operations at any
    width: the samples are the same bits."""
    wide = wide_lanes()
    if wide == LANES:
        return LANES
    groups = len(lane_groups(model_index, wide)) - 1
    busy = groups >= max(1, threads) or crew_size(groups, threads) > 1
    return wide if busy and len(model_index) >= 0.75 * groups * wide else LANES
