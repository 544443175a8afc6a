"""The native FDTD kernels on dataset scenes: trace lanes against one trace per task, each with
its light cone and over the whole grid.

    python benchmarks/kernels.py [--preset quick] [--world quick|paper] [--scenes 12] [--rounds 2]

Builds every ``len(scenes) // --scenes``-th scene of the preset's dataset at each of its
frequencies (all its traces) and runs each model through both native kernels (trace lanes,
native/fdtd2d_lanes.c, and one trace per task, native/fdtd2d.c), with and without the light
cone (docs/design.md section 3), the four ways in a rotating order over ``--rounds`` rounds.
Prints the summed seconds and the rate (Gcells/s: whole-grid cells x iterations x traces over
seconds) of each way, the ratios, the share of node updates the cone skips (counted from the
grids, the sources and the receivers), and whether every Ez, Hx and Hy sample is the same bits
all four ways. Nothing is written. ``--world paper`` takes the quick preset's generate section
as it was before the utilities world (the paper world at the quick scale, 32 traces a B-scan:
what the stage made when issue #34 was filed; the same overrides as benchmarks/generate_stage.py).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def cone_share(nx: int, ny: int, iterations: int, src: np.ndarray, rx: np.ndarray, pad: int = 3) -> float:
    """Node updates inside both diamonds over those of the whole grid, for traces with sources
    ``src`` (B, 2) and receivers ``rx`` (B, 2) (node indices), as the kernel pads them."""
    i = np.arange(nx + 1)[:, None]
    j = np.arange(ny + 1)[None, :]
    done = 0
    for (si, sj), (ri, rj) in zip(src, rx):
        d_src = np.abs(i - si) + np.abs(j - sj)
        d_rx = np.abs(i - ri) + np.abs(j - rj)
        first = np.maximum(d_src - pad, 0)  # first step a node is inside the source's diamond
        last = np.minimum(iterations - 1, iterations + pad - d_rx)  # last step inside the receiver's
        done += int(np.clip(last - first + 1, 0, None).sum())
    return done / (len(src) * (nx + 1) * (ny + 1) * iterations)


def scene_models(gcfg, scenes: int):
    """(spec, compiled models, one per frequency) of ``scenes`` scenes spread evenly over the
    dataset that the generate config ``gcfg`` samples (every ``len // scenes``-th)."""
    from pipelines.physics.compiled import compile_model
    from pipelines.scenes import sample_scenes
    from pipelines.scenes.build import build_scene_models

    specs = sample_scenes(gcfg)
    for spec in specs[:: max(1, len(specs) // max(1, scenes))][:scenes]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield spec, [compile_model(m) for m in build_scene_models(spec, gcfg)]


def generate_config(preset: str, world: str = "quick"):
    """The generate section of ``preset``, or with ``world="paper"`` the quick preset's at the
    paper world (generate_stage.paper_world_toml's overrides)."""
    import tempfile
    from pathlib import Path

    from pipelines.config import resolve_config

    if world == "quick":
        return resolve_config(preset).generate
    if preset != "quick":
        raise SystemExit(f"error: --world paper is the quick preset's paper world (got --preset {preset})")
    from generate_stage import paper_world_toml  # benchmarks/generate_stage.py, beside this script

    with tempfile.TemporaryDirectory() as tmp:
        toml = Path(tmp) / "paper_world.toml"
        toml.write_text(paper_world_toml())
        return resolve_config(preset, [toml]).generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--world", choices=("quick", "paper"), default="quick",
                    help="the preset's own world, or the paper world at the quick scale (--preset quick only)")
    ap.add_argument("--scenes", type=int, default=12, help="scenes spread over the dataset")
    ap.add_argument("--rounds", type=int, default=2, help="timed runs of each way per model")
    args = ap.parse_args()

    from pipelines.physics.compiled import trace_set
    from pipelines.physics.solver_native import native_available, run_native

    if not native_available():
        raise SystemExit("error: the native kernel could not be built (no C compiler?); nothing to compare")
    gcfg = generate_config(args.preset, args.world)
    ways = [(k, c) for k in ("lanes", "trace") for c in (False, True)]
    seconds = {w: 0.0 for w in ways}
    same, shares, weights, cells, picked = True, [], [], 0.0, 0
    for _, models in scene_models(gcfg, args.scenes):
        picked += 1
        for cm in models:
            ts = trace_set([cm], gcfg.n_traces)
            out = {}
            for r in range(args.rounds):
                for w in ways[r % len(ways):] + ways[: r % len(ways)]:
                    t = time.perf_counter()
                    out[w] = run_native([cm], ts, light_cone=w[1], kernel=w[0])
                    seconds[w] += time.perf_counter() - t
            same &= all(np.array_equal(out[ways[0]][n], out[w][n]) for w in ways for n in ("Ez", "Hx", "Hy"))
            shares.append(cone_share(cm.nx, cm.ny, cm.iterations, ts.src, ts.rx))
            weights.append((cm.nx + 1) * (cm.ny + 1) * cm.iterations)
            cells += cm.nx * cm.ny * cm.iterations * gcfg.n_traces * args.rounds
    skipped = 1.0 - float(np.average(shares, weights=weights))
    print(f"{picked} scenes x {len(gcfg.frequencies)} frequencies x {gcfg.n_traces} traces, "
          f"{args.rounds} rounds each way; the light cone skips {skipped:.0%} of the node updates")
    base = seconds[("trace", False)]
    for w in ways:
        print(f"  {w[0]:5s} {'light cone' if w[1] else 'whole grid'}  {seconds[w]:8.1f} s  "
              f"{cells / seconds[w] / 1e9:5.2f} Gcells/s  {base / seconds[w]:4.2f}x the trace kernel's whole grid")
    print(f"  samples identical all four ways: {same}")


if __name__ == "__main__":
    main()
