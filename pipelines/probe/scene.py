"""Canonical pipe-probe scenes: one pipe under a flat ground, simulated at its apex.

What the probe measures is the pipe's own echo: the apex trace of a scene minus the apex
trace of the same grid without the pipe (everything else, the PML's small reflections
included, cancels exactly). So a probe scene is small: the pipe, ``SIDE_MARGIN`` of soil
each side, ``BOTTOM_MARGIN`` below the invert, a thin air layer, a 10-cell PML round it.

Materials (docs/design.md section 4, "Pipes as they are built"; sources in docs/experiments.md);
the pipes are the utilities world's (:class:`pipelines.scenes.utility_pipes.Pipe`, painted by
its :func:`~pipelines.scenes.utility_pipes.pipe_paints`), with the ranges the probe ran:

* steel / ductile iron (material "metal"): a perfect conductor (a solid disc: its inside is shielded);
* PVC / PE: eps_r 2.8-3.3, lossless, wall 3-6 % of the outer diameter (SDR 17-35);
* reinforced concrete: eps_r 6-10, 0.01-0.05 S/m, wall = bore / 12 + 25 mm (ASTM C76 walls
  A/B), i.e. ``(D + 0.3 m) / 14`` for outer diameter D;
* fills: air, water (eps_r 80, 0.05 S/m) or partly water (a free surface at ``fill_level``
  of the bore's height);
* the soil at one antenna frequency: a Peplinski soil's complex permittivity at the centre
  frequency, as eps_r' and an effective conductivity ``sigma + omega eps0 eps''_Debye``
  (:func:`soil_at`): non-dispersive, so that the grid's smoothing and the sub-cell walls
  (:mod:`pipelines.physics.subcell`) apply to it, while its loss still grows with frequency
  from one antenna to the next.

Geometry is continuous and the same at every frequency; each frequency's grid represents it
``averaged`` (cut cells area-averaged, :func:`pipelines.physics.subcell.averaged_map`) or
``staircase`` (gprMax's cell-centre rule with a one-cell floor on the wall, as the paper
world's scenes do). Lengths in metres, times in seconds, frequencies in Hz, sigma in S/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from pipelines.physics.constants import C0, EPS0
from pipelines.physics.grid import cfl_time_step, iteration_count
from pipelines.physics.model import (Box, Cylinder, Material, Model, ModelError, Receiver,
                                     Source, Waveform)
from pipelines.physics.peplinski import peplinski_at, TAU_WATER
from pipelines.physics.subcell import averaged_map
from pipelines.scenes.grid import rule_cell
from pipelines.scenes.utility_pipes import WATER, Pipe, concrete_wall, pipe_paints
from pipelines.vocabulary import MATERIALS as PIPE_MATERIALS, UTILITY_FILLS as FILLS

__all__ = ["FILLS", "PIPE_MATERIALS", "WATER", "GridRule", "Layout", "Pipe", "Soil", "cell_size", "concrete_wall",
           "layout", "pipe_paints", "probe_model", "soil_at", "staircase_pipe", "time_window", "two_way_times",
           "wall_delay"]
Representation = Literal["averaged", "staircase"]
PVC_EPS = (2.8, 3.3)
PVC_WALL_FRACTION = (0.03, 0.06)
CONCRETE_EPS = (6.0, 10.0)
CONCRETE_SIGMA = (0.01, 0.05)  # S/m
PML_CELLS = 10
SIDE_MARGIN = 0.15  # m of soil each side of the pipe
BOTTOM_MARGIN = 0.10  # m of soil below the invert
AIR_GAP = 0.03  # m of air above the ground (at least MIN_AIR_CELLS)
ANTENNA_CELLS = 2  # antennas this many cells above the ground
MIN_AIR_CELLS = 5
TX_RX_OFFSET = 0.04  # m, rounded to whole cells (>= 1)
#: Time after the last geometric echo kept in the window, in Ricker periods (its delay to
#: peak is sqrt(2) periods and its tail about as much again).
WINDOW_TAIL_PERIODS = 4.0


@dataclass(frozen=True)
class Soil:
    """A non-dispersive soil at one frequency: relative permittivity and conductivity (S/m)."""

    eps_r: float
    sigma: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.eps_r) and self.eps_r >= 1.0):
            raise ModelError(f"soil eps_r must be at least 1 (got {self.eps_r})")
        if not (math.isfinite(self.sigma) and self.sigma >= 0.0):
            raise ModelError(f"soil sigma must be non-negative S/m (got {self.sigma})")


def soil_at(sand: float, clay: float, mv: float, frequency: float,
            bulk_density: float = 2.0, sand_density: float = 2.66) -> Soil:
    """The Peplinski soil (gprMax 4's Debye form) seen at ``frequency`` Hz: eps_r = Re(eps*),
    sigma = sigma_static + omega eps0 Im(Debye part) (S/m)."""
    eps_inf, delta, sigma = peplinski_at(sand, clay, bulk_density, sand_density, mv)
    wt = 2.0 * math.pi * frequency * TAU_WATER
    eps_r = eps_inf + delta / (1.0 + wt * wt)
    loss = delta * wt / (1.0 + wt * wt)
    return Soil(float(eps_r), float(sigma + 2.0 * math.pi * frequency * EPS0 * loss))


@dataclass(frozen=True)
class GridRule:
    """How a probe scene's cell is chosen.

    cells_per_wavelength: cells per shortest significant wavelength (c / (2.8 f sqrt(eps)))
    in the soil and the wall. water_cells_per_wavelength: the same in water where the pipe
    holds water (0: water not counted). refine: the cell is divided by this (convergence
    runs). representation: averaged or staircase walls (module docstring)."""

    cells_per_wavelength: float = 10.0
    water_cells_per_wavelength: float = 0.0
    refine: int = 1
    representation: Representation = "averaged"

    def __post_init__(self) -> None:
        if not self.cells_per_wavelength > 0:
            raise ModelError(f"cells_per_wavelength must be positive (got {self.cells_per_wavelength})")
        if self.water_cells_per_wavelength < 0:
            raise ModelError("water_cells_per_wavelength must be >= 0 (0: water not counted)")
        if self.refine < 1:
            raise ModelError(f"refine must be a whole number >= 1 (got {self.refine})")
        if self.representation not in ("averaged", "staircase"):
            raise ModelError(f"representation must be averaged or staircase (got '{self.representation}')")


def cell_size(frequency: float, soil: Soil, pipes: list[Pipe], rule: GridRule) -> float:
    """The probe cell (m) for ``pipes`` (one grid for all of them) in ``soil`` at ``frequency``."""
    if not (frequency > 0 and math.isfinite(frequency)):
        raise ModelError(f"frequency must be a positive number of Hz (got {frequency})")
    eps = max([soil.eps_r] + [p.eps_wall for p in pipes if p.material != "metal"])
    water = any(p.water_level > 0 and p.material != "metal" for p in pipes)
    return rule_cell(frequency, eps, rule.cells_per_wavelength, rule.water_cells_per_wavelength, water) / rule.refine


def two_way_times(pipe: Pipe, soil: Soil, depth: float) -> dict[str, float]:
    """Two-way vertical travel times (s) at the apex from the ground to the pipe's crown
    (``crown``), to the bore's top (``bore_top``) and to the bore's far side (``far_side``)."""
    crown = 2.0 * depth * math.sqrt(soil.eps_r) / C0
    if pipe.material == "metal":
        return {"crown": crown, "bore_top": crown, "far_side": crown}
    wall = 2.0 * pipe.wall * math.sqrt(pipe.eps_wall) / C0
    level = pipe.water_level
    bore = 2.0 * pipe.bore * ((1 - level) + level * math.sqrt(WATER.eps_r)) / C0
    return {"crown": crown, "bore_top": crown + wall, "far_side": crown + wall + bore}


def wall_delay(wall: float, eps_wall: float) -> float:
    """Two-way time (s) through a wall of thickness ``wall`` (m): 2 w sqrt(eps_r) / c."""
    return 2.0 * wall * math.sqrt(eps_wall) / C0


def time_window(pipes: list[Pipe], soil: Soil, depth: float, frequency: float,
                far_side: bool = True) -> float:
    """A window (s) that holds the direct wave and every pipe's echo to its bore's far side
    (or to the bore's top when ``far_side`` is False), plus ``WINDOW_TAIL_PERIODS``."""
    key = "far_side" if far_side else "bore_top"
    last = max(two_way_times(p, soil, depth)[key] for p in pipes)
    return last + WINDOW_TAIL_PERIODS / frequency


@dataclass(frozen=True)
class Layout:
    """Grid of a probe scene: cell dx (m), shape (nx, ny) cells, ground row, pipe axis (m),
    source and receiver x (m), antenna height (m), window (s), iterations."""

    dx: float
    shape: tuple[int, int]
    ground_cells: int
    centre: tuple[float, float]
    tx: float
    rx: float
    antenna_y: float
    time_window: float
    iterations: int

    @property
    def cells(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def cost(self) -> float:
        """Cell updates of one trace (cells x iterations)."""
        return float(self.cells) * self.iterations


def layout(depth: float, outer_diameter: float, dx: float, window: float, refine: int = 1,
           line_length: float = 0.0) -> Layout:
    """The probe grid for a pipe of ``outer_diameter`` whose crown lies ``depth`` below ground.

    ``dx`` is the cell; ``refine`` says it is the rule's cell divided by that, and then the
    antennas' height and separation stay those of the rule's grid (the same physical survey
    on the finer grid). ``line_length`` > 0 widens the grid for a B-scan line of that length
    centred over the pipe (the source and receiver given are then the line's first trace)."""
    if not (math.isfinite(depth) and depth > 0):
        raise ModelError(f"depth must be a positive length in m (got {depth})")
    n_side = math.ceil((max(outer_diameter, line_length) / 2 + SIDE_MARGIN) / dx)
    nx = 2 * (PML_CELLS + n_side)
    n_soil = math.ceil((depth + outer_diameter + BOTTOM_MARGIN) / dx)
    n_air = max(MIN_AIR_CELLS, math.ceil(AIR_GAP / dx))
    ground = PML_CELLS + n_soil
    ny = ground + n_air + PML_CELLS
    xc = (nx // 2) * dx
    yc = ground * dx - depth - outer_diameter / 2
    off = max(1, round(TX_RX_OFFSET / (dx * refine))) * refine
    tx = (nx // 2 - (off // refine) // 2 * refine) * dx - line_length / 2
    dt = cfl_time_step(dx, dx)
    return Layout(dx, (nx, ny), ground, (xc, yc), tx, tx + off * dx, (ground + ANTENNA_CELLS * refine) * dx,
                  window, iteration_count(window, dt))


def probe_model(pipe: Pipe | None, soil: Soil, frequency: float, lay: Layout,
                representation: Representation = "averaged", n_sub: int = 8,
                trace_step: float = 0.0) -> Model:
    """The FDTD model of one probe scene on grid ``lay``; ``pipe`` None gives the background.
    ``trace_step`` (m): source and receiver move this far per trace of a B-scan."""
    d = lay.dx
    nx, ny = lay.shape
    model = Model(domain=(nx * d, ny * d), cell=(d, d), time_window=lay.time_window,
                  title=f"probe: {pipe.material + '/' + pipe.fill if pipe else 'background'}, "
                        f"soil eps {soil.eps_r:.2f}, {frequency / 1e6:g} MHz",
                  pml_cells=PML_CELLS)
    soil_m = Material("soil", soil.eps_r, soil.sigma)
    model.materials["soil"] = soil_m
    model.geometry.append(Box(0.0, 0.0, nx * d, lay.ground_cells * d, "soil"))
    if pipe is not None:
        paints = pipe_paints(pipe, lay.centre, d)
        if representation == "averaged":
            r = pipe.outer_diameter / 2 + 2 * d
            i0, j0 = max(0, math.floor((lay.centre[0] - r) / d)), max(0, math.floor((lay.centre[1] - r) / d))
            i1, j1 = min(nx, math.ceil((lay.centre[0] + r) / d)), min(ny, math.ceil((lay.centre[1] + r) / d))
            mmap, mats = averaged_map(paints, soil_m, (i0, j0, i1 - i0, j1 - j0), d, d, n_sub)
            model.materials.update(mats)
            model.geometry.append(mmap)
        else:
            model.materials.update({m.name: m for m in (p.material for p in paints)
                                    if m.name not in ("pec", "free_space")})
            model.geometry.extend(staircase_pipe(pipe, lay.centre, d))
    model.waveforms["ricker"] = Waveform("ricker", 1.0, float(frequency), "ricker")
    model.sources.append(Source(lay.tx, lay.antenna_y, "ricker"))
    model.receivers.append(Receiver(lay.rx, lay.antenna_y))
    model.src_step = model.rx_step = (trace_step, 0.0)
    return model


def staircase_pipe(pipe: Pipe, centre: tuple[float, float], dx: float) -> list:
    """The pipe as gprMax cylinders (cell-centre rule), the wall at least one cell thick and
    the bore at least one cell wide (else solid), as the paper world's scenes build it."""
    cx, cy = centre
    r = pipe.outer_diameter / 2
    wall = pipe.wall_material()
    out: list = [Cylinder(cx, cy, r, wall.name)]
    if pipe.material == "metal":
        return out
    if pipe.cage_bars:
        raise ModelError("the staircase representation holds no rebar cage")
    rb = r - max(pipe.wall, dx)
    if rb < dx:
        return out
    out.append(Cylinder(cx, cy, rb, "free_space"))
    if 0 < pipe.water_level < 1:
        raise ModelError("the staircase representation holds air and water fills only, not partial")
    if pipe.water_level >= 1.0:
        out.append(Cylinder(cx, cy, rb, "water"))
    return out
