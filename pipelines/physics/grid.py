"""Discretise a :class:`Model` onto the Yee grid: cells, Ez nodes and update coefficients.

Conventions (gprMax 4.0.1, 2-D TMz): the domain has nx x ny cells of size dx x dy (metres);
Ez lives on the (nx+1) x (ny+1) cell corners, node (i, j) at (i dx, j dy); Hx at
(i dx, (j+1/2) dy) and Hy at ((i+1/2) dx, j dy), stored in (nx+1) x (ny+1) arrays too.

Rasterisation: coordinates snap to the nearest node (halves round down), and a cell (i, j)
belongs to an object when its centre ((i+1/2) dx, (j+1/2) dy) lies inside the snapped
object; objects are painted in order. An object is *rigid* when its material is PEC
or dispersive, or when smoothing is off for it. Each Ez node looks at its four cells: if any
of them is still rigid it keeps the material that the last rigid cell built around it wrote
(objects in order, cells x-major within an object; gprMax keeps that value even when a later
smoothed object has overwritten the writing cell); otherwise it
takes the arithmetic mean of eps_r and sigma of the four cells ("dielectric smoothing").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cells import round_half_down
from .constants import C0, EPS0, MU0
from .model import (Box, Cylinder, DebyePole, Mask, MaterialMap, Material, Model, ModelError,
                    NodeLine, Sector, Triangle, FREE_SPACE)


def cfl_time_step(dx: float, dy: float) -> float:
    """Largest stable time step (s) of the 2-D Yee scheme: 1 / (c sqrt(1/dx^2 + 1/dy^2))."""
    return 1.0 / (C0 * math.sqrt(1.0 / dx**2 + 1.0 / dy**2))


def iteration_count(time_window: float, dt: float) -> int:
    """Number of iterations gprMax runs for a time window: ceil(T / dt) + 1."""
    return int(math.ceil(time_window / dt)) + 1


@dataclass
class CellMap:
    """Rasterised geometry.

    material: int (nx, ny), index into ``materials``.
    rigid: bool (nx, ny), cells that force their corner nodes (no smoothing).
    rigid_node: int (nx+1, ny+1), material of the last rigid cell built around each node
    (-1 where none was); gprMax builds objects in order and cells x-major within one.
    """

    materials: list[Material]
    material: np.ndarray
    rigid: np.ndarray
    rigid_node: np.ndarray


def rasterise(model: Model) -> CellMap:
    """Paint the model's objects onto its cells, in order, starting from free space."""
    nx, ny = model.shape
    dx, dy = model.cell
    materials: list[Material] = [FREE_SPACE]
    index_of = {FREE_SPACE.name: 0}

    def mat_index(name: str) -> int:
        if name not in index_of:
            index_of[name] = len(materials)
            materials.append(model.material(name))
        return index_of[name]

    material = np.zeros((nx, ny), dtype=np.int32)
    rigid = np.zeros((nx, ny), dtype=bool)
    rigid_node = np.full((nx + 1, ny + 1), -1, dtype=np.int32)

    def write_corners(sel: np.ndarray, values: np.ndarray) -> None:
        # A rigid cell sets its four corner nodes; within an object the x-major last cell
        # touching a node wins, i.e. cell (a, b) over (a, b-1) over (a-1, b) over (a-1, b-1).
        for di, dj in ((1, 1), (1, 0), (0, 1), (0, 0)):
            view = rigid_node[di:nx + di, dj:ny + dj]
            view[sel] = values[sel]
    xc = (np.arange(nx) + 0.5) * dx
    yc = (np.arange(ny) + 0.5) * dy

    for obj in model.geometry:
        if isinstance(obj, MaterialMap):
            i0, i1 = round_half_down(obj.x0 / dx), round_half_down(obj.x1 / dx)
            j0, j1 = round_half_down(obj.y0 / dy), round_half_down(obj.y1 / dy)
            if obj.index.shape != (i1 - i0, j1 - j0):
                raise ModelError(f"material map over cells {i0}:{i1} x {j0}:{j1} has index "
                                 f"shape {obj.index.shape}")
            ids = np.array([mat_index(n) for n in obj.materials], dtype=np.int32)
            sel = obj.index >= 0
            region = (slice(i0, i1), slice(j0, j1))
            sub_mat, sub_rigid = material[region], rigid[region]
            sub_mat[sel] = ids[obj.index[sel]]
            rig = np.array([_is_rigid(materials[k], obj.smoothing) for k in ids])
            sub_rigid[sel] = rig[obj.index[sel]]
            full_sel = np.zeros((nx, ny), dtype=bool)
            full_sel[region] = sel & sub_rigid
            write_corners(full_sel, material)
            continue
        if isinstance(obj, NodeLine):
            continue  # Ez nodes, forced after smoothing (solver_extended)
        sel = _cells_of(obj, nx, ny, dx, dy, xc, yc)
        k = mat_index(obj.material)
        material[sel] = k
        rigid[sel] = _is_rigid(materials[k], obj.smoothing)
        if rigid[sel].any():
            write_corners(sel, material)
    return CellMap(materials, material, rigid, rigid_node)


def _cells_of(obj, nx: int, ny: int, dx: float, dy: float, xc: np.ndarray,
              yc: np.ndarray) -> np.ndarray:
    """Boolean (nx, ny): the cells a Box, Cylinder, Mask, Triangle or Sector covers
    (cell centres xc, yc in metres)."""
    if isinstance(obj, Box):
        i0, i1 = round_half_down(obj.x0 / dx), round_half_down(obj.x1 / dx)
        j0, j1 = round_half_down(obj.y0 / dy), round_half_down(obj.y1 / dy)
        sel = np.zeros((nx, ny), dtype=bool)
        sel[max(i0, 0):max(i1, 0), max(j0, 0):max(j1, 0)] = True
    elif isinstance(obj, Cylinder):
        cx = round_half_down(obj.cx / dx) * dx  # gprMax snaps the axis to a node
        cy = round_half_down(obj.cy / dy) * dy
        sel = ((xc[:, None] - cx) ** 2 + (yc[None, :] - cy) ** 2) <= obj.radius**2
    elif isinstance(obj, Mask):
        if obj.cells.shape != (nx, ny):
            raise ModelError(f"mask of shape {obj.cells.shape} does not match the grid {(nx, ny)}")
        sel = obj.cells.astype(bool)
    elif isinstance(obj, (Triangle, Sector)):
        from .shapes import shape_cells
        sel = shape_cells(obj, xc, yc, dx, dy)
    else:
        raise ModelError(f"unsupported geometry object {type(obj).__name__}")
    return sel


def _is_rigid(m: Material, smoothing: bool) -> bool:
    return m.pec or m.dispersive or not smoothing


@dataclass
class NodeMaterials:
    """Material properties on the (nx+1, ny+1) Ez nodes (float64).

    eps_r (eps_inf for Debye nodes), sigma (S/m), pec (bool); delta (P, nx+1, ny+1) and
    tau (P,) seconds: the Debye poles, grouped by relaxation time across the grid.
    """

    eps_r: np.ndarray
    sigma: np.ndarray
    pec: np.ndarray
    delta: np.ndarray
    tau: np.ndarray


def node_materials(cells: CellMap) -> NodeMaterials:
    """Apply the smoothing rule of the module docstring to every interior Ez node."""
    nx, ny = cells.material.shape
    mats = cells.materials
    m_eps = np.array([m.eps_r for m in mats])
    m_sig = np.array([m.sigma for m in mats])
    m_pec = np.array([m.pec for m in mats])
    taus = sorted({p.tau for m in mats for p in m.poles if isinstance(p, DebyePole)})
    m_delta = np.zeros((len(taus), len(mats)))
    for k, m in enumerate(mats):
        for p in m.poles:
            if not isinstance(p, DebyePole):
                continue  # Lorentz / Drude: solver_extended
            m_delta[taus.index(p.tau), k] += p.delta_eps

    # The four cells around interior node (i, j), i in 1..nx-1, j in 1..ny-1.
    quads = [(slice(0, nx - 1), slice(0, ny - 1)), (slice(1, nx), slice(0, ny - 1)),
             (slice(0, nx - 1), slice(1, ny)), (slice(1, nx), slice(1, ny))]
    q_mat = np.stack([cells.material[q] for q in quads])  # (4, nx-1, ny-1)
    q_rigid = np.stack([cells.rigid[q] for q in quads])

    eps = m_eps[q_mat].mean(axis=0)
    sig = m_sig[q_mat].mean(axis=0)
    any_rigid = q_rigid.any(axis=0)
    winner = cells.rigid_node[1:nx, 1:ny]
    eps = np.where(any_rigid, m_eps[winner], eps)
    sig = np.where(any_rigid, m_sig[winner], sig)
    node_id = np.where(any_rigid, winner, -1)

    shape = (nx + 1, ny + 1)
    out = NodeMaterials(np.ones(shape), np.zeros(shape), np.zeros(shape, dtype=bool),
                        np.zeros((len(taus),) + shape), np.array(taus, dtype=np.float64))
    inner = (slice(1, nx), slice(1, ny))
    out.eps_r[inner] = eps
    out.sigma[inner] = sig
    rigid_ids = np.clip(node_id, 0, None)
    out.pec[inner] = np.where(any_rigid, m_pec[rigid_ids], False)
    for p in range(len(taus)):
        out.delta[p][inner] = np.where(any_rigid, m_delta[p][rigid_ids], 0.0)
    return out


@dataclass
class UpdateCoefficients:
    """float32 coefficients of the Ez update on the (nx+1, ny+1) nodes, and scalars for H.

    Ez_new = ca Ez + cbx (Hy[i]-Hy[i-1]) - cby (Hx[j]-Hx[j-1]) - cb phi, where cb = 1 / EA
    (also the source and PML factor), cbx = cb / dx, cby = cb / dy. H updates use
    dbx = dt / (mu0 dx), dby = dt / (mu0 dy) (non-magnetic media), db = dt / mu0.
    Debye: per pole p, e0eqt2[p] (P,), eqt[p] (P,), zt[p] (P, nx+1, ny+1) on the nodes.
    """

    ca: np.ndarray
    cb: np.ndarray
    cbx: np.ndarray
    cby: np.ndarray
    dbx: float
    dby: float
    db: float
    e0eqt2: np.ndarray
    eqt: np.ndarray
    zt: np.ndarray

    @property
    def dispersive(self) -> bool:
        return self.eqt.size > 0 and bool(np.any(self.zt != 0))


def update_coefficients(nodes: NodeMaterials, dx: float, dy: float, dt: float) -> UpdateCoefficients:
    """The Ez/H update coefficients of gprMax 4.0.1, in float64 then rounded to float32.

    cbx and cby are the float32 products cb * float32(1 / dx) (and dy), within one rounding
    of gprMax's float32(cb / dx), so that the native kernel can form them from cb on the
    fly (one coefficient array fewer to stream) with the very values the torch solver uses."""
    q = -1.0 / nodes.tau  # (P,)
    eqt = np.exp(q * dt)
    e0eqt2 = EPS0 * np.exp(q * dt / 2)
    zt = nodes.delta * (np.expm1(q * dt) / dt)[:, None, None]  # -(w/q) = delta
    zt2_sum = (nodes.delta * np.expm1(q * dt / 2)[:, None, None]).sum(axis=0)
    ea = EPS0 * nodes.eps_r / dt + 0.5 * nodes.sigma - (EPS0 / dt) * zt2_sum
    eb = EPS0 * nodes.eps_r / dt - 0.5 * nodes.sigma - (EPS0 / dt) * zt2_sum
    ca = np.where(nodes.pec, 0.0, eb / ea)
    cb = np.where(nodes.pec, 0.0, 1.0 / ea)
    f32 = np.float32
    return UpdateCoefficients(
        ca=ca.astype(f32), cb=cb.astype(f32), cbx=cb.astype(f32) * f32(1.0 / dx),
        cby=cb.astype(f32) * f32(1.0 / dy),
        dbx=float(f32(dt / (MU0 * dx))), dby=float(f32(dt / (MU0 * dy))), db=float(f32(dt / MU0)),
        e0eqt2=e0eqt2.astype(f32), eqt=eqt.astype(f32),
        zt=np.where(nodes.pec[None], 0.0, zt).astype(f32),
    )


def pml_average_eps(cells: CellMap, side: str, thickness: int) -> float:
    """Mean eps_r of the cells in the PML slab's first (least absorbing) layer."""
    m_eps = np.array([m.eps_r for m in cells.materials])
    nx, ny = cells.material.shape
    layer = {"x0": cells.material[thickness - 1, :], "xmax": cells.material[nx - thickness, :],
             "y0": cells.material[:, thickness - 1], "ymax": cells.material[:, ny - thickness]}[side]
    return float(m_eps[layer].mean())
