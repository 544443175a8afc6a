"""A lane group's sweeps shared by a crew of threads, against one thread per group, on the quick
preset's B-scans.

    python benchmarks/crews.py [--scenes 4] [--rounds 5] [--threads 2]

Every frequency of ``--scenes`` scenes spread over the quick preset's dataset (its traces per
B-scan), each on ``--threads`` threads three ways, with the light cone, in a rotating order
round by round: the one-trace-per-task kernel (native/fdtd2d.c, the engine when issue #34 was
filed); the trace-lanes kernel at 8 lanes in groups of 8, one thread each (what the library
ran before crews); and the lanes kernel at the width ``native.lanes_for`` now picks, each
group's sweeps split between a crew of threads (16 lanes on a CPU with AVX-512: one 16-trace
group, a crew of two; docs/roofline.md section 5c). Prints each model's best seconds of each
way, the summed best times and their ratios, and whether every Ez, Hx and Hy sample is the
same bits all three ways. Nothing is written. Compare ratios, not seconds, on a shared machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=4, help="scenes spread over the dataset")
    ap.add_argument("--rounds", type=int, default=5, help="timed runs of each way per model")
    ap.add_argument("--threads", type=int, default=2, help="threads of every run")
    args = ap.parse_args()
    if args.scenes < 1 or args.rounds < 1 or args.threads < 2:
        raise SystemExit("error: --scenes and --rounds must be at least 1, --threads at least 2")

    from kernels import scene_models  # benchmarks/kernels.py, beside this script
    from pipelines.config import resolve_config
    from pipelines.physics.compiled import trace_set
    from pipelines.physics.native import crew_size, lane_groups, lanes_for
    from pipelines.physics.solver_native import native_available, run_native

    if not native_available():
        raise SystemExit("error: the native kernel could not be built (no C compiler?); nothing to compare")
    gcfg = resolve_config("quick").generate
    ts0 = trace_set([next(scene_models(gcfg, 1))[1][0]], gcfg.n_traces)
    wide = lanes_for(ts0.model_index, args.threads)
    crew = crew_size(len(lane_groups(ts0.model_index, wide)) - 1, args.threads)
    ways = {"one trace a task": ("trace", 0), "lanes, one thread a group, 8 lanes": ("lanes", 8),
            f"lanes, crews of {crew}, {wide} lanes": ("lanes", wide)}
    names = list(ways)
    print(f"{gcfg.n_traces} traces a B-scan on {args.threads} threads; best of {args.rounds} rounds each way")
    best_sum = dict.fromkeys(names, 0.0)
    ratios, same = [], True
    for spec, models in scene_models(gcfg, args.scenes):
        for f, cm in zip(gcfg.frequencies, models):
            ts = trace_set([cm], gcfg.n_traces)
            best, out = dict.fromkeys(names, float("inf")), {}
            for r in range(args.rounds):
                for w in names[r % 3:] + names[: r % 3]:
                    kernel, lanes = ways[w]
                    t = time.perf_counter()
                    out[w] = run_native([cm], ts, kernel=kernel, lanes=lanes, threads=args.threads)
                    best[w] = min(best[w], time.perf_counter() - t)
            same &= all(np.array_equal(out[names[0]][c], out[w][c]) for w in names for c in ("Ez", "Hx", "Hy"))
            ratios.append(best[names[1]] / best[names[2]])
            for w in names:
                best_sum[w] += best[w]
            print(f"  scene {spec.scene_id:4d}, {f / 1e6:4.0f} MHz ({cm.nx} x {cm.ny}, {cm.iterations} steps): "
                  + " / ".join(f"{best[w]:.3f}" for w in names) + f" s; crews {ratios[-1]:.2f}x", flush=True)
    for w in names:
        print(f"  {w:38s} {best_sum[w]:7.2f} s (summed best)  {best_sum[names[0]] / best_sum[w]:.2f}x one trace a task")
    print(f"  crews / one thread a group: {best_sum[names[1]] / best_sum[names[2]]:.2f}x summed; per model median "
          f"{np.median(ratios):.2f}x, {min(ratios):.2f}-{max(ratios):.2f}x")
    print(f"  samples identical all three ways: {same}")


if __name__ == "__main__":
    main()
