"""How long a scene's B-scan is simulated at one antenna frequency (``generate.window_rule``).

Lengths in metres, times in seconds, frequencies in Hz.

* ``"fixed"``: ``cfg.time_window`` at every frequency (the smoke and quick presets).
* ``"pipe"``: only what the scene's pipe can return, at most ``cfg.time_window``:

      T_sim(f) = min(time_window, sqrt(2) / f + 2 tau_far + window_periods / f)

  sqrt(2) / f is the Ricker's peak delay (as in :mod:`pipelines.scenes.truth`) and tau_far an
  upper bound on the one-way time from the antennas to the pipe's far side (its bottom),
  :func:`far_side_time`:

  - antennas to the nominal ground level: their height at c (at sqrt(eps_r) of the scene's grass
    on a grass surface: the antennas stand among the blades), plus the scene's deepest water
    trough at sqrt(80), as if it lay over the pipe;
  - the nominal ground level down to the pipe's top (``depth`` plus a rough surface's mean depth
    below the nominal level, all of it counted as soil), through the medium's layers, each at its
    slowest material (largest static eps_r: a fractal soil at its wettest bin);
  - through the pipe, the larger of the soil over its diameter and its inside: two walls of the
    slowest configured non-metal pipe material plus the bore at its fill (water eps_r 80, air 1; a
    solid pipe all pipe material). The inside is counted whatever this pipe's material is (a metal
    pipe's is shielded), so that the window never depends on the label (metal, PVC, concrete).

  ``window_periods`` (default 4) covers the far-side wavelet's tail and, since the far side comes
  after the top, the ground-truth box (out to the legs 2 periods late, plus 1 period); the last
  ``window_taper_periods`` fade the record to zero (:func:`pipelines.generate.resample.fade_out`;
  not where T_sim reaches ``time_window``: the record ends there as under "fixed").
  The stored record keeps the ``time_window`` axis: after T_sim it is zero, which is what a
  noise-free receiver records once every echo the scene's pipe can return has passed (clutter
  and multiples later than that are what the rule gives up).
"""

from __future__ import annotations

import math

from pipelines.physics.constants import C0
from pipelines.scenes.media import medium_parts, static_permittivity
from pipelines.scenes.pipes import FILL_MATERIALS, PIPE_MATERIALS, wall_thickness
from pipelines.scenes.surfaces import grass_material, surface_level, water_troughs
from pipelines.scenes.world import is_utilities, wall_eps_max
from pipelines.config.world import concrete_wall

__all__ = ["far_side_time", "layered_time", "pipe_inside_time", "simulated_window", "surface_time",
           "utilities_inside_time"]

#: sqrt(eps_r) of water (troughs and water fills: eps_r 80).
WATER_INDEX = math.sqrt(FILL_MATERIALS["water"].eps_r)


def layered_time(spec, cfg, depth: float) -> float:
    """One-way vertical time (s) from the nominal ground level down ``depth`` m through the
    medium's layers, each at its slowest material (largest static eps_r)."""
    parts = medium_parts(spec, cfg)
    t, top = 0.0, 0.0
    for thickness, names in parts.layers:
        d = min(thickness, depth - top)
        if d <= 0:
            break
        eps = max(static_permittivity(parts.materials[n]) for n in names)
        t += d * math.sqrt(max(eps, 1.0)) / C0
        top += d
    return t


def surface_time(spec, cfg, antenna_height: float) -> float:
    """One-way time (s) from antennas ``antenna_height`` m above the nominal ground level down to
    it, plus the scene's deepest water trough (at sqrt(80), a bound: as if over the pipe)."""
    index = math.sqrt(grass_material(spec).eps_r) if spec.surface == "grass" else 1.0
    t = antenna_height * index / C0
    if spec.surface == "water":
        t += max(tr.depth for tr in water_troughs(spec, cfg)) * WATER_INDEX / C0
    return t


def pipe_inside_time(spec, cfg, dx: float) -> float:
    """One-way time (s) across the pipe's inside, top to bottom: two walls of the slowest
    configured non-metal material and the bore at the scene's fill (module docstring); 0 when
    the config names metal pipes only. ``dx``: the grid's cell (m), the walls' floor. The
    utilities world: :func:`utilities_inside_time`."""
    if is_utilities(cfg):
        return utilities_inside_time(spec, cfg)
    eps = [static_permittivity(PIPE_MATERIALS[m]) for m in cfg.materials
           if m in PIPE_MATERIALS and not PIPE_MATERIALS[m].pec]
    if not eps:
        return 0.0
    wall_index = math.sqrt(max(eps))
    d = spec.diameter
    bore = d - 2.0 * wall_thickness(d, dx)
    if spec.fill == "solid" or bore < 2.0 * dx:
        return d * wall_index / C0
    fill = FILL_MATERIALS[spec.fill]
    fill_index = math.sqrt(max(static_permittivity(fill), 1.0)) if not fill.pec else 1.0
    return ((d - bore) * wall_index + bore * fill_index) / C0


def utilities_inside_time(spec, cfg) -> float:
    """:func:`pipe_inside_time` in the utilities world (``cfg.scenes``): two of the thickest
    walls any configured non-metal material can have at this outer diameter (PVC's largest
    wall fraction, concrete's (D + 0.3 m) / 14 at its largest spread, below the radius), at the
    largest configured wall eps_r, and the bore between them at the fill: air at 1, water and a
    partial fill as all water (eps_r 80, the bound). Whatever the pipe's material (a steel pipe
    of this diameter gets the same window), so the window never tells the label."""
    w = cfg.scenes
    walls = {"pvc": w.pvc_wall_fraction[1] * spec.diameter,
             "concrete": concrete_wall(spec.diameter) * (1.0 + w.concrete_wall_spread)}
    thick = [walls[m] for m in cfg.materials if m in walls]
    if not thick:
        return 0.0
    wall = min(max(thick), 0.5 * spec.diameter)
    wall_index = math.sqrt(max(wall_eps_max(cfg)))
    bore = spec.diameter - 2.0 * wall
    fill_index = 1.0 if spec.fill == "air" else WATER_INDEX
    return (2.0 * wall * wall_index + bore * fill_index) / C0


def far_side_time(spec, cfg, antenna_height: float, dx: float) -> float:
    """tau_far: an upper bound on the one-way time (s) from the antennas to the pipe's bottom
    (module docstring); ``antenna_height`` (m) above the nominal ground level, ``dx`` the cell (m)."""
    top = -surface_level(spec, cfg) + spec.depth
    to_top = layered_time(spec, cfg, top)
    across = max(layered_time(spec, cfg, top + spec.diameter) - to_top, pipe_inside_time(spec, cfg, dx))
    return surface_time(spec, cfg, antenna_height) + to_top + across


def simulated_window(spec, cfg, frequency: float, antenna_height: float, dx: float) -> float:
    """The time (s) scene ``spec`` is simulated at ``frequency`` Hz under ``cfg.window_rule``
    (module docstring); ``antenna_height`` (m) and ``dx`` (m) from the grid plan."""
    if cfg.window_rule == "fixed":
        return cfg.time_window
    if cfg.window_rule != "pipe":
        raise ValueError(f"unknown generate.window_rule '{cfg.window_rule}'")
    t = (math.sqrt(2.0) + cfg.window_periods) / frequency + 2.0 * far_side_time(spec, cfg, antenna_height, dx)
    return min(cfg.time_window, t)
