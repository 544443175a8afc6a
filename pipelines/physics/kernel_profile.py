"""Where the native kernel's time goes, per kind of node update (issue #34; docs/roofline.md).

Differential timing through the public engine (:func:`pipelines.physics.simulate.simulate`,
backend "native", ``light_cone=False``, so every node is updated at every step): the same
model without PML and without Debye poles (every node a plain update), with the 10-cell PML,
and with 1, 2 and 3 Debye poles in the half-space. Each variant runs at two iteration counts and
the per-step time is the slope, which cancels the run's fixed costs (allocating and first
touching the fields, stacking the coefficients); each count is the best of the repeats, the
variants interleaved within a repeat so that load from other jobs on a shared machine hits
them alike. The PML's and the poles' own cost is the difference of two variants' per-step
times. Timings are the engine's own (``SimulationResult.seconds``, not the model compile).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

from .examples import cylinder_bscan_2d
from .grid import cfl_time_step
from .model import Box, Cylinder, DebyePole, Material, Model
from .roofline import (MachineRoofline, RooflineBound, UpdateCost, node_cost, pml_mix, pml_nodes,
                       resident_level, roofline_bound, working_set)

SIZES = ((120, 105), (400, 300), (1000, 600))
PML_CELLS = 10
VARIANTS: Mapping[str, tuple[int, int]] = {  # name -> (poles, pml_cells)
    "base": (0, 0), "pml": (0, PML_CELLS), "debye1": (1, 0), "debye2": (2, 0), "debye3": (3, 0)}
_TAUS = (1e-9, 1e-10, 1e-11)  # s, the poles' relaxation times


def profile_model(nx: int, ny: int, poles: int = 0, pml_cells: int = 0, iterations: int = 637) -> Model:
    """gprMax's cylinder_Bscan_2D (:func:`cylinder_bscan_2d`, 2 mm cells) laid out on nx x ny
    cells: the half-space top 40 mm below the domain's top, the PEC cylinder 90 mm under it,
    source and receiver on the surface; at 120 x 105 it is that model. ``poles`` Debye poles
    (delta eps 1 each) keep the half-space's static eps_r at 6; ``iterations`` time steps."""
    base = cylinder_bscan_2d()
    dx, dy = base.cell
    lx, ly = round(nx * dx, 9), round(ny * dy, 9)
    top = round(ly - 0.040, 9)
    eps_inf = 6.0 - poles
    soil = Material("half_space", eps_inf, 0.0, tuple(DebyePole(1.0, t) for t in _TAUS[:poles]))
    src, rx = base.sources[0], base.receivers[0]
    title = f"roofline profile: {nx} x {ny} cells, {poles} Debye poles, {pml_cells}-cell PML"
    geometry = [Box(0.0, 0.0, lx, top, "half_space"),
                Cylinder(round(lx / 2, 9), round(top - 0.090, 9), 0.010, "pec")]
    return replace(base, title=title, domain=(lx, ly), materials={"half_space": soil},
                   sources=[replace(src, y=top)], receivers=[replace(rx, y=top)], geometry=geometry,
                   pml_cells=pml_cells, time_window=(iterations - 1.5) * cfl_time_step(dx, dy))


def _engine_seconds(model: Model, traces: int) -> float:
    from .simulate import simulate

    return simulate(model, n_traces=traces, backend="native", light_cone=False,
                    check_resolution=False).seconds


def step_seconds(nx: int, ny: int, variants: Mapping[str, tuple[int, int]] = VARIANTS,
                 iterations: tuple[int, int] = (20, 100), traces: int = 4,
                 repeats: int = 3) -> dict[str, float]:
    """Seconds per time step (all ``traces`` together) of each variant (name -> (poles,
    pml_cells)): the slope between the best engine times at the two iteration counts."""
    lo, hi = iterations
    models = {(name, n): profile_model(nx, ny, p, t, n) for name, (p, t) in variants.items() for n in (lo, hi)}
    _engine_seconds(models[next(iter(models))], traces)  # warm-up: the kernel built, threads started
    best = {key: math.inf for key in models}
    for _ in range(repeats):
        for key, model in models.items():
            best[key] = min(best[key], _engine_seconds(model, traces))
    return {name: (best[(name, hi)] - best[(name, lo)]) / (hi - lo) for name in variants}


@dataclass(frozen=True)
class KindProfile:
    """One kind of update on one grid: its measured rate against its roofline.

    updates_per_step: node updates of this kind per time step, all traces together;
    seconds_per_step: the time they took (a difference of two variants for an incremental
    kind); gcells: updates_per_step / seconds_per_step / 1e9 (all threads, Gcells/s);
    ns_per_update: threads / gcells, the nanoseconds one core spends per node update;
    fraction: gcells / bound.gcells (NaN when the difference was lost in noise)."""

    kind: str
    nx: int
    ny: int
    threads: int
    updates_per_step: float
    seconds_per_step: float
    gcells: float
    ns_per_update: float
    cost: UpdateCost
    bound: RooflineBound
    fraction: float

    def rebound(self, machine: MachineRoofline) -> "KindProfile":
        """The same measurement against ``machine``'s ceilings (the same caches; e.g. the best of
        more measurement rounds)."""
        bound = roofline_bound(self.cost, machine, self.bound.level, self.threads)
        return replace(self, bound=bound, fraction=self.gcells / bound.gcells)


def _kind(kind: str, nx: int, ny: int, updates: float, seconds: float, cost: UpdateCost,
          variant: tuple[int, int], machine: MachineRoofline, threads: int) -> KindProfile:
    level = resident_level(working_set(nx, ny, *variant), machine.caches, threads)
    bound = roofline_bound(cost, machine, level, threads)
    g = updates / seconds / 1e9 if seconds > 0 else math.nan
    return KindProfile(kind, nx, ny, threads, updates, seconds, g, threads / g, cost, bound, g / bound.gcells)


def kinds_of_grid(nx: int, ny: int, per_step: Mapping[str, float], traces: int,
                  machine: MachineRoofline, threads: int) -> list[KindProfile]:
    """The per-kind table of one grid from :func:`step_seconds`' output (kinds whose variants
    are missing are left out): plain node (base), PML node (pml - base, per slab node),
    Debye node with one pole (debye1) and its pole alone (debye1 - base), an extra pole
    (debye3 - debye2)."""
    cells = traces * nx * ny
    x, y = pml_nodes(nx, ny, PML_CELLS)
    s = per_step
    rows = [("plain node", "base", None, cells, node_cost(0), VARIANTS["base"]),
            ("PML node (E + H)", "pml", "base", traces * (x + y), pml_mix(nx, ny, PML_CELLS), VARIANTS["pml"]),
            ("Debye node, 1 pole", "debye1", None, cells, node_cost(1), VARIANTS["debye1"]),
            ("first pole alone", "debye1", "base", cells, node_cost(1).combine(node_cost(0), -1), VARIANTS["debye1"]),
            ("extra pole (3rd)", "debye3", "debye2", cells, node_cost(3).combine(node_cost(2), -1), VARIANTS["debye3"])]
    out = []
    for kind, a, b, updates, cost, variant in rows:
        if a in s and (b is None or b in s):
            seconds = s[a] - (s[b] if b else 0.0)
            out.append(_kind(kind, nx, ny, updates, seconds, replace(cost, kind=kind), variant, machine, threads))
    return out


def profile_kernel(machine: MachineRoofline, sizes: Sequence[tuple[int, int]] = SIZES,
                   threads: int | None = None, updates: float = 1.2e8, repeats: int = 3,
                   variants: Mapping[str, tuple[int, int]] = VARIANTS) -> list[KindProfile]:
    """:func:`kinds_of_grid` for each grid size, the kernel on ``threads`` OpenMP threads (None:
    its default, :func:`pipelines.physics.resources.native_threads`) with two traces per
    thread; the longer run of each variant does about ``updates`` node updates."""
    from .resources import native_threads
    from .solver_native import set_native_threads

    used = threads or native_threads()
    traces = 2 * used
    set_native_threads(threads or 0)
    try:
        out = []
        for nx, ny in sizes:
            hi = max(10, round(updates / (traces * nx * ny)))
            per_step = step_seconds(nx, ny, variants, (max(3, hi // 5), hi), traces, repeats)
            out += kinds_of_grid(nx, ny, per_step, traces, machine, used)
        return out
    finally:
        set_native_threads(0)
