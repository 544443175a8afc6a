"""A scene at one antenna frequency as an FDTD :class:`~pipelines.physics.model.Model`.

Geometry, painted in this order (a later object overrides an earlier one): the medium
(:mod:`.media`), the surface (:mod:`.surfaces`), the pipe (:mod:`.pipes`; in the utilities
world :mod:`.utility_pipes`, averaged over the cells it cuts and over what lies there, so that
the scene has one geometry at every frequency).

Survey: a Ricker pulse (amplitude 1 A) of centre ``frequency`` drives a Hertzian line source;
the receiver is ``plan.tx_rx_offset`` further along +x: ``TX_RX_OFFSET`` = 4 cm (about the
same at every frequency; 0.1 of the free-space wavelength at 750 MHz) rounded to whole
cells, so that source and receiver snap to grid nodes alike at every trace and the direct
wave is the same in every trace of a laterally uniform scene. Both sit
``ANTENNA_CELLS`` = 2 cells above the nominal ground level, in the air. The midpoint of
the pair is the trace position: trace k sits at x_k = -L / 2 + k L / (n_traces - 1)
relative to the line centre, L the scene's ``line_length`` (:func:`trace_positions`), so
cfg.n_traces traces span the line; the engine moves source and receiver by ``src_step = rx_step``.
The pipe's axis is at ``x_offset`` from the line centre and its top ``depth`` below the
mean surface (:func:`pipelines.scenes.surfaces.surface_level`).
"""

from __future__ import annotations

import numpy as np

from pipelines.physics.cells import round_half_down
from pipelines.physics.model import Model, Receiver, Source, Waveform
from pipelines.scenes.grid import ANTENNA_CELLS, TX_RX_OFFSET, ScenePlan, scene_grid
from pipelines.scenes.media import medium_geometry, medium_parts
from pipelines.scenes.pipes import pipe_geometry, pipe_materials
from pipelines.scenes.surfaces import surface_geometry, surface_level, surface_materials
from pipelines.scenes.utility_pipes import Pipe, paint_pipe
from pipelines.scenes.world import is_utilities

__all__ = ["ANTENNA_CELLS", "TX_RX_OFFSET", "build_scene_model", "build_scene_models",
           "pipe_centre", "spec_pipe", "trace_positions"]


def trace_positions(spec, cfg) -> np.ndarray:
    """Trace positions (antenna midpoints, m relative to the line centre): shape (n_traces,)."""
    if cfg.n_traces == 1:
        return np.zeros(1)
    return np.linspace(-spec.line_length / 2.0, spec.line_length / 2.0, cfg.n_traces)


def pipe_centre(spec, cfg, plan: ScenePlan) -> tuple[float, float]:
    """Pipe axis (x, y) in domain coordinates (m)."""
    top = plan.ground_y + surface_level(spec, cfg) - spec.depth
    return plan.x_centre + spec.x_offset, top - spec.diameter / 2.0


def build_scene_model(spec, cfg, frequency: float, plan: ScenePlan | None = None,
                      pipe: bool = True) -> Model:
    """The FDTD model of scene ``spec`` at antenna centre ``frequency`` (Hz); simulate it
    with ``n_traces = cfg.n_traces`` (``pipelines.physics.simulate.simulate``).

    plan: the scene's grid plan at that frequency (computed when None); the model runs for its
    simulated window ``plan.window`` (``cfg.time_window`` under the "fixed" window rule).
    pipe: False leaves the pipe out (the scene's background, e.g. for background removal
    or clutter estimates); everything else, the grid included, is identical."""
    plan = plan if plan is not None else scene_grid(spec, cfg, frequency)
    d = plan.dx
    model = Model(domain=plan.domain, cell=(d, d), time_window=plan.window,
                  title=(f"scene {spec.scene_id}: {spec.material}/{spec.fill} pipe, {spec.medium}, "
                         f"{spec.surface} surface, {frequency / 1e6:g} MHz"),
                  pml_cells=plan.pml_cells)
    parts = medium_parts(spec, cfg)
    model.materials.update(parts.materials)
    model.materials.update(surface_materials(spec))
    model.geometry.extend(medium_geometry(spec, cfg, plan))
    model.geometry.extend(surface_geometry(spec, cfg, plan))
    if pipe and is_utilities(cfg):
        paint_pipe(model, spec_pipe(spec, cfg), pipe_centre(spec, cfg, plan))
    elif pipe:
        model.materials.update(pipe_materials(spec.material, spec.fill))
        cx, cy = pipe_centre(spec, cfg, plan)
        model.geometry.extend(pipe_geometry(spec.material, spec.fill, spec.diameter, cx, cy, d))

    model.waveforms["ricker"] = Waveform("ricker", 1.0, float(frequency), "ricker")
    step = spec.line_length / (cfg.n_traces - 1) if cfg.n_traces > 1 else 0.0
    tx = _untied_start(plan.x_centre + float(trace_positions(spec, cfg)[0]) - plan.tx_rx_offset / 2.0,
                       plan.tx_rx_offset, step, cfg.n_traces, d)
    model.sources.append(Source(tx, plan.antenna_y, "ricker"))
    model.receivers.append(Receiver(tx + plan.tx_rx_offset, plan.antenna_y))
    model.src_step = (step, 0.0)
    model.rx_step = (step, 0.0)
    return model


def _untied_start(tx: float, offset: float, step: float, n: int, d: float) -> float:
    """The first source x (m), nudged by at most 1e-3 cells where needed so that at every
    trace source and receiver snap to nodes exactly ``offset`` apart (the engine rounds each
    position to the nearest node, halves down, and a position a float round-off away from a
    half cell could otherwise snap the two differently)."""
    want = int(round(offset / d))
    for nudge in (0.0, 1e-3, -1e-3, 5e-4, -5e-4):
        x = tx + nudge * d
        k = np.arange(n)
        si = round_half_down((x + k * step) / d)
        ri = round_half_down((x + offset + k * step) / d)
        frac = np.abs(((x + k * step) / d) % 1.0 - 0.5)
        if np.all(ri - si == want) and frac.min() > 1e-6:
            return x
    return tx


def spec_pipe(spec, cfg) -> Pipe:
    """The utilities pipe of scene ``spec`` (its bars ``cfg.scenes.bar_diameter`` thick)."""
    return Pipe(spec.material, spec.diameter, spec.wall, spec.eps_wall, spec.sigma_wall, spec.fill,
                spec.fill_level, spec.cage_bars, cfg.scenes.bar_diameter)


def build_scene_models(spec, cfg) -> list[Model]:
    """The scene's models at every ``cfg.frequencies``, in that order."""
    return [build_scene_model(spec, cfg, f) for f in cfg.frequencies]
