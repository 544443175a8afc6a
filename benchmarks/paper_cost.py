"""The paper preset's cost per scene and frequency, before and after its scene design (issue #34).

    python benchmarks/paper_cost.py [--scenes 200] [--rate 1.7e9] [--set generate.FIELD=VALUE ...]
                                    [--truth]
    python benchmarks/paper_cost.py --compare FIXED/scenes PIPE/scenes

"Before" is the paper preset with ``generate.window_rule = "fixed"`` (one 25 ns window and the
soil to the deepest configured pipe at every frequency), "after" the preset as it is (``--set``
changes both, e.g. ``--set generate.frequencies=400e6,900e6,1000e6``). For ``--scenes`` scenes
spread evenly over the sampler's list it plans every grid (``scene_grid``; nothing is simulated)
and prints, per frequency, the means of: the simulated window (ns), the share of B-scans whose
window is the whole stored record, cell (mm), grid (nx x ny, PML included), cells, iterations,
traces simulated and cell updates (traces x cells x iterations); then the cell updates per scene
and the projection for every scene of the preset at ``--rate`` cell updates per second, and what
a background-trace cut in laterally uniform scenes would add (:func:`uniform_trace_cut`).
``--truth`` also checks, on every sampled B-scan, that the ground-truth box ends before the
window's taper (it rasterises each scene: a minute). ``--compare FIXED PIPE`` compares two
generated scenes directories of the same scenes instead (:func:`compare`). Nothing is written.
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


def uniform_trace_cut(specs, gcfg) -> list[str]:
    """What replacing, in laterally uniform scenes (smooth surface, no fractal soil), the traces
    the pipe's echo cannot reach within the window by one background trace, on a domain only as
    wide as the traces it reaches plus the margins, would save (decided against: not built).
    Reached: the echo's onset (one period before the Ricker's peak) plus straight rays from both
    antennas to the pipe's surface at the medium's fastest velocity comes before the window's end."""
    from pipelines.physics.constants import C0
    from pipelines.scenes import scene_grid
    from pipelines.scenes.build import trace_positions
    from pipelines.scenes.grid import ANTENNA_CELLS, PML_CELLS
    from pipelines.scenes.media import medium_parts, static_permittivity

    uniform = [s for s in specs if s.surface == "smooth" and s.medium != "heterogeneous"]
    total = saved = reached = 0.0
    for s in specs:
        for f in gcfg.frequencies:
            plan = scene_grid(s, gcfg, f)
            total += plan.cost
            if s not in uniform:
                continue
            parts = medium_parts(s, gcfg)
            v = C0 / np.sqrt(min(static_permittivity(parts.materials[n]) for n in parts.soil))
            h, r = s.depth + ANTENNA_CELLS * plan.dx, s.diameter / 2.0
            x = trace_positions(s, gcfg) - s.x_offset
            legs = sum(np.sqrt((x + k * plan.tx_rx_offset / 2) ** 2 + (h + r) ** 2) - r for k in (-1, 1))
            hit = np.flatnonzero((np.sqrt(2.0) - 1.0) / f + legs / v < plan.window)
            k0, k1 = (hit[0], hit[-1]) if hit.size else (0, 0)
            nx = 2 * PML_CELLS + int(np.ceil(((x[k1] - x[k0]) + 2 * gcfg.margin) / plan.dx))
            saved += plan.cost - (k1 - k0 + 2) * nx * plan.shape[1] * plan.iterations
            reached += hit.size / len(x)
    share = reached / max(1, len(uniform) * len(gcfg.frequencies))
    return [f"uniform-scene trace cut (not built): {len(uniform)} of {len(specs)} scenes laterally uniform; "
            f"the echo reaches {100 * share:.0f} % of their traces within the window; it would save "
            f"{100 * saved / total:.1f} % of the cell updates"]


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


def compare(before_dir: str, after_dir: str, taper_periods: float) -> list[str]:
    """Two generated scenes directories of the same scenes, "fixed" and "pipe" (its taper
    ``taper_periods`` periods): per B-scan the
    largest stored difference before the taper (in units of the float16 step at the B-scan's
    peak, 2^-11 peak), the share of the background-removed energy (mean trace subtracted) the
    "fixed" record holds after the simulated window (what "pipe" gives up), and the truth."""
    from pathlib import Path

    from pipelines.generate.shards import load_shard

    rows, truth_same = [], True
    for path in sorted(Path(after_dir).glob("shard-*.npz")):
        a, b = load_shard(Path(before_dir) / path.name), load_shard(path)
        dts, f = float(b["dt"]), b["frequencies"]
        for i in range(b["traces"].shape[0]):
            for k in range(len(f)):
                old, new = (x["traces"][i, k].astype(np.float64) for x in (a, b))
                end = float(b["window_native"][i, k])
                taper = taper_periods / float(f[k]) if end < float(b["time_window"]) else 0.0
                exact = int((end - taper) / dts)
                after = min(int(np.ceil(end / dts)) + 1, old.shape[1])
                step = 2.0 ** -11 * np.abs(old).max()
                bg = old - old.mean(axis=0)
                rows.append((str(b["fill"][i]), np.abs(old[:, :exact] - new[:, :exact]).max() / step,
                             (bg[:, after:] ** 2).sum() / max((bg ** 2).sum(), 1e-300), end < float(b["time_window"])))
        truth_same &= all(np.allclose(a[key], b[key], rtol=1e-9, atol=1e-15) for key in a
                          if key.startswith("truth_") and a[key].dtype.kind in "fiub")
    out = [f"{len(rows)} B-scans, {sum(r[3] for r in rows)} simulated shorter than the record; truth equal: {truth_same}",
           f"largest difference before the taper: {max(r[1] for r in rows):.3f} float16 steps at the peak"]
    for fill in sorted({r[0] for r in rows}):
        lost = [r[2] for r in rows if r[0] == fill and r[3]]
        if lost:
            out.append(f"fill {fill}: background-removed energy after the window, median {np.median(lost):.2e}, "
                       f"max {max(lost):.2e} ({len(lost)} B-scans)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=200, help="scenes spread over the preset's list")
    ap.add_argument("--rate", type=float, default=1.7e9, help="cell updates per second for the projection")
    ap.add_argument("--set", action="append", default=[], help="section.field=value (both designs)")
    ap.add_argument("--truth", action="store_true", help="check the truth boxes against the windows")
    ap.add_argument("--compare", nargs=2, metavar=("FIXED_SCENES", "PIPE_SCENES"),
                    help="compare two generated scenes directories of the same scenes instead")
    args = ap.parse_args()

    from pipelines.config import resolve_config
    from pipelines.scenes import sample_scenes

    if args.compare:
        print("\n".join(compare(*args.compare, resolve_config("paper", sets=args.set).generate.window_taper_periods)))
        return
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
    print("\n".join(uniform_trace_cut(sample, after_cfg)))
    if args.truth:
        print("\n".join(truth_check(sample, after_cfg)))


if __name__ == "__main__":
    main()
