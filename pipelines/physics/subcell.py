"""Sub-cell geometry: objects thinner than a cell, represented by area-averaged materials.

A cell cut by interfaces takes the area-weighted mean of the permittivities and
conductivities of what it holds (docs/design.md section 4, "Thin walls"). In the 2-D TMz
mode Ez points along the cylinder axis, tangential to every interface of a pipe, and for a
field tangential to layers the arithmetic mean of the permittivities is the exact effective
medium (the layers are capacitors in parallel); so a wall of a fraction of a cell keeps its
polarisability instead of vanishing or growing to a whole cell.

Shapes are painted in order on a supersampled copy of the cells (``n_sub`` x ``n_sub``
points per cell, a later shape overriding an earlier one, as in gprMax); each cell's
material fractions are the share of its points. A perfect conductor cannot be averaged: a
cell at least half covered by PEC is PEC (the engine then makes its corner nodes PEC, as for
gprMax's cylinders); the rest of such a cell is ignored. Debye poles mix with the same weights
(the susceptibilities add), grouped by relaxation time.

Lengths in metres; fraction arrays have shape (n_cells_x, n_cells_y) of the covered box.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .model import DebyePole, Material, MaterialMap, ModelError

#: A shape: points (x, y) in metres (equal-shape arrays) -> bool array, True inside.
Region = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: Digits kept of a mixed eps_r and sigma: cells that agree to them share one material.
EPS_DECIMALS = 4
SIGMA_DECIMALS = 6
#: Cell rows supersampled at once (bounds the memory of cell_fractions).
ROWS_PER_CHUNK = 32


def disc(cx: float, cy: float, radius: float) -> Region:
    """The disc of ``radius`` (m) centred at (cx, cy)."""
    if not radius >= 0:
        raise ModelError(f"disc radius must be non-negative (got {radius})")
    return lambda x, y: (x - cx) ** 2 + (y - cy) ** 2 <= radius * radius


def disc_below(cx: float, cy: float, radius: float, level: float) -> Region:
    """The part of the disc at (cx, cy) below the horizontal line y = ``level`` (m): a
    partly filled bore whose free surface lies at ``level``."""
    inside = disc(cx, cy, radius)
    return lambda x, y: inside(x, y) & (y <= level)


@dataclass(frozen=True)
class Paint:
    """One shape of one material, painted over what came before."""

    region: Region
    material: Material


def cell_fractions(paints: list[Paint], background: Material, i0: int, j0: int, ni: int,
                   nj: int, dx: float, dy: float, n_sub: int = 8) -> tuple[list[Material], np.ndarray]:
    """Material fractions of cells (i0 .. i0+ni-1) x (j0 .. j0+nj-1) of a grid of cell dx x dy.

    Returns the distinct materials (``background`` first, then in paint order) and their
    fractions, float64 of shape (n_materials, ni, nj), summing to 1 in every cell."""
    if n_sub < 1 or ni < 1 or nj < 1:
        raise ModelError(f"cell_fractions needs n_sub, ni, nj >= 1 (got {n_sub}, {ni}, {nj})")
    materials = [background]
    for p in paints:
        if p.material not in materials:
            materials.append(p.material)
    offs = (np.arange(n_sub) + 0.5) / n_sub
    ys = (j0 + (np.arange(nj)[:, None] + offs[None, :]).ravel()) * dy
    counts = np.zeros((len(materials), ni, nj), dtype=np.int32)
    for a in range(0, ni, ROWS_PER_CHUNK):  # bounded memory: a chunk of rows at a time
        rows = min(ROWS_PER_CHUNK, ni - a)
        xs = (i0 + a + (np.arange(rows)[:, None] + offs[None, :]).ravel()) * dx
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        label = np.zeros(X.shape, dtype=np.int16)
        for p in paints:
            label[p.region(X, Y)] = materials.index(p.material)
        blocks = label.reshape(rows, n_sub, nj, n_sub)
        for k in range(len(materials)):
            counts[k, a:a + rows] = (blocks == k).sum(axis=(1, 3))
    return materials, counts / float(n_sub * n_sub)


def mix(materials: list[Material], weights: np.ndarray, name: str) -> Material:
    """The area-weighted mixture of non-PEC ``materials`` (weights sum to 1)."""
    eps = float(sum(w * m.eps_r for m, w in zip(materials, weights)))
    sigma = float(sum(w * m.sigma for m, w in zip(materials, weights)))
    poles: dict[float, float] = {}
    for m, w in zip(materials, weights):
        for p in m.poles:
            poles[p.tau] = poles.get(p.tau, 0.0) + w * p.delta_eps
    return Material(name, round(eps, EPS_DECIMALS), round(sigma, SIGMA_DECIMALS),
                    tuple(DebyePole(round(d, EPS_DECIMALS), t) for t, d in sorted(poles.items()) if d > 0))


def averaged_map(paints: list[Paint], background: Material, box: tuple[int, int, int, int],
                 dx: float, dy: float, n_sub: int = 8,
                 prefix: str = "mix") -> tuple[MaterialMap, dict[str, Material]]:
    """A :class:`MaterialMap` over the cell box (i0, j0, ni, nj) holding the paints averaged
    per cell (module docstring), and the user materials it needs, by name.

    Uncut cells keep their pure material (its own name); cut cells get mixtures named
    ``{prefix}{k}``, one per distinct (eps_r, sigma, poles) to ``EPS_DECIMALS`` /
    ``SIGMA_DECIMALS`` digits."""
    _, _, ni, nj = box
    return averaged_map_over(paints, [background], np.zeros((ni, nj), dtype=np.int32), box, dx, dy,
                             n_sub, prefix, keep_background=False)


def averaged_map_over(paints: list[Paint], backgrounds: list[Material], background_index: np.ndarray,
                      box: tuple[int, int, int, int], dx: float, dy: float, n_sub: int = 8,
                      prefix: str = "mix", keep_background: bool = True) -> tuple[MaterialMap, dict[str, Material]]:
    """:func:`averaged_map` over a background that varies from cell to cell (a rasterised scene):
    cell (i, j) of the box holds ``backgrounds[background_index[i, j]]`` (int array of shape
    (ni, nj)) under the paints, and a cut cell mixes its own background. ``keep_background``:
    the cells no paint touches get index -1 (left as they are, their smoothing included)."""
    i0, j0, ni, nj = box
    if background_index.shape != (ni, nj):
        raise ModelError(f"background_index has shape {background_index.shape}, the box {(ni, nj)}")
    mats, frac, untouched = _fractions_over(paints, backgrounds, background_index, box, dx, dy, n_sub)
    names, out, index = _assign(mats, frac, prefix)
    if keep_background:
        index[untouched] = -1
    return (MaterialMap(i0 * dx, j0 * dy, (i0 + ni) * dx, (j0 + nj) * dy, index, tuple(names)), out)


def _fractions_over(paints: list[Paint], backgrounds: list[Material], background_index: np.ndarray,
                    box: tuple[int, int, int, int], dx: float, dy: float,
                    n_sub: int) -> tuple[list[Material], np.ndarray, np.ndarray]:
    """The distinct materials (backgrounds first, then the paints' in order), their fractions
    (n_materials, ni, nj) and the cells no paint touches (bool (ni, nj))."""
    i0, j0, ni, nj = box
    pmats, pfrac = cell_fractions(paints, _UNDER, i0, j0, ni, nj, dx, dy, n_sub)
    mats: list[Material] = []
    for m in list(backgrounds) + pmats[1:]:
        if m not in mats:
            mats.append(m)
    frac = np.zeros((len(mats), ni, nj))
    for b, m in enumerate(backgrounds):
        frac[mats.index(m)] += np.where(background_index == b, pfrac[0], 0.0)
    for k, m in enumerate(pmats[1:], start=1):
        frac[mats.index(m)] += pfrac[k]
    return mats, frac, pfrac[0] >= 1.0


#: What lies under the paints, while their fractions are counted (never a real material).
_UNDER = Material("__under_the_paints__", 1.0, 0.0)


def _assign(mats: list[Material], frac: np.ndarray, prefix: str) -> tuple[list[str], dict[str, Material], np.ndarray]:
    """Each cell's material from its fractions (module docstring): the map's material names,
    the user materials by name, and the index array (ni, nj)."""
    pec = np.array([m.pec for m in mats])
    ni, nj = frac.shape[1:]
    pec_frac = frac[pec].sum(axis=0) if pec.any() else np.zeros((ni, nj))
    names: list[str] = []
    lookup: dict[tuple, int] = {}
    out: dict[str, Material] = {}
    index = np.empty((ni, nj), dtype=np.int32)

    def add(m: Material) -> int:
        key = (m.pec, m.eps_r, m.sigma, m.poles)
        if key not in lookup:
            lookup[key] = len(names)
            names.append(m.name)
            if m.name not in ("pec", "free_space"):
                out[m.name] = m
        return lookup[key]

    dielectric = [k for k, m in enumerate(mats) if not m.pec]
    pure = {k: add(mats[k]) for k in dielectric}
    pec_id = add(next(m for m in mats if m.pec)) if pec.any() else -1
    w = frac[dielectric]
    total = w.sum(axis=0)
    w = w / np.where(total > 0, total, 1.0)
    top = w.argmax(axis=0)
    index[:] = np.array([pure[k] for k in dielectric], dtype=np.int32)[top]
    cut = (w.max(axis=0) < 1.0 - 1e-12) & (pec_frac < 0.5)
    for i, j in zip(*np.nonzero(cut)):
        hit = np.flatnonzero(w[:, i, j] > 1e-12)
        m = mix([mats[dielectric[k]] for k in hit], w[hit, i, j], f"{prefix}{len(names)}")
        index[i, j] = add(m)
    if pec.any():
        index[pec_frac >= 0.5] = pec_id
    return names, out, index
