"""What a survey world costs: a B-scan measured, and presets projected from the measured rate.

A scene's B-scan at one frequency costs n_traces x cells x iterations cell updates
(docs/design.md section 4): cells ~ (line + margins) x (depth + pipe + margin) / dx^2 and
iterations ~ window / dt, with dx from the grid rule (:func:`pipelines.probe.scene.cell_size`)
and the window to the pipe's bore top (or far side) at the scene's soil. A preset's cost is
the mean over its scene distribution (:data:`PRESETS`, Monte Carlo over ``draws`` scenes)
times its scene count, per frequency; seconds follow from a measured throughput (cell updates
per second of this machine's native kernel on such B-scans, light cone included:
:func:`measure_bscan`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pipelines.physics.simulate import simulate
from pipelines.probe.scene import (CONCRETE_EPS, GridRule, Pipe, Soil, cell_size, concrete_wall,
                                   layout, probe_model, soil_at, time_window)


#: The rule the probe decided (docs/design.md section 4), and the same without counting water
#: (what a subgrid round the bore would approach: water's fine cells only inside it).
DECIDED_RULE = GridRule(15.0, 10.0)
NO_WATER_RULE = GridRule(15.0, 0.0)


@dataclass(frozen=True)
class WorldPlan:
    """A candidate dataset: ``scenes`` scenes, each a B-scan of ``n_traces`` traces over
    ``line_length`` m at every one of ``frequencies`` (Hz); crown depth and outer diameter
    bands (m); Peplinski water-fraction band; the grid rule; windows to the water bore's far
    side or to the bore's top; ``common_grid``: one grid per scene at its highest frequency's
    cell (else one per frequency, walls averaged)."""

    name: str
    scenes: int
    frequencies: tuple[float, ...]
    n_traces: int = 32
    line_length: float = 2.0
    depth: tuple[float, float] = (0.3, 1.5)
    diameter: tuple[float, float] = (0.05, 0.6)
    mv: tuple[float, float] = (0.02, 0.25)
    rule: GridRule = DECIDED_RULE
    far_side: bool = True
    common_grid: bool = False


def scene_costs(plan: WorldPlan, draws: int = 400, seed: int = 0) -> np.ndarray:
    """Cell updates of ``draws`` random scenes of ``plan``: float64 (draws, n_frequencies)."""
    rng = np.random.default_rng(seed)
    out = np.zeros((draws, len(plan.frequencies)))
    f_top = max(plan.frequencies)
    for k in range(draws):
        sand, clay = rng.uniform(0.2, 0.9), rng.uniform(0.02, 0.5)
        mv = rng.uniform(*plan.mv)
        depth, d = rng.uniform(*plan.depth), rng.uniform(*plan.diameter)
        pipe = Pipe("concrete", d, min(concrete_wall(d), d / 2 * 0.9), CONCRETE_EPS[1], 0.0,
                    "water" if k % 3 == 1 else "air")
        for j, f in enumerate(plan.frequencies):
            soil = soil_at(min(sand, 1 - clay), clay, mv, f)
            dx = cell_size(f_top if plan.common_grid else f, soil, [pipe], plan.rule)
            T = time_window([pipe], soil, depth, f, plan.far_side)
            lay = layout(depth, d, dx, T, line_length=plan.line_length)
            out[k, j] = lay.cost * plan.n_traces
    return out


def project(plan: WorldPlan, rate: float, draws: int = 400, seed: int = 0) -> dict:
    """The projected cost of ``plan`` at ``rate`` cell updates per second: per frequency and
    in total (cell updates, hours)."""
    c = scene_costs(plan, draws, seed)
    per_f = c.mean(axis=0) * plan.scenes
    row = {"plan": plan.name, "scenes": plan.scenes, "frequencies_mhz": "/".join(f"{f / 1e6:g}" for f in plan.frequencies),
           "traces": plan.n_traces, "depth_m": f"{plan.depth[0]:g}-{plan.depth[1]:g}",
           "rule": f"{plan.rule.cells_per_wavelength:g} soil / {plan.rule.water_cells_per_wavelength:g} water",
           "grid": "common" if plan.common_grid else "per frequency",
           "window": "far side" if plan.far_side else "bore top"}
    for f, v in zip(plan.frequencies, per_f):
        row[f"{f / 1e6:g} MHz cell updates"] = float(f"{v:.3g}")
    row["total cell updates"] = float(f"{per_f.sum():.3g}")
    row["hours at measured rate"] = round(per_f.sum() / rate / 3600, 2)
    return row


def measure_bscan(frequency: float, soil: Soil, pipe: Pipe, depth: float, rule: GridRule,
                  n_traces: int = 32, line_length: float = 2.0) -> tuple[float, float]:
    """Simulate one B-scan; returns (cell updates, seconds)."""
    dx = cell_size(frequency, soil, [pipe], rule)
    T = time_window([pipe], soil, depth, frequency, True)
    lay = layout(depth, pipe.outer_diameter, dx, T, line_length=line_length)
    model = probe_model(pipe, soil, frequency, lay, rule.representation,
                        trace_step=line_length / max(n_traces - 1, 1))
    start = time.perf_counter()
    simulate(model, n_traces, check_resolution=False)
    return lay.cost * n_traces, time.perf_counter() - start


_QUICK = dict(n_traces=16, line_length=1.2, depth=(0.3, 0.8), diameter=(0.05, 0.45))

#: Candidate worlds whose cost the probe projects (docs/design.md section 4 has the decision).
PRESETS: tuple[WorldPlan, ...] = (
    WorldPlan("utilities, 300 scenes", 300, (250e6, 500e6, 1000e6)),
    WorldPlan("utilities, 300 scenes, one common grid", 300, (250e6, 500e6, 1000e6), common_grid=True),
    WorldPlan("utilities, 300 scenes, 1.6 GHz top", 300, (250e6, 500e6, 1600e6)),
    WorldPlan("utilities, 300 scenes, water not counted (subgrid)", 300, (250e6, 500e6, 1000e6),
              rule=NO_WATER_RULE),
    WorldPlan("utilities, 300 scenes, today's rule (10, no water)", 300, (250e6, 500e6, 1000e6),
              rule=GridRule(10.0, 0.0)),
    WorldPlan("quick candidate: 300 scenes, crowns 0.3-0.8 m, 16 traces", 300, (250e6, 500e6, 1000e6),
              **_QUICK),
    WorldPlan("quick candidate, water not counted (subgrid)", 300, (250e6, 500e6, 1000e6),
              rule=NO_WATER_RULE, **_QUICK),
    WorldPlan("standard candidate: 3,000 scenes", 3000, (250e6, 500e6, 1000e6)),
    WorldPlan("standard candidate, water not counted (subgrid)", 3000, (250e6, 500e6, 1000e6),
              rule=NO_WATER_RULE),
    WorldPlan("quick decision: 150 scenes, 12 soil / 6 water", 150, (250e6, 500e6, 1000e6),
              rule=GridRule(12.0, 6.0), **_QUICK),
    WorldPlan("quick, 150 scenes, the decided rule", 150, (250e6, 500e6, 1000e6), **_QUICK),
    WorldPlan("standard decision: 600 scenes", 600, (250e6, 500e6, 1000e6)),
    WorldPlan("standard, 600 scenes, water not counted (subgrid)", 600, (250e6, 500e6, 1000e6),
              rule=NO_WATER_RULE),
)


def preset_rows(rate: float, plans: tuple[WorldPlan, ...] = PRESETS, draws: int = 400) -> list[dict]:
    """:func:`project` of each plan at ``rate`` cell updates per second."""
    return [project(p, rate, draws) for p in plans]


def nyquist_samples(window: float, top_frequency: float) -> int:
    """Samples of a trace of ``window`` s at 2 x 2.8 x ``top_frequency`` (Nyquist at the
    Ricker's highest significant frequency, 2.8 f)."""
    return int(math.ceil(window * 2.0 * 2.8 * top_frequency))
