"""A roofline for this machine and where the native FDTD kernel stands on it (issue #34).

    python benchmarks/roofline.py [--sizes 120x105,400x300,1000x600] [--threads 1,2]
                                  [--machine-rounds 3] [--repeats 3] [--updates 1.2e8]

Measures the machine (pipelines.physics.roofline.measure_machine: the stream a = a s + b in L1,
L2, L3 and DRAM, the FP32 peak with FMA and with separate mul and add; ``--machine-rounds``
times, spread before and after the profile, the best of each ceiling kept: other jobs on a
shared machine only slow a measurement down), prints the analytic flops and bytes of each kind of
node update with its arithmetic intensity and its bound per level for one trace per task and for
8 trace lanes, the bound of each grid with lanes and time blocking, and the per-kind profile of
the kernel (pipelines.physics.kernel_profile: differential whole-grid timing through simulate)
on each thread count, against its roofline. About a minute on 2 cores. The only thing written is
the ceilings' entry that ``acgpr bench`` keeps in the cache directory (the best seen).
"""

from __future__ import annotations

import argparse
import os
import time


def _pairs(text: str) -> list[tuple[int, int]]:
    """``"120x105,400x300"`` -> [(120, 105), (400, 300)] (cells nx x ny)."""
    out = []
    for item in filter(None, text.lower().split(",")):
        nx, ny = item.split("x")
        out.append((int(nx), int(ny)))
    return out


def print_machine(m) -> None:
    """The ceilings: GB/s per level and GFLOP/s per thread count."""
    head = "".join(f"{f'{t} thr GB/s':>13}" for t in m.threads)
    print(f"\nmachine: caches L1 {m.caches.l1 >> 10} KiB, L2 {m.caches.l2 >> 10} KiB per core, "
          f"L3 {m.caches.l3 >> 20} MiB shared")
    print(f"{'level':<6}{'set/thread':>12}{head}")
    for level, per in m.bandwidth_gbs.items():
        size = m.working_set[level]
        label = f"{size >> 20} MiB" if size >= 1 << 20 else f"{size >> 10} KiB"
        print(f"{level:<6}{label:>12}" + "".join(f"{per[t]:>13.1f}" for t in m.threads))
    for name, per in (("FP32 FMA", m.peak_fma_gflops), ("FP32 mul+add", m.peak_muladd_gflops)):
        print(f"{name:<18}" + "".join(f"{per[t]:>13.1f}" for t in m.threads) + "  GFLOP/s")


def print_kinds(m, threads: int) -> None:
    """The analytic table: per kind flops, bytes, AI and bounds on each level (lanes 1 and 8)."""
    from pipelines.physics.roofline import LEVELS, node_cost, pml_cost, roofline_bound

    kinds = [node_cost(0), node_cost(1), node_cost(3).combine(node_cost(2), -1, "extra pole (3rd)"),
             pml_cost("x"), pml_cost("y")]
    print(f"\nkinds of node update (per trace and time step; flops: add/sub/mul, no FMA); "
          f"bounds in Gcells/s on {threads} thread(s), one trace per task / 8 lanes")
    print(f"{'kind':<22}{'flops':>6}{'bytes':>7}{'AI':>6}{'L=8 B':>7}{'AI':>6}{'L1 B':>6}"
          + "".join(f"{lv + ' bound':>14}" for lv in LEVELS))
    for c in kinds:
        bounds = "".join(f"{roofline_bound(c, m, lv, threads).gcells:>7.2f}/"
                         f"{roofline_bound(c, m, lv, threads, lanes=8).gcells:<6.2f}" for lv in LEVELS)
        print(f"{c.kind:<22}{c.flops:>6.0f}{c.stream_bytes():>7.0f}{c.intensity():>6.2f}"
              f"{c.stream_bytes(8):>7.1f}{c.intensity(8):>6.2f}{c.l1_traffic():>6.0f}{bounds}")


def print_grids(m, sizes, threads: int) -> None:
    """The whole-grid bound (plain + PML mix, Debye 1 pole) per size, lanes and k."""
    from pipelines.physics.roofline import grid_bound, resident_level, working_set

    print(f"\ngrid bounds (plain + 10-cell PML, and with a 1-pole Debye soil), Gcells/s on {threads} "
          "thread(s), the level of the working set in brackets")
    cases = ((1, 1), (8, 1), (1, 4), (8, 4))
    print(f"{'grid':<22}{'MiB/trace':>10}" + "".join(f"{f'L={lanes} k={k}':>18}" for lanes, k in cases))
    for nx, ny in sizes:
        for poles, pml in ((0, 10), (1, 10)):
            ws = working_set(nx, ny, poles, pml)
            cells = []
            for lanes, k in cases:
                b = grid_bound(nx, ny, m, threads, poles, pml, lanes, k)
                cells.append(f"{b.gcells:>8.2f} [{resident_level(ws, m.caches, threads, lanes):>4}]")
            name = f"{nx}x{ny}{' Debye' if poles else ''}"
            print(f"{name:<22}{ws.trace / 2**20:>10.2f}" + "".join(f"{c:>18}" for c in cells))


def print_profile(rows) -> None:
    """The measured per-kind table against the roofline."""
    print(f"\n{'grid':<10}{'thr':>4} {'kind':<20}{'level':>6}{'ns/upd':>8}{'Gcells/s':>10}"
          f"{'bound':>8} {'limited by':<14}{'fraction':>9}")
    for r in rows:
        print(f"{f'{r.nx}x{r.ny}':<10}{r.threads:>4} {r.kind:<20}{r.bound.level:>6}{r.ns_per_update:>8.2f}"
              f"{r.gcells:>10.2f}{r.bound.gcells:>8.2f} {r.bound.limiter:<14}{r.fraction:>9.0%}")
    print("ns/upd: nanoseconds of one core per node update (threads / Gcells/s); Gcells/s: all threads; "
          "PML node: its E and H parts on top of the plain update")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=_pairs, default=_pairs("120x105,400x300,1000x600"))
    ap.add_argument("--threads", default=None, help="comma-separated kernel threads to profile (default: 1,all)")
    ap.add_argument("--machine-rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each variant and length")
    ap.add_argument("--updates", type=float, default=1.2e8, help="node updates of each variant's longer run")
    args = ap.parse_args()

    from pipelines.physics.bench import remember_ceilings
    from pipelines.physics.kernel_profile import profile_kernel
    from pipelines.physics.resources import native_threads
    from pipelines.physics.roofline import best_of, measure_machine

    counts = sorted({int(t) for t in args.threads.split(",")} if args.threads else {1, native_threads()})
    start, load0 = time.perf_counter(), os.getloadavg()[0]
    rounds = max(1, args.machine_rounds)
    machines = [measure_machine(threads=counts) for _ in range((rounds + 1) // 2)]
    first = best_of(machines)
    rows = [r for t in counts for r in profile_kernel(first, args.sizes, t, args.updates, args.repeats)]
    machines += [measure_machine(threads=counts) for _ in range(rounds // 2)]
    m = best_of(machines)
    remember_ceilings(m)  # acgpr bench's ceilings: the best of this and its own quick runs
    rows = [r.rebound(m) for r in rows]
    print_machine(m)
    for t in counts:
        print_kinds(m, t)
    for t in counts:
        print_grids(m, args.sizes, t)
    print_profile(rows)
    print(f"\n{time.perf_counter() - start:.0f} s; load average {load0:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after (other jobs share this machine: best of repeats, ratios)")


if __name__ == "__main__":
    main()
