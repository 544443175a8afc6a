"""A model turned into what a solver needs: grid size, time step, coefficients, PML, probes."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .constants import C0
from .grid import (UpdateCoefficients, cfl_time_step, iteration_count, node_materials,
                   pml_average_eps, rasterise, round_half_down, update_coefficients)
from .model import Model, ModelError
from .pml import SIDES, SlabCoefficients, slab_coefficients
from .waveforms import highest_significant_frequency, waveform_values


class ResolutionWarning(UserWarning):
    """The grid has fewer than 10 cells per wavelength at the highest significant frequency."""


@dataclass
class CompiledModel:
    """Everything about one model that is the same for all its traces.

    nx, ny: cells; dx, dy: metres; dt: seconds; iterations: time steps recorded.
    coeffs: node update coefficients; slabs: the four PML slabs (absent when pml_cells = 0).
    """

    title: str
    nx: int
    ny: int
    dx: float
    dy: float
    dt: float
    iterations: int
    coeffs: UpdateCoefficients
    slabs: list[SlabCoefficients]
    model: Model

    @property
    def cells(self) -> int:
        return self.nx * self.ny


def compile_model(model: Model, check_resolution: bool = True) -> CompiledModel:
    """Discretise ``model``; warns (ResolutionWarning) when the grid under-resolves its pulse."""
    dx, dy = model.cell
    nx, ny = model.shape
    if nx < 1 or ny < 1:
        raise ModelError(f"domain {model.domain} m holds no whole cell of {model.cell} m")
    dt = cfl_time_step(dx, dy)
    if model.time_window < dt:
        raise ModelError(f"time window {model.time_window:g} s is shorter than one time step "
                         f"({dt:g} s)")
    if 2 * model.pml_cells >= min(nx, ny):
        raise ModelError(f"the PML ({model.pml_cells} cells per side) does not fit in a "
                         f"{nx} x {ny}-cell domain")
    cells = rasterise(model)
    nodes = node_materials(cells)
    nodes.pec[0, :] = nodes.pec[-1, :] = nodes.pec[:, 0] = nodes.pec[:, -1] = True
    coeffs = update_coefficients(nodes, dx, dy, dt)
    slabs = []
    if model.pml_cells > 0:
        for side in SIDES:
            d = dx if side[0] == "x" else dy
            slabs.append(slab_coefficients(side, model.pml_cells, d,
                                           pml_average_eps(cells, side, model.pml_cells), dt))
    if check_resolution:
        _check_resolution(model, cells)
    return CompiledModel(model.title, nx, ny, dx, dy, dt, iteration_count(model.time_window, dt),
                         coeffs, slabs, model)


def _check_resolution(model: Model, cells) -> None:
    # the material indices present (bincount, not np.unique: NumPy 2's unique imports numpy.ma,
    # ~15 ms of `acgpr simulate`'s start-up, for a set of small non-negative ints)
    used = {cells.materials[k].name for k in np.flatnonzero(np.bincount(cells.material.ravel()))}
    eps_max = max([1.0] + [model.material(n).eps_r + sum(p.delta_eps for p in model.material(n).poles)
                           for n in used if not model.material(n).pec])
    for wave in model.waveforms.values():
        fmax = highest_significant_frequency(wave)
        wavelength = C0 / (fmax * np.sqrt(eps_max))
        per_wavelength = wavelength / max(model.cell)
        if per_wavelength < 10:
            warnings.warn(f"waveform '{wave.name}': {per_wavelength:.1f} cells per wavelength at "
                          f"{fmax:.4g} Hz in eps_r = {eps_max:g} (gprMax advises at least 10); "
                          "expect numerical dispersion", ResolutionWarning, stacklevel=3)


@dataclass
class TraceSet:
    """Per-trace inputs of a batched run (B traces).

    model_index: int (B,), which compiled model each trace uses.
    src, rx: int (B, 2) node indices (i, j); src_values: float32 (B, iterations), the amount
    subtracted from Ez at the source node at each step (already scaled by cb / (dx dy)).
    src_pos, rx_pos: float (B, 2) metres.
    """

    model_index: np.ndarray
    src: np.ndarray
    rx: np.ndarray
    src_values: np.ndarray
    src_pos: np.ndarray
    rx_pos: np.ndarray


def trace_set(compiled: list[CompiledModel], n_traces: int) -> TraceSet:
    """The ``n_traces`` traces of each model (a B-scan by src/rx steps), models in order."""
    idx, src, rx, vals, spos, rpos = [], [], [], [], [], []
    for k, cm in enumerate(compiled):
        m = cm.model
        if len(m.sources) != 1 or len(m.receivers) != 1:
            raise ModelError(f"model '{m.title}': exactly one source and one receiver are supported "
                             f"(got {len(m.sources)} and {len(m.receivers)})")
        s, r = m.sources[0], m.receivers[0]
        if s.waveform not in m.waveforms:
            raise ModelError(f"source uses undefined waveform '{s.waveform}'")
        wave = m.waveforms[s.waveform]
        t_half = (np.arange(cm.iterations) + 0.5) * cm.dt
        w = waveform_values(wave, t_half).astype(np.float32)
        n = np.arange(n_traces, dtype=np.float64)
        sp = np.stack([s.x + n * m.src_step[0], s.y + n * m.src_step[1]], axis=1)
        rp = np.stack([r.x + n * m.rx_step[0], r.y + n * m.rx_step[1]], axis=1)
        cell = np.array([cm.dx, cm.dy])
        si = np.asarray(round_half_down(sp / cell)).reshape(n_traces, 2)
        ri = np.asarray(round_half_down(rp / cell)).reshape(n_traces, 2)
        inside = [np.all((ix > 0) & (ix < (cm.nx, cm.ny)), axis=1) for ix in (si, ri)]
        bad = ~(inside[0] & inside[1])
        if bad.any():
            k_bad = int(np.argmax(bad))
            what, pos = ("source", sp[k_bad]) if not inside[0][k_bad] else ("receiver", rp[k_bad])
            raise ModelError(f"trace {k_bad + 1}: {what} at ({pos[0]:g}, {pos[1]:g}) m is "
                             f"outside the domain {m.domain} m")
        cb = cm.coeffs.cb[si[:, 0], si[:, 1]]
        vals.append((cb[:, None] * w[None, :] * np.float32(1.0 / (cm.dx * cm.dy))).astype(np.float32))
        idx.append(np.full(n_traces, k))
        src.append(si)
        rx.append(ri)
        spos.append(sp)
        rpos.append(rp)
    return TraceSet(np.concatenate(idx), np.concatenate(src), np.concatenate(rx), np.concatenate(vals),
                    np.concatenate(spos), np.concatenate(rpos))
