"""Simulating probe scenes: several pipes in one soil on one grid, with their background.

All pipes of one call share the grid (the cell counts every pipe's wall, and water where a
pipe holds it and the rule counts it) and the window, so that their echoes are comparable
sample for sample and the engine batches them with the background as one run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pipelines.physics.simulate import simulate_many
from pipelines.probe.scene import (GridRule, Layout, Pipe, Soil, cell_size, layout, probe_model,
                                   time_window)


@dataclass
class ProbeRun:
    """Apex traces of one soil at one frequency.

    background: (n,) Ez at the receiver without a pipe (V/m); echoes: (n_pipes, n) each pipe's
    trace minus the background; dt (s); lay: the grid; seconds: wall time of the run;
    cost: cell updates of the run (traces x cells x iterations)."""

    pipes: list[Pipe]
    soil: Soil
    depth: float
    frequency: float
    background: np.ndarray
    echoes: np.ndarray
    dt: float
    lay: Layout
    seconds: float

    @property
    def cost(self) -> float:
        return self.lay.cost * (len(self.pipes) + 1)


def run_apex(pipes: list[Pipe], soil: Soil, depth: float, frequency: float,
             rule: GridRule = GridRule(), far_side: bool = True, window: float | None = None,
             n_sub: int = 8) -> ProbeRun:
    """Simulate the apex trace of each of ``pipes`` (crown ``depth`` m below the ground) and
    of the background, on one grid chosen by ``rule``; ``window`` (s) overrides the window
    (by default to every pipe's far side, or bore top when ``far_side`` is False)."""
    dx = cell_size(frequency, soil, pipes, rule)
    T = window if window is not None else time_window(pipes, soil, depth, frequency, far_side)
    lay = layout(depth, max(p.outer_diameter for p in pipes), dx, T, rule.refine)
    models = [probe_model(None, soil, frequency, lay, rule.representation, n_sub)]
    models += [probe_model(p, soil, frequency, lay, rule.representation, n_sub) for p in pipes]
    start = time.perf_counter()
    results = simulate_many(models, 1, check_resolution=False)
    seconds = time.perf_counter() - start
    bg = results[0].traces[0].astype(np.float64)
    echoes = np.stack([r.traces[0].astype(np.float64) - bg for r in results[1:]])
    return ProbeRun(list(pipes), soil, depth, frequency, bg, echoes, results[0].dt, lay, seconds)
