"""The trace-lanes kernel of the working tree against the same kernel at another git revision,
in one process, interleaved round by round.

    python benchmarks/kernel_ab.py --against REV [--rounds 7] [--quick-scenes 0] [--light-cone]

Builds ``pipelines/physics/native/fdtd2d_lanes.c`` as it is at ``REV`` (``git show``) and as it
is in the working tree, loads both libraries, and times ``run_native`` on the same compiled
models with each, the two alternating (A B, then B A, ...), so that a machine whose pace drifts
slows both alike. Models: the 60- and 64-trace ``cylinder_Bscan_2D`` B-scan, and with
``--quick-scenes N`` every frequency of N scenes spread over the quick preset's dataset (all their
traces). Prints, per model, each kernel's best rate (Gcells/s: cells x iterations x traces over
seconds, the whole grid counted also where the light cone skips nodes), the ratio of the best
times, and whether every Ez, Hx and Hy sample is the same bits. Nothing is written. The method
of docs/roofline.md section 5a; compare ratios, not rates, on a shared machine.
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SOURCE = "pipelines/physics/native/fdtd2d_lanes.c"


def source_at(rev: str, into: Path) -> Path:
    """The lanes kernel's source at git revision ``rev``, written into the folder ``into``."""
    out = subprocess.run(["git", "show", f"{rev}:{SOURCE}"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"error: git show {rev}:{SOURCE}: {out.stderr.strip() or 'failed'}")
    path = into / "fdtd2d_lanes.c"
    path.write_text(out.stdout)
    return path


def build(source: Path, lanes: int):
    """The ctypes entry point of ``source`` built as the package builds its kernel."""
    from pipelines.native_build import load_library
    from pipelines.physics import native

    lib = load_library(source, [*native.FLAGS, f"-DLANES={lanes}"])
    if lib is None:
        raise SystemExit(f"error: {source} could not be built (no C compiler, or it does not compile)")
    fn = lib.acgpr_fdtd2d_lanes_run
    fn.argtypes = native.load_lanes_kernel(lanes).argtypes  # the entry point's signature, as the package declares it
    fn.restype = ctypes.c_int
    return fn


@contextmanager
def lanes_kernel(fn):
    """run_native's lanes kernel replaced by ``fn`` while the block runs."""
    from pipelines.physics import solver_native

    saved = solver_native.load_lanes_kernel
    solver_native.load_lanes_kernel = lambda lanes: fn
    try:
        yield
    finally:
        solver_native.load_lanes_kernel = saved


def models(quick_scenes: int) -> list[tuple[str, object, object]]:
    from pipelines.physics.compiled import compile_model, trace_set
    from pipelines.physics.examples import cylinder_bscan_2d

    bench = compile_model(cylinder_bscan_2d())
    out = [(f"cylinder_Bscan_2D, {n} traces", bench, trace_set([bench], n)) for n in (60, 64)]
    if quick_scenes:
        from kernels import scene_models  # benchmarks/kernels.py, beside this script
        from pipelines.config import resolve_config

        gcfg = resolve_config("quick").generate
        for spec, built in scene_models(gcfg, quick_scenes):
            for f, cm in zip(gcfg.frequencies, built):
                out.append((f"quick scene {spec.scene_id}, {f / 1e6:.0f} MHz ({cm.nx} x {cm.ny})", cm,
                            trace_set([cm], gcfg.n_traces)))
    return out


def compare(kernels: dict, cases: list, rounds: int, light_cone: bool, lanes: int = 8) -> list[dict]:
    """Per case: the best seconds of each kernel over ``rounds`` alternating rounds and whether
    their samples are the same bits; ``lanes``: the width both kernels were built for."""
    from pipelines.physics.solver_native import run_native

    rows = []
    names = list(kernels)
    for label, cm, ts in cases:
        best = {k: float("inf") for k in names}
        out = {}
        for r in range(rounds):
            for k in (names if r % 2 == 0 else names[::-1]):
                with lanes_kernel(kernels[k]):
                    t = time.perf_counter()
                    out[k] = run_native([cm], ts, light_cone=light_cone, kernel="lanes", lanes=lanes)
                    best[k] = min(best[k], time.perf_counter() - t)
        same = all(np.array_equal(out[names[0]][c], out[names[1]][c]) for c in ("Ez", "Hx", "Hy"))
        cells = cm.nx * cm.ny * cm.iterations * len(ts.model_index)
        rows.append({"model": label, "seconds": best, "gcells": {k: cells / best[k] / 1e9 for k in names},
                     "ratio": best[names[0]] / best[names[1]], "same": same})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", required=True, help="git revision whose lanes kernel is the baseline")
    ap.add_argument("--rounds", type=int, default=7, help="timed runs of each kernel per model")
    ap.add_argument("--quick-scenes", type=int, default=0, help="quick-preset scenes to add (all frequencies)")
    ap.add_argument("--light-cone", action="store_true", help="time with the light cone (default: whole grid)")
    ap.add_argument("--lanes", type=int, default=8, choices=(4, 8, 16))
    args = ap.parse_args()
    if args.rounds < 1:
        raise SystemExit("error: --rounds must be at least 1")

    from pipelines.physics.solver_native import native_available

    if not native_available():
        raise SystemExit("error: the native kernel could not be built (no C compiler?); nothing to compare")
    with tempfile.TemporaryDirectory() as tmp:
        base = build(source_at(args.against, Path(tmp)), args.lanes)
    kernels = {args.against: base, "working tree": build(ROOT / SOURCE, args.lanes)}
    rows = compare(kernels, models(args.quick_scenes), args.rounds, args.light_cone, args.lanes)
    grid = "light cone" if args.light_cone else "whole grid"
    print(f"lanes kernel ({args.lanes} lanes, {grid}), best of {args.rounds} alternating rounds; Gcells/s")
    print(f"{'model':44s} {args.against[:12]:>12s} {'working tree':>12s}  speed-up  same bits")
    for r in rows:
        g = list(r["gcells"].values())
        print(f"{r['model']:44s} {g[0]:12.2f} {g[1]:12.2f}  {r['ratio']:7.3f}x  {r['same']}")
    ratios = np.array([r["ratio"] for r in rows])
    print(f"speed-up over the {len(rows)} models: median {np.median(ratios):.3f}x, "
          f"range {ratios.min():.3f}-{ratios.max():.3f}x; samples the same bits in every model: "
          f"{all(r['same'] for r in rows)}")


if __name__ == "__main__":
    main()
