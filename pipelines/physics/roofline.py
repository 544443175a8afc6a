"""A roofline of this machine for the native FDTD kernel (issue #34; docs/roofline.md).

Two halves:

- the machine: :func:`measure_machine` times native/roofline.c, built the way the kernel is
  (same compiler and flags): a read+write stream ``a[i] = a[i] * s + b[i]`` at working sets
  that sit in L1, L2, L3 and DRAM, and the FP32 peak (AVX2 FMA, and separate mul and add, the
  kernel's instruction mix), on one thread and on all of them;
- the kernel: :func:`node_cost` and :func:`pml_cost` count the flops and bytes of each kind of
  node update per time step, read off native/fdtd2d.c, and :func:`roofline_bound` gives
  min(peak, AI x bandwidth) in Gcells/s for the level the working set lives in, for two
  layouts (``lanes=1``: one trace per task, today's; ``lanes=L``: L traces of one B-scan
  interleaved [node][lane], one coefficient load serving L traces) and ``k`` time steps fused
  per sweep (time blocking: the outer level's traffic drops by k).

Units: bytes; seconds; GB/s = 1e9 bytes/s; GFLOP/s = 1e9 flop/s; Gcells/s = 1e9 node updates
(one node of one trace for one time step) per second, summed over the threads.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from .resources import native_threads

LEVELS = ("L1", "L2", "L3", "DRAM")
STREAM_BYTES_PER_ELEMENT = 12  # a = a s + b: two 4-byte loads, one 4-byte store (no write-allocate)
STREAM_ARRAYS = 2
_GUESS_GBS = {"L1": 250.0, "L2": 140.0, "L3": 80.0, "DRAM": 25.0}  # per thread, sizes the timed blocks
_GUESS_GFLOPS = 90.0  # per thread


@dataclass(frozen=True)
class CacheSizes:
    """Data cache capacities in bytes: ``l1`` and ``l2`` per core, ``l3`` shared by the cores."""

    l1: int = 32 << 10
    l2: int = 512 << 10
    l3: int = 32 << 20


def _parse_size(text: str) -> int:
    """``"32K"`` -> 32768 bytes (sysfs cache sizes)."""
    text = text.strip().upper()
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(text[-1:], 1)
    return int(text.rstrip("KMG")) * scale


def detect_caches(root: Path = Path("/sys/devices/system/cpu/cpu0/cache")) -> CacheSizes:
    """Cache capacities of cpu0 from sysfs; the defaults of :class:`CacheSizes` where unknown."""
    found: dict[int, int] = {}
    try:
        for index in sorted(root.glob("index*")):
            if (index / "type").read_text().strip() in ("Data", "Unified"):
                found[int((index / "level").read_text())] = _parse_size((index / "size").read_text())
    except (OSError, ValueError):
        found = {}
    d = CacheSizes()
    return CacheSizes(found.get(1, d.l1), found.get(2, d.l2), found.get(3, d.l3))


def stream_working_sets(caches: CacheSizes, threads: int, quick: bool = False) -> dict[str, int]:
    """Bytes per thread of the stream's two arrays at each level: half of L1, half of L2,
    an eighth of L3 shared out over ``threads`` (at least 4x L2), and 4x L3 (2x when ``quick``)."""
    return {"L1": caches.l1 // 2, "L2": caches.l2 // 2,
            "L3": max(caches.l3 // (8 * max(1, threads)), 4 * caches.l2),
            "DRAM": (2 if quick else 4) * caches.l3}


@dataclass(frozen=True)
class MachineRoofline:
    """Measured ceilings of this machine (best of the repeats; the machine may be shared).

    threads: the thread counts measured, ascending (1 and all the kernel uses).
    working_set: level -> bytes per thread of the stream's two arrays.
    bandwidth_gbs: level -> threads -> GB/s of the stream, all threads together.
    peak_fma_gflops, peak_muladd_gflops: threads -> FP32 GFLOP/s, all threads together, of
    AVX2 FMA chains and of separate mul and add chains (the kernel's mix; no FMA).
    """

    caches: CacheSizes
    threads: tuple[int, ...]
    working_set: Mapping[str, int]
    bandwidth_gbs: Mapping[str, Mapping[int, float]]
    peak_fma_gflops: Mapping[int, float]
    peak_muladd_gflops: Mapping[int, float]

    def bandwidth(self, level: str, threads: int) -> float:
        """GB/s of ``level`` with ``threads`` threads (a measured count)."""
        return self.bandwidth_gbs[level][threads]

    def peak(self, threads: int, fma: bool = False) -> float:
        """FP32 GFLOP/s with ``threads`` threads: FMA chains, or separate mul and add."""
        return (self.peak_fma_gflops if fma else self.peak_muladd_gflops)[threads]


def _library():
    from .native.roofline_loader import load_roofline

    lib = load_roofline()
    if lib is None:
        raise RuntimeError("the roofline micro-benchmark could not be built (is a C compiler installed?)")
    return lib


def stream_bandwidth(bytes_per_thread: int, threads: int, seconds: float = 0.02,
                     repeats: int = 5, guess_gbs: float = 50.0) -> float:
    """Best GB/s (all threads together) of ``repeats`` timed blocks of the stream over
    ``bytes_per_thread`` bytes of arrays per thread (12 bytes moved per element of 8 held);
    each block runs about ``seconds`` if a thread streams ``guess_gbs`` GB/s."""
    lib = _library()
    n = max(16, bytes_per_thread // (4 * STREAM_ARRAYS))
    reps = max(1, round(guess_gbs * 1e9 * seconds / (STREAM_BYTES_PER_ELEMENT * n)))
    times = (ctypes.c_double * repeats)()
    if lib.acgpr_roof_stream(n, reps, repeats, threads, 0.5, times) != 0:
        raise MemoryError(f"the stream benchmark could not allocate {bytes_per_thread} bytes per thread")
    best = min(t for t in times if t > 0)
    return threads * reps * n * STREAM_BYTES_PER_ELEMENT / best / 1e9


def peak_gflops(threads: int, fma: bool, seconds: float = 0.02, repeats: int = 5) -> float:
    """Best FP32 GFLOP/s (all threads together) of ``repeats`` runs of independent AVX2 chains
    of about ``seconds`` each: FMA (``fma``) or separate mul and add."""
    lib = _library()
    per_iter = lib.acgpr_roof_peak_flops_per_iter(int(fma))
    if per_iter <= 0:
        raise RuntimeError("the peak benchmark needs AVX (built without it)")
    iters = max(1, round(_GUESS_GFLOPS * 1e9 * seconds / per_iter))
    sink = ctypes.c_float()
    best = min(lib.acgpr_roof_peak(iters, threads, int(fma), 1.0, 1e-7, ctypes.byref(sink))
               for _ in range(repeats))
    return threads * iters * per_iter / best / 1e9


def measure_machine(threads: Sequence[int] | None = None, quick: bool = False,
                    repeats: int | None = None, caches: CacheSizes | None = None,
                    working_sets: Mapping[str, int] | None = None) -> MachineRoofline:
    """Measure the stream bandwidth per level and the FP32 peak on each thread count
    (default: 1 and :func:`pipelines.physics.resources.native_threads`), best of ``repeats``
    short blocks each (default 9 of about 10 ms; ``quick``: 5 of about 5 ms and a smaller DRAM
    set, 1.7 s in all on the shared 2-core machine of docs/roofline.md, most of it waiting on a
    busy second core). ``working_sets`` (level -> bytes per thread) replaces
    :func:`stream_working_sets`."""
    caches = caches or detect_caches()
    counts = tuple(sorted(set(threads or (1, native_threads()))))
    sets = dict(working_sets or stream_working_sets(caches, counts[-1], quick))
    block, repeats = (0.005 if quick else 0.01), (repeats or (5 if quick else 9))
    peak_gflops(counts[-1], True, seconds=0.05, repeats=1)  # warm-up: clocks up, threads started
    bandwidth = {level: {t: stream_bandwidth(size, t, block, repeats, _GUESS_GBS.get(level, 20.0))
                         for t in counts} for level, size in sets.items()}
    fma = {t: peak_gflops(t, True, block, repeats) for t in counts}
    muladd = {t: peak_gflops(t, False, block, repeats) for t in counts}
    return MachineRoofline(caches, counts, sets, bandwidth, fma, muladd)


def best_of(machines: Sequence[MachineRoofline]) -> MachineRoofline:
    """The highest of each ceiling over several measurements of one machine (a shared machine's
    other jobs only ever slow a measurement down); the first one's caches and sizes."""
    first = machines[0]
    top = (lambda get: {key: max(get(m)[key] for m in machines) for key in get(first)})
    bandwidth = {level: top(lambda m, lv=level: m.bandwidth_gbs[lv]) for level in first.bandwidth_gbs}
    return MachineRoofline(first.caches, first.threads, dict(first.working_set), bandwidth,
                           top(lambda m: m.peak_fma_gflops), top(lambda m: m.peak_muladd_gflops))


def machine_to_dict(m: MachineRoofline) -> dict:
    """A JSON-ready form of ``m`` (:func:`machine_from_dict` reads it back)."""
    return {"caches": [m.caches.l1, m.caches.l2, m.caches.l3], "threads": list(m.threads),
            "working_set": dict(m.working_set),
            "bandwidth_gbs": {lv: {str(t): v for t, v in per.items()} for lv, per in m.bandwidth_gbs.items()},
            "peak_fma_gflops": {str(t): v for t, v in m.peak_fma_gflops.items()},
            "peak_muladd_gflops": {str(t): v for t, v in m.peak_muladd_gflops.items()}}


def machine_from_dict(d: Mapping) -> MachineRoofline:
    """The :class:`MachineRoofline` of :func:`machine_to_dict`'s output (thread keys back to int)."""
    ints = (lambda per: {int(t): float(v) for t, v in per.items()})
    return MachineRoofline(CacheSizes(*(int(v) for v in d["caches"])), tuple(int(t) for t in d["threads"]),
                           {lv: int(v) for lv, v in d["working_set"].items()},
                           {lv: ints(per) for lv, per in d["bandwidth_gbs"].items()},
                           ints(d["peak_fma_gflops"]), ints(d["peak_muladd_gflops"]))


# --------------------------------------------------------------------------- the kernel's work


@dataclass(frozen=True)
class UpdateCost:
    """Work of one kind of node update, for one trace and one time step (native/fdtd2d.c).

    flops: float32 adds, subtractions and multiplications, each counted once (the kernel is
    built with -std=c99, so GCC contracts no mul + add into an FMA).
    field_bytes: bytes of the trace's own arrays (Ez, Hx, Hy, Debye histories, PML histories)
    moved between the core and the level holding the working set: an array read and written
    once per step counts 8 bytes, whatever the row sweep re-reads of it from L1.
    coeff_bytes: bytes of the model's node coefficient arrays (ca, cb, zt; 4 each) read.
    l1_bytes: bytes of every load and store the loops issue (L1 traffic), of which
    l1_coeff_bytes load coefficients (shared by the traces of a lane layout).
    """

    kind: str
    flops: float
    field_bytes: float
    coeff_bytes: float
    l1_bytes: float
    l1_coeff_bytes: float

    def stream_bytes(self, lanes: int = 1) -> float:
        """Bytes per node update from the working set's level, coefficients shared by ``lanes`` traces."""
        return self.field_bytes + self.coeff_bytes / lanes

    def l1_traffic(self, lanes: int = 1) -> float:
        """Bytes per node update through L1, coefficient loads shared by ``lanes`` traces."""
        return self.l1_bytes - self.l1_coeff_bytes + self.l1_coeff_bytes / lanes

    def intensity(self, lanes: int = 1, k: int = 1) -> float:
        """Arithmetic intensity, flop per byte from the working set's level (k steps per sweep)."""
        return self.flops * k / self.stream_bytes(lanes)

    def combine(self, other: "UpdateCost", weight: float = 1.0, kind: str | None = None) -> "UpdateCost":
        """This cost plus ``weight`` times ``other`` (weight -1: the difference of two kinds)."""
        return UpdateCost(kind or self.kind, self.flops + weight * other.flops,
                          self.field_bytes + weight * other.field_bytes,
                          self.coeff_bytes + weight * other.coeff_bytes,
                          self.l1_bytes + weight * other.l1_bytes,
                          self.l1_coeff_bytes + weight * other.l1_coeff_bytes)


#: The native kernels the counts describe (pipelines.physics.solver_native.KERNELS less "auto").
KERNELS: tuple[str, ...] = ("trace", "lanes")


def _check_kernel(kernel: str) -> None:
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)} (got {kernel!r})")


def node_cost(poles: int = 0, kernel: str = "trace") -> UpdateCost:
    """One interior node, H and E parts, with ``poles`` Debye poles (the kernel updates every node
    of a dispersive model through the pole loop); ``kernel`` "trace" (native/fdtd2d.c, below) or
    "lanes" (:func:`lanes_node_cost`).

    h_row: hx -= dby (ez[j+1] - ez[j]) and hy += dbx (ezn - ez): 3 flops each; loads ez[j+1],
    ez, hx and ezn, ez, hy, stores hx, hy (8 accesses). e_row, no pole: ez = ca ez + (cb idx)
    (hy - hyp) - (cb idy) (hx - hx[j-1]): 5 mul + 4 add/sub; loads ez, ca, cb, hy, hyp, hx,
    hx[j-1], stores ez (8 accesses). Total 15 flops, 64 L1 bytes; from the working set's level
    Ez, Hx, Hy read and written (24 bytes) and ca, cb read (8 bytes).
    Each pole p: tb = t - z ez (2), phi += ep tb (2; the one-pole loop's 0 + ep tb), t = eq tb
    + z ez (3): 7 flops, the tz history read and written (8) and zt read (4); with any pole the
    E update adds - cb phi (2 flops). L1: the fused one-pole loop adds the loads of t and z and
    the store of t (12 bytes); two or more poles run pole-major passes through a row buffer
    (zeroed, 4 bytes; per pole loads t, z, ez, phi and stores t, phi, 24 bytes; the final pass
    loads phi, 4 bytes).
    """
    if poles < 0:
        raise ValueError(f"poles must be >= 0 (got {poles})")
    _check_kernel(kernel)
    if kernel == "lanes" and poles <= 1:
        return lanes_node_cost(poles)
    flops = 15 + (2 + 7 * poles if poles else 0)
    l1 = 64 if poles == 0 else 76 if poles == 1 else 72 + 24 * poles
    name = "plain node" if poles == 0 else f"Debye node ({poles} pole{'s' if poles > 1 else ''})"
    return UpdateCost(name, flops, 24 + 8 * poles, 8 + 4 * poles, l1, 8 + 4 * poles)


def lanes_node_cost(poles: int = 0) -> UpdateCost:
    """One interior node in the trace-lanes kernel's fused span (native/fdtd2d_lanes.c), per
    trace, for no pole or one (several poles take the generic passes: :func:`node_cost`'s
    counts). The E update reads cbx = cb inv_dx and cby = cb inv_dy from arrays (2 muls fewer:
    13 flops, 22 with a pole); Ez of the next column and the new Hx of the previous one stay in
    registers, so the loop issues 5 field loads (ez[j+1], hx, ezn, hy, hyp) and 3 stores (hx,
    hy, ez): 32 bytes per trace, plus 3 coefficient broadcasts (ca, cbx, cby: 12 bytes) that
    serve every lane. A pole adds the history's load and store (8) and the zt and cb
    broadcasts (8, shared). From the working set's level: Ez, Hx, Hy (and the history) read
    and written, ca, cbx, cby (and zt, cb) read."""
    if poles not in (0, 1):
        raise ValueError(f"the fused span has no pole or one (got {poles})")
    if poles == 0:
        return UpdateCost("plain node (lanes)", 13, 24, 12, 32 + 12, 12)
    return UpdateCost("Debye node (1 pole, lanes)", 22, 32, 20, 40 + 20, 20)


def pml_cost(slab: str, kernel: str = "trace") -> UpdateCost:
    """The CFS-PML share of one node of a slab, E and H parts together, on top of its
    :func:`node_cost`. Each part: d = (f1 - f0) inv_d (2), f += c (c0 d + c1 psi) (5),
    psi = c2 psi - c3 d (3): 10 flops; from the working set's level only the psi history is
    read and written (8 bytes): the fields and cb were just swept in the same row (L1).
    slab "x" (rows next to x = 0 and x = max; the whole row, coefficients per row in
    registers): L1 loads ezn, ez, hy, psi + stores hy, psi (H), loads hy, hyp, cb, ez, psi +
    stores ez, psi (E): 52 bytes, 4 of them cb. slab "y" (columns next to y = 0 and y = max;
    loops of pml_cells nodes per row, coefficients c0..c3 per column): H adds the loads of c0..c3,
    E of c0..c3 and cb: 84 bytes, 36 of them coefficients.
    The lanes kernel does the same arithmetic inside the fused span, the fields already in
    registers: per part the psi history's load and store (8 bytes) and cb's broadcast for the E
    part; "y" adds the four per-column coefficient broadcasts per part (shared by the lanes).
    """
    _check_kernel(kernel)
    if slab not in ("x", "y"):
        raise ValueError(f"slab must be 'x' or 'y' (got {slab!r})")
    if kernel == "lanes":
        coeff = 4 + (32 if slab == "y" else 0)
        return UpdateCost(f"PML node ({slab} slab, lanes)", 20, 16, 0, 16 + coeff, coeff)
    if slab == "x":
        return UpdateCost("PML node (x slab)", 20, 16, 0, 52, 4)
    return UpdateCost("PML node (y slab)", 20, 16, 0, 84, 36)


def pml_nodes(nx: int, ny: int, pml_cells: int) -> tuple[int, int]:
    """PML nodes per step of one trace (each with an E and an H part): x slabs 2 T ny, y slabs
    2 T nx (T = pml_cells; the corners are in both)."""
    return 2 * pml_cells * ny, 2 * pml_cells * nx


def pml_mix(nx: int, ny: int, pml_cells: int, kernel: str = "trace") -> UpdateCost:
    """The average PML node of an nx x ny grid: x- and y-slab nodes weighted by their counts."""
    x, y = pml_nodes(nx, ny, pml_cells)
    zero = UpdateCost("PML node", 0, 0, 0, 0, 0)
    if x + y == 0:
        return zero
    return zero.combine(pml_cost("x", kernel), x / (x + y)).combine(pml_cost("y", kernel), y / (x + y))


def grid_cost(nx: int, ny: int, poles: int = 0, pml_cells: int = 0, kernel: str = "trace") -> UpdateCost:
    """The average work per cell (nx ny cells, the Mcells/s convention) of one step of the kernel
    over the whole grid: every node's :func:`node_cost` plus the PML nodes' :func:`pml_cost`."""
    x, y = pml_nodes(nx, ny, pml_cells)
    cells = nx * ny
    cost = (node_cost(poles, kernel).combine(pml_cost("x", kernel), x / cells)
            .combine(pml_cost("y", kernel), y / cells))
    return UpdateCost(f"{nx} x {ny} grid", cost.flops, cost.field_bytes, cost.coeff_bytes,
                      cost.l1_bytes, cost.l1_coeff_bytes)


@dataclass(frozen=True)
class WorkingSet:
    """Bytes a run keeps live: ``trace`` per trace (Ez, Hx, Hy, Debye and PML histories) and
    ``model`` per model (ca, cb, zt, the PML profiles), shared by the traces of a B-scan."""

    trace: int
    model: int


def working_set(nx: int, ny: int, poles: int = 0, pml_cells: int = 0) -> WorkingSet:
    """The kernel's arrays for an nx x ny-cell grid: (nx + 1)(ny + 1) nodes of float32."""
    nodes = (nx + 1) * (ny + 1)
    psi = 2 * pml_cells * (nx + ny) * 2
    return WorkingSet(4 * (nodes * (3 + poles) + psi), 4 * (nodes * (2 + poles) + 32 * pml_cells))


def resident_level(ws: WorkingSet, caches: CacheSizes, threads: int, lanes: int = 1) -> str:
    """The innermost level that holds the working set: each core's traces in flight (``lanes``
    of them) and their model in its own L1 or L2, or all threads' traces and one model in L3."""
    per_core = lanes * ws.trace + ws.model
    if per_core <= caches.l1:
        return "L1"
    if per_core <= caches.l2:
        return "L2"
    return "L3" if threads * lanes * ws.trace + ws.model <= caches.l3 else "DRAM"


# --------------------------------------------------------------------------- the bound


@dataclass(frozen=True)
class RooflineBound:
    """The roofline of one kind of update on one level, Gcells/s (all threads).

    gcells = min(compute, memory, inner, l1): compute = peak / flops; memory = k x bandwidth of
    the working set's level / stream bytes (k steps fused per sweep); inner = bandwidth of the
    level inside it / stream bytes (where a k-step tile lives; inf when k = 1 or on L1);
    l1 = L1 bandwidth / L1 bytes. ``limiter`` names the smallest ("FP32 peak", "L3 bandwidth",
    "L2 bandwidth" for a k-step tile's level, "L1 traffic"); ``intensity`` is flop per byte
    from the working set's level (k included)."""

    level: str
    gcells: float
    compute: float
    memory: float
    inner: float
    l1: float
    limiter: str
    intensity: float


def bound_gcells(flops: float, stream_bytes: float, l1_bytes: float, peak_gflops: float,
                 level_gbs: float, l1_gbs: float, inner_gbs: float = math.inf,
                 k: int = 1) -> dict[str, float]:
    """The four ceilings in Gcells/s (GFLOP/s / flop, GB/s / byte); see :class:`RooflineBound`."""
    div = (lambda a, b: a / b if b > 0 else math.inf)
    return {"compute": div(peak_gflops, flops), "memory": div(k * level_gbs, stream_bytes),
            "inner": div(inner_gbs, stream_bytes) if k > 1 else math.inf,
            "l1": div(l1_gbs, l1_bytes)}


def roofline_bound(cost: UpdateCost, machine: MachineRoofline, level: str, threads: int,
                   lanes: int = 1, k: int = 1, fma: bool = False) -> RooflineBound:
    """The bound of ``cost`` with its working set in ``level`` on ``threads`` threads, ``lanes``
    traces per coefficient load and ``k`` time steps per sweep (peak: separate mul and add,
    the kernel's code, unless ``fma``)."""
    inner = LEVELS[LEVELS.index(level) - 1] if level != "L1" else None
    c = bound_gcells(cost.flops, cost.stream_bytes(lanes), cost.l1_traffic(lanes),
                     machine.peak(threads, fma), machine.bandwidth(level, threads),
                     machine.bandwidth("L1", threads),
                     machine.bandwidth(inner, threads) if inner else math.inf, k if inner else 1)
    if level == "L1":
        c["memory"] = math.inf  # the L1 ceiling counts every access there
    which = min(c, key=c.__getitem__)
    names = {"compute": "FP32 peak", "memory": f"{level} bandwidth", "inner": f"{inner} bandwidth",
             "l1": "L1 traffic"}
    return RooflineBound(level, c[which], c["compute"], c["memory"], c["inner"], c["l1"],
                         names[which], cost.intensity(lanes, k if inner else 1))


def grid_bound(nx: int, ny: int, machine: MachineRoofline, threads: int, poles: int = 0,
               pml_cells: int = 0, lanes: int = 1, k: int = 1, kernel: str = "trace") -> RooflineBound:
    """The bound of the kernel's whole-grid step on an nx x ny grid (:func:`grid_cost` of
    ``kernel``'s counts), its working set placed by :func:`resident_level`."""
    level = resident_level(working_set(nx, ny, poles, pml_cells), machine.caches, threads, lanes)
    return roofline_bound(grid_cost(nx, ny, poles, pml_cells, kernel), machine, level, threads, lanes, k)


def fraction_of_roofline(measured_gcells: float, cost: UpdateCost, machine: MachineRoofline,
                         level: str, threads: int, lanes: int = 1, k: int = 1) -> float:
    """``measured_gcells`` (Gcells/s, all threads) over the :func:`roofline_bound` of ``cost``."""
    return measured_gcells / roofline_bound(cost, machine, level, threads, lanes, k).gcells
