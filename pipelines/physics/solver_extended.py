"""The whole-grid 2-D TMz time loop for models beyond the batched engines (numpy, CPU).

The native and torch engines run the classic GPR model: one always-on Hertzian dipole,
one receiver, Debye media (:attr:`pipelines.physics.model.Model.classic`). Every other
model that a gprMax 4.0.1 file can describe in 2-D runs here, one trace at a time, with
the same float32 Yee arithmetic (pipelines.physics.grid, pipelines.physics.pml) plus:

* Lorentz and Drude poles: every pole is a complex exponential term of the
  susceptibility, chi(t) = Re{w exp(q t)} (q in 1/s, w in 1/s), updated by the same
  recursive convolution as the Debye poles (:func:`pole_terms`); a Debye pole is
  q = -1/tau, w = delta_eps / tau; a Lorentz pole q = -delta + j beta, w = -j gamma
  (beta = sqrt(W^2 - delta^2), gamma = W^2 delta_eps / beta); a Drude pole two terms,
  q = 0 with w = W^2 / gamma and q = -gamma with w = -W^2 / gamma. As in gprMax 4.0.1
  (checked against it), the pole frequency given in Hz enters as W = 2 pi f rad/s while
  the damping delta and gamma enter as given (1/s);
* magnetic dipoles on Hx or Hy, voltage sources (hard or resistive) on Ez, any number of
  sources and receivers, sources switched on between start and stop times;
* a time step below the CFL limit (``#time_step_stability_factor``) and per-trace
  positions (``#study``).

Source physics (gprMax 4.0.1, the waveform w in A or V taken at step n at (n + 1/2) dt for
soft electric sources, (n + 1) dt for a hard one and n dt for magnetic ones; dx, dy, dz in m):

* Hertzian dipole: Ez -= cb w / (dx dy) after the E update (cb = 1 / EA, s m / F);
* magnetic dipole: Hx (or Hy) -= (dt / mu0) w / (dx dy dz) after the H update;
* voltage source of R ohms: the node's conductivity gains dz / (R dx dy) S/m and
  Ez -= cb w / (R dx dy) after the E update; R = 0 sets Ez = -w / dz (a hard source).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .constants import EPS0, MU0
from .cells import round_half_down
from .grid import CellMap, cfl_time_step, iteration_count, node_materials, rasterise
from .model import DebyePole, DrudePole, LorentzPole, Model, ModelError, NodeLine, Source
from .pml import SlabCoefficients, slab_regions
from .waveforms import source_waveform

F32 = np.float32


@dataclass
class ExtendedCompiled:
    """A model ready for :func:`run_trace`: grid (cells, m, s), node coefficients and poles.

    eps_r, sigma (S/m), pec: node materials (float64, (nx+1, ny+1)); q (P,) complex poles
    (1/s) and w (P, nx+1, ny+1) complex weights (1/s) on the nodes; slabs: the PML."""

    model: Model
    nx: int
    ny: int
    dx: float
    dy: float
    dz: float
    dt: float
    iterations: int
    eps_r: np.ndarray
    sigma: np.ndarray
    pec: np.ndarray
    q: np.ndarray
    w: np.ndarray
    slabs: list[SlabCoefficients]


def pole_terms(pole) -> list[tuple[complex, complex]]:
    """The (q, w) exponential terms (1/s, 1/s) of one pole: chi(t) = sum Re{w exp(q t)}."""
    if isinstance(pole, DebyePole):
        return [(complex(-1.0 / pole.tau), complex(pole.delta_eps / pole.tau))]
    if isinstance(pole, LorentzPole):
        omega = 2 * math.pi * pole.omega  # Hz -> rad/s; delta is used as given (1/s)
        beta = math.sqrt(omega**2 - pole.delta**2)
        gamma = omega**2 * pole.delta_eps / beta
        return [(complex(-pole.delta, beta), complex(0.0, -gamma))]
    if isinstance(pole, DrudePole):
        a = (2 * math.pi * pole.omega_p) ** 2 / pole.gamma  # omega_p in Hz, gamma in 1/s
        return [(0j, complex(a)), (complex(-pole.gamma), complex(-a))]
    raise ModelError(f"unknown pole type {type(pole).__name__}")


def _node_ids(cells: CellMap) -> np.ndarray:
    """Material index of each interior node's rigid winner, -1 where no rigid cell touches it."""
    nx, ny = cells.material.shape
    quads = [(slice(0, nx - 1), slice(0, ny - 1)), (slice(1, nx), slice(0, ny - 1)),
             (slice(0, nx - 1), slice(1, ny)), (slice(1, nx), slice(1, ny))]
    any_rigid = np.stack([cells.rigid[q] for q in quads]).any(axis=0)
    ids = np.full((nx + 1, ny + 1), -1, dtype=np.int64)
    ids[1:nx, 1:ny] = np.where(any_rigid, cells.rigid_node[1:nx, 1:ny], -1)
    return ids


def _node_lines(model: Model, cells: CellMap, eps, sigma, pec, ids) -> None:
    """Force the Ez nodes of each :class:`NodeLine` (in order) to its material."""
    dx, dy = model.cell
    for g in model.geometry:
        if not isinstance(g, NodeLine):
            continue
        i0, i1 = sorted((round_half_down(g.x0 / dx), round_half_down(g.x1 / dx)))
        j0, j1 = sorted((round_half_down(g.y0 / dy), round_half_down(g.y1 / dy)))
        m = model.material(g.material)
        if g.material not in [c.name for c in cells.materials]:
            cells.materials.append(m)
        k = [c.name for c in cells.materials].index(g.material)
        region = (slice(max(i0, 1), min(i1, cells.material.shape[0] - 1) + 1),
                  slice(max(j0, 1), min(j1, cells.material.shape[1] - 1) + 1))
        eps[region], sigma[region], pec[region], ids[region] = m.eps_r, m.sigma, m.pec, k


def _poles(cells: CellMap, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct q (P,) and the summed weights w (P, nodes) of the materials on the nodes."""
    per_mat = [[t for p in m.poles for t in pole_terms(p)] for m in cells.materials]
    qs = sorted({q for terms in per_mat for q, _ in terms}, key=lambda z: (z.real, z.imag))
    w = np.zeros((len(qs),) + ids.shape, dtype=np.complex128)
    for k, terms in enumerate(per_mat):
        at = ids == k
        if not at.any() or cells.materials[k].pec:
            continue
        for q, wk in terms:
            w[qs.index(q)][at] += wk
    return np.array(qs, dtype=np.complex128), w


def compile_extended(model: Model) -> ExtendedCompiled:
    """Discretise ``model`` for :func:`run_trace` (node materials, poles, PML)."""
    dx, dy = model.cell
    nx, ny = model.shape
    dt = cfl_time_step(dx, dy) * model.dt_factor
    if 2 * model.pml_cells >= min(nx, ny):
        raise ModelError(f"the PML ({model.pml_cells} cells per side) does not fit in a "
                         f"{nx} x {ny}-cell domain")
    cells = rasterise(model)
    nodes = node_materials(cells)
    ids = _node_ids(cells)
    eps, sigma, pec = nodes.eps_r, nodes.sigma, nodes.pec
    _node_lines(model, cells, eps, sigma, pec, ids)
    pec[0, :] = pec[-1, :] = pec[:, 0] = pec[:, -1] = True
    q, w = _poles(cells, ids)
    from .pml_cfs import model_slabs
    slabs = model_slabs(model, cells, dt) if model.pml_cells > 0 else []
    return ExtendedCompiled(model, nx, ny, dx, dy, model_dz(model), dt,
                            iteration_count(model.time_window, dt), eps, sigma, pec, q, w, slabs)


def model_dz(model: Model) -> float:
    """The z cell (m) of a 2-D model: the file's dz, else the smaller in-plane cell."""
    return float(getattr(model, "dz", 0.0) or min(model.cell))


def _phi1(qh: np.ndarray) -> np.ndarray:
    """(exp(qh) - 1) / qh, with its limit 1 at qh = 0 (complex)."""
    out = np.ones_like(qh)
    nz = qh != 0
    out[nz] = np.expm1(qh[nz]) / qh[nz]
    return out


@dataclass
class Coefficients:
    """float32 E-update coefficients (nodes) and the complex pole recursions (P,)."""

    ca: np.ndarray
    cb: np.ndarray
    eqt: np.ndarray
    e0eqt2: np.ndarray
    zt: np.ndarray


def coefficients(ec: ExtendedCompiled, sigma: np.ndarray) -> Coefficients:
    """gprMax's update coefficients (grid.update_coefficients) with complex poles.

    For a term w exp(q t): zt = -w phi1(q dt) (1/s; -delta_eps (1 - e^{-dt/tau}) / dt for
    Debye), the half-step sum zt2 = w (dt/2)
    phi1(q dt / 2) enters EA and EB, eqt = exp(q dt), e0eqt2 = eps0 exp(q dt / 2)."""
    dt = ec.dt
    qh = ec.q * dt
    zt = -ec.w * (_phi1(qh))[:, None, None]  # -(w / q)(e^{q dt} - 1) / dt
    zt2 = (ec.w * (0.5 * dt * _phi1(qh / 2))[:, None, None]).sum(axis=0).real
    ea = EPS0 * ec.eps_r / dt + 0.5 * sigma + (EPS0 / dt) * zt2
    eb = EPS0 * ec.eps_r / dt - 0.5 * sigma + (EPS0 / dt) * zt2
    ca = np.where(ec.pec, 0.0, eb / ea).astype(F32)
    cb = np.where(ec.pec, 0.0, 1.0 / ea).astype(F32)
    zt = np.where(ec.pec[None], 0.0, zt).astype(np.complex64)
    return Coefficients(ca, cb, np.exp(qh).astype(np.complex64),
                        (EPS0 * np.exp(qh / 2)).astype(np.complex64), zt)


@dataclass
class Placed:
    """One source of one trace on the grid: field (0 Ez, 1 Hx, 2 Hy), node, per-step
    values (float32, already scaled to the field's units) and whether it is hard."""

    field: int
    node: tuple[int, int]
    values: np.ndarray
    hard: bool = False


def _node(ec: ExtendedCompiled, x: float, y: float, what: str, trace: int) -> tuple[int, int]:
    i, j = round_half_down(x / ec.dx), round_half_down(y / ec.dy)
    if not (0 < i < ec.nx and 0 < j < ec.ny):
        raise ModelError(f"trace {trace + 1}: {what} at ({x:g}, {y:g}) m is outside the domain "
                         f"{ec.model.domain} m")
    return int(i), int(j)


def _gate(values: np.ndarray, t: np.ndarray, s: Source) -> np.ndarray:
    """Zero the samples before ``start`` and after ``stop`` (seconds)."""
    if s.start is not None:
        values = np.where(t >= s.start, values, 0.0)
    if s.stop is not None:
        values = np.where(t <= s.stop, values, 0.0)
    return values


def place_sources(ec: ExtendedCompiled, sigma: np.ndarray, positions, trace: int) -> list[Placed]:
    """The trace's sources on the grid; resistive voltage sources add their conductivity
    dz / (R dx dy) (S/m) to ``sigma`` (changed in place) before the coefficients are formed."""
    m = ec.model
    n = np.arange(ec.iterations)
    area = ec.dx * ec.dy
    placed = []
    for s, at in zip(m.sources, positions):
        if at is None:  # a #study case that does not list this source: off
            continue
        node = _node(ec, at[0], at[1], "source", trace)
        wave = m.waveforms[s.waveform]
        if s.kind == "magnetic":
            t = n * ec.dt
            v = _gate(source_waveform(wave, t, ec.dt), t, s)
            scale = ec.dt / (MU0 * ec.dx * ec.dy * ec.dz)
            placed.append(Placed(1 if s.polarisation == "x" else 2, node, v * scale))
            continue
        t = (n + 0.5) * ec.dt
        v = _gate(source_waveform(wave, t, ec.dt), t, s)
        if s.kind == "voltage" and s.resistance == 0:
            th = (n + 1.0) * ec.dt  # the field it sets is that of time (n + 1) dt
            v = _gate(source_waveform(wave, th, ec.dt), th, s)
            placed.append(Placed(0, node, -v / ec.dz, hard=True))
            continue
        if s.kind == "voltage":
            sigma[node] += ec.dz / (s.resistance * area)
            v = v / s.resistance
        placed.append(Placed(0, node, v, hard=False))
    return placed


def trace_positions(m: Model, trace: int):
    """The (x, y) metres of every source and receiver in trace ``trace`` (0-based): the
    #study's, else the first trace's moved by src_step / rx_step (voltage sources stay)."""
    if m.trace_positions is not None:
        return m.trace_positions[trace]
    src = [(s.x + trace * m.src_step[0], s.y + trace * m.src_step[1]) if s.kind != "voltage"
           else (s.x, s.y) for s in m.sources]
    rx = [(r.x + trace * m.rx_step[0], r.y + trace * m.rx_step[1]) for r in m.receivers]
    return src, rx


@dataclass
class PreparedTrace:
    """One trace ready for the time loop: coefficients, placed sources, receiver nodes."""

    coefficients: Coefficients
    sources: list[Placed]
    receivers: list[tuple[int, int]]


def prepare_trace(ec: ExtendedCompiled, trace: int = 0) -> PreparedTrace:
    """Everything of trace ``trace`` (0-based) but the time loop; raises ModelError for a
    source or receiver outside the domain or a waveform that cannot be evaluated."""
    src_pos, rx_pos = trace_positions(ec.model, trace)
    sigma = ec.sigma.copy()
    placed = place_sources(ec, sigma, src_pos, trace)
    co = coefficients(ec, sigma)
    for p in placed:
        if p.field == 0 and not p.hard:  # scaled by the node's cb / (dx dy), as the engines do
            p.values = (co.cb[p.node] * p.values.astype(F32) * F32(1.0 / (ec.dx * ec.dy))).astype(F32)
        else:
            p.values = p.values.astype(F32)
    rx = [_node(ec, x, y, "receiver", trace) for x, y in rx_pos]
    return PreparedTrace(co, placed, rx)


def run_trace(ec: ExtendedCompiled, trace: int = 0) -> np.ndarray:
    """One trace: Ez, Hx, Hy at every receiver, float32 (receivers, 3, iterations)."""
    pt = prepare_trace(ec, trace)
    return _loop(ec, pt.coefficients, pt.sources, pt.receivers)


@dataclass
class _Slab:
    along_x: bool
    e_reg: tuple
    h_reg: tuple
    ce: tuple  # RA-1, RB, RE, RF of the E samples, shaped to broadcast over the region
    ch: tuple
    cb: np.ndarray
    phi_e: np.ndarray
    phi_h: np.ndarray


def _slabs(ec: ExtendedCompiled, cb: np.ndarray) -> list[_Slab]:
    out = []
    for slab in ec.slabs:
        e_sl, h_sl, t_sl, _, reverse = slab_regions(slab.side, slab.thickness, ec.nx, ec.ny)
        along_x = slab.side[0] == "x"
        shape = (slab.thickness, 1) if along_x else (1, slab.thickness)
        parts = [tuple((c[::-1] if reverse else c).astype(F32).reshape(shape) for c in part)
                 for part in (slab.e, slab.h)]
        e_reg = (e_sl, t_sl) if along_x else (t_sl, e_sl)
        h_reg = (h_sl, t_sl) if along_x else (t_sl, h_sl)
        out.append(_Slab(along_x, e_reg, h_reg, parts[0], parts[1], cb[e_reg],
                         np.zeros_like(cb[e_reg]), np.zeros_like(cb[h_reg])))
    return out


def _h_pml(s: _Slab, ez, hx, hy, db, inv_dx, inv_dy) -> None:
    ra1, rb, re, rf = s.ch
    a, b = s.h_reg
    if s.along_x:
        de = (ez[a.start + 1:a.stop + 1, b] - ez[a, b]) * inv_dx
        hy[s.h_reg] += db * (ra1 * de + rb * s.phi_h)
    else:
        de = (ez[a, b.start + 1:b.stop + 1] - ez[a, b]) * inv_dy
        hx[s.h_reg] -= db * (ra1 * de + rb * s.phi_h)
    s.phi_h[...] = re * s.phi_h - rf * de


def _e_pml(s: _Slab, ez, hx, hy, inv_dx, inv_dy) -> None:
    ra1, rb, re, rf = s.ce
    a, b = s.e_reg
    if s.along_x:
        dh = (hy[a, b] - hy[a.start - 1:a.stop - 1, b]) * inv_dx
        ez[s.e_reg] += s.cb * (ra1 * dh + rb * s.phi_e)
    else:
        dh = (hx[a, b] - hx[a, b.start - 1:b.stop - 1]) * inv_dy
        ez[s.e_reg] -= s.cb * (ra1 * dh + rb * s.phi_e)
    s.phi_e[...] = re * s.phi_e - rf * dh


def _loop(ec: ExtendedCompiled, co: Coefficients, placed: list[Placed], rx) -> np.ndarray:
    """The time loop, in gprMax's order: record, H, H-PML, magnetic sources, E (poles part
    A), E-PML, electric sources, poles part B."""
    nx, ny = ec.nx, ec.ny
    ez, hx, hy = (np.zeros((nx + 1, ny + 1), dtype=F32) for _ in range(3))
    dbx, dby, db = F32(ec.dt / (MU0 * ec.dx)), F32(ec.dt / (MU0 * ec.dy)), F32(ec.dt / MU0)
    inv_dx, inv_dy = F32(1.0 / ec.dx), F32(1.0 / ec.dy)
    inner = (slice(1, nx), slice(1, ny))
    ca, cb = co.ca[inner], co.cb[inner]
    cbx, cby = cb * inv_dx, cb * inv_dy
    zt = co.zt[(slice(None),) + inner]
    tz = np.zeros_like(zt)
    slabs = _slabs(ec, co.cb)
    fields = (ez, hx, hy)
    out = np.zeros((len(rx), 3, ec.iterations), dtype=F32)
    for n in range(ec.iterations):
        for k, node in enumerate(rx):
            out[k, :, n] = ez[node], hx[node], hy[node]
        hx[:, :-1] -= dby * (ez[:, 1:] - ez[:, :-1])
        hy[:-1, :] += dbx * (ez[1:, :] - ez[:-1, :])
        for s in slabs:
            _h_pml(s, ez, hx, hy, db, inv_dx, inv_dy)
        for p in placed:
            if p.field:
                fields[p.field][p.node] -= p.values[n]
        ez_in = ez[inner]
        if len(co.eqt):
            phi = sum((co.e0eqt2[p] * tz[p]).real for p in range(len(co.eqt))).astype(F32)
            tz[...] = co.eqt[:, None, None] * tz + zt * ez_in
        curl = cbx * (hy[1:nx, 1:ny] - hy[0:nx - 1, 1:ny]) - cby * (hx[1:nx, 1:ny] - hx[1:nx, 0:ny - 1])
        ez_in[...] = ca * ez_in + curl
        if len(co.eqt):
            ez_in -= cb * phi
        for s in slabs:
            _e_pml(s, ez, hx, hy, inv_dx, inv_dy)
        for p in placed:
            if p.field == 0:
                if p.hard:
                    ez[p.node] = p.values[n]
                else:
                    ez[p.node] -= p.values[n]
        if len(co.eqt):
            tz -= zt * ez[inner]
    return out


def simulate_extended(model: Model, n_traces: int = 1) -> np.ndarray:
    """Every trace of ``model``: float32 (traces, receivers, 3 [Ez, Hx, Hy], iterations)."""
    ec = compile_extended(model)
    if model.trace_positions is not None and n_traces != len(model.trace_positions):
        n_traces = len(model.trace_positions)
    return np.stack([run_trace(ec, k) for k in range(n_traces)])
