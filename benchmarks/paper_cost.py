"""The paper preset's cost per scene and frequency, before and after its scene design (issue #34).

    python benchmarks/paper_cost.py [--scenes 200] [--rate 1.7e9] [--set generate.FIELD=VALUE ...]
                                    [--truth]

"Before" is the paper preset with ``generate.window_rule = "fixed"`` (one 25 ns window and the
soil to the deepest configured pipe at every frequency), "after" the preset as it is (``--set``
changes both, e.g. ``--set generate.frequencies=400e6,900e6,1000e6``). For ``--scenes`` scenes
spread evenly over the sampler's list it plans every grid (``scene_grid``; nothing is simulated)
and prints, per frequency, the means of: the simulated window (ns), the share of B-scans whose
window is the whole stored record, cell (mm), grid (nx x ny, PML included), cells, iterations,
traces simulated and cell updates (traces x cells x iterations); then the cell updates per scene
and the projection for every scene of the preset at ``--rate`` cell updates per second.
``--truth`` also checks, on every sampled B-scan, that the ground-truth box ends before the
window's taper (it rasterises each scene: a few minutes). Nothing is written.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np


def plan_rows(specs, gcfg) -> dict[float, dict[str, np.ndarray]]:
    """Per frequency (Hz), the plan's numbers of every scene in ``specs`` (arrays of len(specs))."""
    from pipelines.scenes import scene_grid

    out = {}
    for f in gcfg.frequencies:
        plans = [scene_grid(s, gcfg, f) for s in specs]
        out[f] = {"window": np.array([p.window for p in plans]),
                  "capped": np.array([p.window >= gcfg.time_window for p in plans], dtype=float),
                  "dx": np.array([p.dx for p in plans]),
                  "nx": np.array([p.shape[0] for p in plans], dtype=float),
                  "ny": np.array([p.shape[1] for p in plans], dtype=float),
                  "cells": np.array([p.n_cells for p in plans], dtype=float),
                  "iterations": np.array([p.iterations for p in plans], dtype=float),
                  "traces": np.array([p.n_traces for p in plans], dtype=float),
                  "cost": np.array([p.cost for p in plans])}
    return out


def table(before: dict, after: dict) -> list[str]:
    """Markdown rows: per frequency, before and after, the means of :func:`plan_rows`."""
    lines = ["| f (MHz) | design | window (ns) | whole record | cell (mm) | grid nx x ny | cells | iterations "
             "| traces simulated | cell updates | after / before |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in before:
        for name, rows in (("before", before[f]), ("after", after[f])):
            m = {k: float(np.mean(v)) for k, v in rows.items()}
            ratio = m["cost"] / float(np.mean(before[f]["cost"]))
            lines.append(f"| {f / 1e6:g} | {name} | {m['window'] * 1e9:.1f} | {100 * m['capped']:.0f} % | "
                         f"{m['dx'] * 1e3:.2f} | {m['nx']:.0f} x {m['ny']:.0f} | {m['cells']:,.0f} | "
                         f"{m['iterations']:,.0f} | {m['traces']:.0f} | {m['cost']:.3g} | {ratio:.2f} |")
    return lines


def totals(before: dict, after: dict, n_scenes: int, rate: float) -> list[str]:
    """Cell updates per scene (all frequencies) before and after, and the whole preset's hours."""
    b = float(np.mean(sum(r["cost"] for r in before.values())))
    a = float(np.mean(sum(r["cost"] for r in after.values())))
    return [f"per scene (all frequencies): before {b:.3g}, after {a:.3g} cell updates: {b / a:.2f}x fewer",
            f"{n_scenes:,} scenes at {rate:.3g} cell updates/s: before {b * n_scenes / rate / 3600:,.0f} h, "
            f"after {a * n_scenes / rate / 3600:,.0f} h"]


def by_medium(specs, before: dict, after: dict) -> list[str]:
    """Cell updates per scene by medium and surface group, before and after."""
    media = np.array([s.medium for s in specs])
    b = sum(r["cost"] for r in before.values())
    a = sum(r["cost"] for r in after.values())
    lines = ["| medium | scenes | before | after | fewer |", "|---|---|---|---|---|"]
    for med in dict.fromkeys(media):
        sel = media == med
        lines.append(f"| {med} | {int(sel.sum())} | {b[sel].mean():.3g} | {a[sel].mean():.3g} | "
                     f"{b[sel].mean() / a[sel].mean():.2f}x |")
    return lines


def truth_check(specs, gcfg) -> list[str]:
    """Whether every sampled B-scan's ground-truth box ends before its window's taper."""
    from pipelines.scenes import ground_truth, scene_grid

    worst, bad = np.inf, 0
    for s in specs:
        for f in gcfg.frequencies:
            plan = scene_grid(s, gcfg, f)
            if plan.window >= gcfg.time_window:
                continue
            t = ground_truth(s, gcfg, f)
            room = plan.window - gcfg.window_taper_periods / f - t.box_time[1]
            worst = min(worst, room * f)
            bad += room < 0
    return [f"ground-truth box inside the exact part of the window: {bad} B-scans fail; "
            f"least room {worst:.2f} periods"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=200, help="scenes spread over the preset's list")
    ap.add_argument("--rate", type=float, default=1.7e9, help="cell updates per second for the projection")
    ap.add_argument("--set", action="append", default=[], help="section.field=value (both designs)")
    ap.add_argument("--truth", action="store_true", help="check the truth boxes against the windows")
    args = ap.parse_args()

    from pipelines.config import resolve_config
    from pipelines.scenes import sample_scenes

    after_cfg = resolve_config("paper", sets=args.set).generate
    before_cfg = replace(after_cfg, window_rule="fixed")
    specs = sample_scenes(after_cfg)
    sample = specs[::max(1, len(specs) // args.scenes)][:args.scenes]
    before, after = plan_rows(sample, before_cfg), plan_rows(sample, after_cfg)
    print(f"paper preset, {len(sample)} of {len(specs):,} scenes; after: window_rule={after_cfg.window_rule}, "
          f"window_periods={after_cfg.window_periods:g}, window_taper_periods={after_cfg.window_taper_periods:g}")
    print("\n".join(table(before, after)))
    print("\n".join(by_medium(sample, before, after)))
    print("\n".join(totals(before, after, len(specs), args.rate)))
    if args.truth:
        print("\n".join(truth_check(sample, after_cfg)))


if __name__ == "__main__":
    main()
