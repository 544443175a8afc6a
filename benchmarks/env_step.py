"""Time the survey env's step and its RoI detector's Otsu search, compiled loop against the
NumPy programme, in the same run (docs/design.md section 5).

    python benchmarks/env_step.py data/quick [--steps 2000] [--calls 2000]

Prints, for each Otsu implementation, the mean time of ``multi_otsu_thresholds`` on the
entropy curves the env's detector met (3 classes, 256 bins) and the mean env step under
uniformly random moves (no declaration) on the train sites, one torch thread; the ratios are
what to compare across machines. Both implementations give the same thresholds (checked here
on every curve, and in tests/test_roi.py). The run's build-roi and train-classifier stages
must be done.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _steps(env, n: int, seed: int) -> float:
    """Mean seconds per env step over ``n`` random moves (after 100 warm-up steps)."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    t0 = 0.0
    for i in range(100 + n):
        if i == 100:
            t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n - 1)))
        if term or trunc:
            env.reset()
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--calls", type=int, default=2000, help="entropy curves to time the Otsu search on")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    import torch

    from pipelines.stages.train_agent import make_env
    from pipelines.config import resolve_config
    from pipelines.generate.dataset import with_dataset_config
    from pipelines.roi import otsu

    torch.set_num_threads(1)
    cfg = with_dataset_config(resolve_config(args.preset), args.run_dir)
    env = make_env(cfg, args.run_dir, "train")
    native = otsu._native_splits
    if native() is None:
        raise SystemExit("error: the compiled Otsu loop could not be built (no C compiler?); nothing to compare")

    curves: list[np.ndarray] = []
    real = otsu.multi_otsu_thresholds

    def recording(values, classes=3, bins=256):
        if len(curves) < args.calls:
            curves.append(np.array(values, dtype=np.float64))
        return real(values, classes, bins)

    import pipelines.roi.detector as detector

    detector.multi_otsu_thresholds = recording
    try:
        _steps(env, args.steps, args.seed)
    finally:
        detector.multi_otsu_thresholds = real
    rows = []
    thresholds = {}
    for name, impl in (("compiled C loop", native), ("NumPy programme", lambda: None)):
        otsu._native_splits = impl
        try:
            t0 = time.perf_counter()
            thresholds[name] = [real(c, 3, 256) for c in curves]
            per_call = (time.perf_counter() - t0) / max(1, len(curves))
            per_step = _steps(env, args.steps, args.seed)
        finally:
            otsu._native_splits = native
        rows.append((name, per_call, per_step))
    same = thresholds["compiled C loop"] == thresholds["NumPy programme"]
    print(f"{len(curves)} entropy curves, {args.steps} env steps (random moves, {len(env.sites)} train sites), "
          f"same thresholds: {same}")
    print(f"{'Otsu search':<18} {'ms / call':>10} {'ms / env step':>14}")
    for name, per_call, per_step in rows:
        print(f"{name:<18} {per_call * 1e3:>10.3f} {per_step * 1e3:>14.2f}")
    (_, c0, s0), (_, c1, s1) = rows
    print(f"ratio (NumPy / C)  {c1 / c0:>10.1f} {s1 / s0:>14.2f}")


if __name__ == "__main__":
    main()
