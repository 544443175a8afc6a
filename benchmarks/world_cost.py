"""What a preset's dataset costs by its grid plans, per antenna frequency (issue #29 item 5).

    python benchmarks/world_cost.py quick [--set section.field=value ...] [--rate 2.8e9]
    python benchmarks/world_cost.py standard --set scenes.water_cells_per_wavelength=0

Every scene the preset samples is planned at every frequency (``scene_grid``: cell, grid,
iterations, simulated window; nothing is simulated) and the means per frequency are printed
with the cell updates (traces x cells x iterations) per scene, the total, and the hours at
``--rate`` cell updates per second (2.8e9: this machine's lanes kernel on 2 idle cores,
docs/results.md section 2). The evaluate stage's sweep datasets are not counted.
"""

from __future__ import annotations

import argparse

import numpy as np


def frequency_rows(specs, gcfg) -> list[str]:
    """Markdown rows, one per frequency: the plans' means and the cost per scene."""
    from pipelines.scenes import scene_grid

    rows = ["| f (MHz) | cell (mm), mean / min | grid nx x ny | iterations | window (ns) | cell updates per scene |",
            "|---|---|---|---|---|---|"]
    for f in gcfg.frequencies:
        plans = [scene_grid(s, gcfg, f) for s in specs]
        dx = np.array([p.dx for p in plans])
        rows.append(f"| {f / 1e6:g} | {dx.mean() * 1e3:.2f} / {dx.min() * 1e3:.2f} | "
                    f"{np.mean([p.shape[0] for p in plans]):.0f} x {np.mean([p.shape[1] for p in plans]):.0f} | "
                    f"{np.mean([p.iterations for p in plans]):,.0f} | {np.mean([p.window for p in plans]) * 1e9:.1f} | "
                    f"{np.mean([p.cost for p in plans]):.3g} |")
    return rows


def total_cost(specs, gcfg) -> float:
    """Cell updates of every scene of ``specs`` at every frequency of ``gcfg``."""
    from pipelines.scenes import scene_grid

    return float(sum(scene_grid(s, gcfg, f).cost for s in specs for f in gcfg.frequencies))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("preset", help="preset name (smoke, quick, standard, paper, ...)")
    ap.add_argument("--set", action="append", default=[], help="section.field=value")
    ap.add_argument("--rate", type=float, default=2.8e9, help="cell updates per second for the hours")
    args = ap.parse_args()

    from pipelines.config import resolve_config
    from pipelines.scenes import sample_scenes

    gcfg = resolve_config(args.preset, sets=args.set).generate
    specs = sample_scenes(gcfg)
    print(f"{args.preset} {' '.join(args.set)}: {len(specs)} scenes, world {gcfg.scenes.materials}, "
          f"window rule {gcfg.window_rule}")
    print("\n".join(frequency_rows(specs, gcfg)))
    total = total_cost(specs, gcfg)
    print(f"total {total:.3g} cell updates, {total / len(specs):.3g} per scene; "
          f"{total / args.rate / 3600:.2f} h at {args.rate:.3g} cell updates/s")


if __name__ == "__main__":
    main()
