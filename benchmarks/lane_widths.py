"""The trace-lanes kernel built for 8 and for 16 lanes, on the same models, in one process.

    python benchmarks/lane_widths.py [--quick-scenes 3] [--rounds 7] [--copies 2]

Times ``run_native`` (whole grid) with ``lanes=8`` and ``lanes=16``, alternating round by round,
on the 64-trace ``cylinder_Bscan_2D`` B-scan and on every frequency of ``--quick-scenes`` scenes
spread over the quick preset's dataset, each scene model's traces taken ``--copies`` times (one
model per copy, so that 16-lane groups give every thread one: a single 16-trace B-scan makes
only one). Prints each width's best rate (Gcells/s: cells x iterations x traces over seconds),
the ratio of the best times and whether every Ez, Hx and Hy sample is the same bits. 16 lanes
are one AVX-512 vector; on a CPU without AVX-512 the compiler splits them (docs/roofline.md
section 5b). Nothing is written; compare ratios, not rates, on a shared machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def cases(quick_scenes: int, copies: int) -> list[tuple[str, list, object]]:
    from kernels import scene_models  # benchmarks/kernels.py, beside this script
    from pipelines.config import resolve_config
    from pipelines.physics.compiled import compile_model, trace_set
    from pipelines.physics.examples import cylinder_bscan_2d

    bench = compile_model(cylinder_bscan_2d())
    out = [("cylinder_Bscan_2D, 64 traces", [bench], trace_set([bench], 64))]
    gcfg = resolve_config("quick").generate
    for spec, built in scene_models(gcfg, quick_scenes):
        for f, cm in zip(gcfg.frequencies, built):
            out.append((f"quick scene {spec.scene_id}, {f / 1e6:.0f} MHz ({cm.nx} x {cm.ny}) x {copies}",
                        [cm] * copies, trace_set([cm] * copies, gcfg.n_traces)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick-scenes", type=int, default=3, help="quick-preset scenes (all frequencies)")
    ap.add_argument("--rounds", type=int, default=7, help="timed runs of each width per model")
    ap.add_argument("--copies", type=int, default=2, help="copies of each quick model's traces in one run")
    args = ap.parse_args()
    if args.rounds < 1 or args.copies < 1 or args.quick_scenes < 0:
        raise SystemExit("error: --rounds and --copies must be at least 1, --quick-scenes at least 0")
    from pipelines.physics.solver_native import native_available, run_native

    if not native_available():
        raise SystemExit("error: the native kernel could not be built (no C compiler?)")
    print("lanes kernel, whole grid, best of", args.rounds, "alternating rounds; Gcells/s")
    print(f"{'model':58s} {'8 lanes':>8s} {'16 lanes':>9s}  speed-up  same bits")
    ratios = []
    for label, models, ts in cases(args.quick_scenes, args.copies):
        best, out = {8: float("inf"), 16: float("inf")}, {}
        for r in range(args.rounds):
            for lanes in ((8, 16) if r % 2 == 0 else (16, 8)):
                t = time.perf_counter()
                out[lanes] = run_native(models, ts, light_cone=False, kernel="lanes", lanes=lanes)
                best[lanes] = min(best[lanes], time.perf_counter() - t)
        same = all(np.array_equal(out[8][c], out[16][c]) for c in ("Ez", "Hx", "Hy"))
        m = models[0]
        cells = m.nx * m.ny * m.iterations * len(ts.model_index)
        ratios.append(best[8] / best[16])
        print(f"{label:58s} {cells / best[8] / 1e9:8.2f} {cells / best[16] / 1e9:9.2f}  {ratios[-1]:7.2f}x  {same}")
    print(f"16 / 8 lanes over {len(ratios)} models: median {np.median(ratios):.2f}x, "
          f"range {min(ratios):.2f}-{max(ratios):.2f}x")


if __name__ == "__main__":
    main()
