"""The grid plan of a scene at one antenna frequency: cell size, domain, time steps, cost.

Rules (lengths in metres, times in seconds, frequencies in Hz):

* Cell: dx = dy = lambda_min / cfg.cells_per_wavelength with
  lambda_min = c / (2.8 f sqrt(eps_max)), rounded **down** to two significant digits
  (2.65 mm -> 2.6 mm). 2.8 f is just above the Ricker's highest significant frequency
  (2.75 f, -40 dB), and eps_max is the largest *static* relative permittivity
  (eps_inf + Debye steps; the engine's own resolution check uses the same) of the
  medium's materials (the soil, the pavement layers or every fractal-soil material) and of
  every pipe material the config names (PVC 4.0, concrete 4.94), whichever this scene's
  pipe is, so that the cell never depends on the label. Surface water, water fills and
  grass blades are left out on purpose: they are thin or small sub-wavelength features
  (the engine's resolution check will warn about them; simulate with
  ``check_resolution=False``).
* The utilities world's cell (:func:`utilities_cell_size`, the probe's decided rule):
  ``cfg.scenes.cells_per_wavelength`` (15) per shortest wavelength in the slowest of the
  medium's materials and the configured walls' top eps_r, and water at
  ``cfg.scenes.water_cells_per_wavelength`` (10) per its own when the scene's bore holds water;
  tolerance :data:`RULE_TOLERANCE` of the echo's peak (water-filled bores: :data:`WATER_BORE_CHANGE`).
* Domain (PML cells inside it, gprMax's convention; 10 cells per side):
  width = the scene's line_length + 2 margin + 2 PML (whole cells, an even count so that the line
  centre ``x_centre`` is a grid node); height = PML + soil + air gap + PML, where the air
  gap is ``cfg.air_gap`` (at least five cells) and the soil depth (``soil_depth``, the
  same at every frequency of a scene) is enough for the deepest configured pipe,
  ``cfg.depth[1] + cfg.diameter[1] + cfg.margin`` below the mean surface (the world's ranges,
  :func:`pipelines.scenes.world.ranges_config`), but no deeper
  than the time window can see: a reflector deeper than v_fast T / 2 (v_fast: the fastest
  medium layer at 2.8 x the highest configured frequency, +5 %) cannot return within T,
  so that soil is left out exactly (the bottom PML absorbs it), unless this scene's pipe
  lies deeper (then the soil reaches ``margin`` below the pipe). Under ``window_rule = "pipe"``
  each frequency's grid keeps only the soil its own simulated window can see (``grid_depth``:
  the same reach with T_sim, at least ``margin`` below the pipe, at most ``soil_depth``); the rows
  it keeps are the "fixed" grid's, shifted by whole cells, and a fractal soil's field keeps its
  ``soil_depth`` extent, so every frequency still sees the same soil.
* Time: dt is gprMax's 2-D CFL step, ``iterations = ceil(T_sim / dt) + 1`` with T_sim the
  simulated window (:mod:`pipelines.scenes.window`): ``cfg.time_window`` under the "fixed" rule
  (every frequency shares the stored axis either way).
* Cost = n_traces x cells x iterations (cell updates; ~1.7e9 per second on 2 CPU cores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pipelines.physics.constants import C0
from pipelines.physics.grid import cfl_time_step, iteration_count
from pipelines.scenes.media import medium_parts, real_permittivity, static_permittivity
from pipelines.scenes.pipes import PIPE_MATERIALS
from pipelines.scenes.surfaces import WATER, surface_level
from pipelines.scenes.utility_pipes import water_level
from pipelines.scenes.window import simulated_window
from pipelines.scenes.world import is_utilities, ranges_config, wall_eps_max

PML_CELLS = 10
#: Highest significant frequency of the Ricker pulse, as a multiple of its centre frequency.
BANDWIDTH_FACTOR = 2.8
#: Antennas sit this many cells above the nominal ground level.
ANTENNA_CELLS = 2
MIN_AIR_CELLS = ANTENNA_CELLS + 3
#: Nominal Tx-Rx separation (m); the grid uses the nearest whole number of cells (>= 1).
TX_RX_OFFSET = 0.04
REACH_SAFETY = 1.05


@dataclass(frozen=True)
class ScenePlan:
    """A scene's grid at one frequency.

    frequency: Ricker centre frequency (Hz). dx: cell size (m, dx = dy).
    domain: (lx, ly) m, PML included; shape: (nx, ny) cells; n_cells = nx ny.
    pml_cells: PML thickness per side (cells). dt (s) and iterations: the time stepping.
    n_traces: traces of the B-scan; cost: n_traces x n_cells x iterations (cell updates).
    eps_max: the static eps_r the cell resolves; cells_per_wavelength: lambda_min / dx.
    x_centre: x of the survey line's centre (m, a grid node); ground_y: nominal ground level
    (m, a grid node) with ground_cells = ground_y / dx soil rows below it; antenna_y: height
    of the antennas (m); tx_rx_offset: receiver minus source x (m), ``TX_RX_OFFSET`` rounded
    to whole cells so that both snap to the grid alike at every trace. soil_width (line + 2 margins) and soil_depth (below ground_y, PML
    not counted) are frequency-independent; ref_cell: the scene's finest cell over all its
    frequencies (the reference grid of its fractal soil). window: the simulated time (s,
    iterations = ceil(window / dt) + 1); grid_depth: the soil this grid holds below ground_y (m,
    PML not counted, <= soil_depth; equal to it under the "fixed" window rule).
    """

    frequency: float
    dx: float
    domain: tuple[float, float]
    shape: tuple[int, int]
    n_cells: int
    pml_cells: int
    dt: float
    iterations: int
    n_traces: int
    cost: float
    eps_max: float
    cells_per_wavelength: float
    x_centre: float
    ground_y: float
    ground_cells: int
    antenna_y: float
    tx_rx_offset: float
    soil_width: float
    soil_depth: float
    ref_cell: float
    window: float
    grid_depth: float

    @property
    def mcells(self) -> float:
        """Cost in millions of cell updates."""
        return self.cost / 1e6


def tidy_cell(dx: float) -> float:
    """dx rounded down to two significant digits (m)."""
    if not (dx > 0 and math.isfinite(dx)):
        raise ValueError(f"cell size must be a positive number (got {dx})")
    step = 10.0 ** (math.floor(math.log10(dx)) - 1)
    return round(math.floor(dx / step + 1e-9) * step, 12)


def soil_eps_max(spec, cfg) -> float:
    """Largest static relative permittivity the grid must resolve (see module docstring):
    the medium's materials and every configured (non-PEC) pipe material (in the utilities
    world the top of each configured wall's eps_r range)."""
    parts = medium_parts(spec, cfg)
    if is_utilities(cfg):
        return max([static_permittivity(parts.materials[n]) for n in parts.soil] + wall_eps_max(cfg))
    pipes = [static_permittivity(PIPE_MATERIALS[m]) for m in cfg.materials
             if m in PIPE_MATERIALS and not PIPE_MATERIALS[m].pec]
    return max([static_permittivity(parts.materials[n]) for n in parts.soil] + pipes)


def cell_size(spec, cfg, frequency: float) -> float:
    """The tidy cell size (m) that resolves the scene's medium at ``frequency`` Hz (the
    utilities world: :func:`utilities_cell_size`)."""
    if is_utilities(cfg):
        return utilities_cell_size(spec, cfg, frequency)
    lam = C0 / (BANDWIDTH_FACTOR * frequency * math.sqrt(soil_eps_max(spec, cfg)))
    return tidy_cell(lam / cfg.cells_per_wavelength)


def time_window_reach(spec, cfg, window: float | None = None) -> float:
    """Deepest point below the ground (m) from which an echo can return within the window.

    One-way time T / 2 (T: ``window`` s, default ``cfg.time_window``) through the medium's layers,
    each at its fastest material's velocity at 2.8 x the highest configured frequency, times 1.05."""
    f_hi = BANDWIDTH_FACTOR * max(cfg.frequencies)
    parts = medium_parts(spec, cfg)
    left = (cfg.time_window if window is None else window) / 2.0
    depth = 0.0
    for thickness, names in parts.layers:
        eps = min(real_permittivity(parts.materials[n], f_hi) for n in names)
        v = C0 / math.sqrt(max(eps, 1.0))
        if math.isinf(thickness) or thickness / v >= left:
            depth += v * left
            break
        depth += thickness
        left -= thickness / v
    return REACH_SAFETY * depth


def soil_depth(spec, cfg) -> float:
    """Soil below the nominal ground level (m), the same at every frequency of the scene."""
    below_mean = -surface_level(spec, cfg)
    reach = ranges_config(cfg)  # the world's deepest crown and widest pipe
    need = below_mean + reach.depth[1] + reach.diameter[1] + cfg.margin
    pipe = below_mean + spec.depth + spec.diameter + cfg.margin
    return min(max(need, pipe), max(time_window_reach(spec, cfg), pipe))


def grid_depth(spec, cfg, window: float) -> float:
    """Soil below the nominal ground level (m) of a grid simulated for ``window`` s: what that
    window can see (:func:`time_window_reach`), at least ``cfg.margin`` below the pipe, at most
    :func:`soil_depth`; :func:`soil_depth` itself under the "fixed" window rule."""
    depth = soil_depth(spec, cfg)
    if cfg.window_rule == "fixed":
        return depth
    pipe = -surface_level(spec, cfg) + spec.depth + spec.diameter + cfg.margin
    return min(depth, max(time_window_reach(spec, cfg, window), pipe))


def scene_grid(spec, cfg, frequency: float) -> "ScenePlan":
    """The grid plan of scene ``spec`` at ``frequency`` Hz under config ``cfg``."""
    if not (frequency > 0 and math.isfinite(frequency)):
        raise ValueError(f"frequency must be a positive number of Hz (got {frequency})")
    dx = cell_size(spec, cfg, frequency)
    ref_cell = min(cell_size(spec, cfg, f) for f in set(cfg.frequencies) | {frequency})
    width = spec.line_length + 2.0 * cfg.margin
    depth = soil_depth(spec, cfg)
    window = simulated_window(spec, cfg, frequency, ANTENNA_CELLS * dx, dx)
    grid_soil = grid_depth(spec, cfg, window)
    n_line = int(math.ceil(width / dx - 1e-9))
    nx = 2 * PML_CELLS + n_line + (n_line % 2)
    n_soil = int(math.ceil(grid_soil / dx - 1e-9))
    n_air = max(int(math.ceil(cfg.air_gap / dx - 1e-9)), MIN_AIR_CELLS)
    ground_cells = PML_CELLS + n_soil
    ny = ground_cells + n_air + PML_CELLS
    dt = cfl_time_step(dx, dx)
    iterations = iteration_count(window, dt)
    n_cells = nx * ny
    eps_max = soil_eps_max(spec, cfg)
    lam = C0 / (BANDWIDTH_FACTOR * frequency * math.sqrt(eps_max))
    return ScenePlan(
        frequency=float(frequency), dx=dx, domain=(nx * dx, ny * dx), shape=(nx, ny),
        n_cells=n_cells, pml_cells=PML_CELLS, dt=dt, iterations=iterations,
        n_traces=cfg.n_traces, cost=float(cfg.n_traces) * n_cells * iterations,
        eps_max=eps_max, cells_per_wavelength=lam / dx, x_centre=(nx // 2) * dx,
        ground_y=ground_cells * dx, ground_cells=ground_cells,
        antenna_y=(ground_cells + ANTENNA_CELLS) * dx,
        tx_rx_offset=max(1, round(TX_RX_OFFSET / dx)) * dx, soil_width=width, soil_depth=depth,
        ref_cell=ref_cell, window=window, grid_depth=grid_soil)



# --- the utilities world's cell rule (docs/design.md section 4, "The cell rule") -------------

#: The decided rule's tolerance: its echo changes by at most this share of the echo's peak
#: against the rule at half its cell, once the grid's dispersion delay is taken out (steel,
#: air- and part-filled pipes, 250 MHz-1 GHz: 1-6 %).
RULE_TOLERANCE = 0.05
#: What the rule gives a water-filled bore instead (7-22 % over the window, 4-15 % to the
#: bore's top): no affordable rule meets RULE_TOLERANCE there (a subgrid round the bore would).
WATER_BORE_CHANGE = (0.07, 0.22)


def rule_cell(frequency: float, eps_max: float, cells_per_wavelength: float,
              water_cells_per_wavelength: float = 0.0, water: bool = False) -> float:
    """The tidy cell (m) with ``cells_per_wavelength`` cells per shortest wavelength
    c / (2.8 f sqrt(eps_max)) and, where ``water`` is counted (``water_cells_per_wavelength``
    > 0), ``water_cells_per_wavelength`` per water's own c / (2.8 f sqrt(80)); the finer wins."""
    lam = C0 / (BANDWIDTH_FACTOR * frequency)
    dx = lam / math.sqrt(eps_max) / cells_per_wavelength
    if water and water_cells_per_wavelength > 0:
        dx = min(dx, lam / math.sqrt(WATER.eps_r) / water_cells_per_wavelength)
    return tidy_cell(dx)


def utilities_cell_size(spec, cfg, frequency: float) -> float:
    """The utilities world's cell (m) at ``frequency`` Hz (:func:`rule_cell`):
    ``scenes.cells_per_wavelength`` (15) in the slowest of the medium's materials and the
    configured walls' top eps_r (:func:`soil_eps_max`), and ``scenes.water_cells_per_wavelength``
    (10) in water when the scene's fill holds water (water or partial; air-filled scenes do not
    pay for it), whatever the pipe's material: the cell never depends on the material label."""
    w = cfg.scenes
    return rule_cell(frequency, soil_eps_max(spec, cfg), w.cells_per_wavelength, w.water_cells_per_wavelength,
                     water_level(spec.fill, spec.fill_level) > 0)
