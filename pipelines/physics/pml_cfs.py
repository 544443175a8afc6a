"""The PML slabs of a model: gprMax's default CFS term, or the term of ``#pml_cfs``.

One CFS term stretches the normal derivative by 1 / s with
s = kappa + sigma / (alpha + j omega eps0) (kappa dimensionless, sigma and alpha in S/m).
Discretised by the bilinear transform j omega -> (2 / dt)(1 - z^-1) / (1 + z^-1), 1 / s
is a0 - a1 z^-1 over 1 - RE z^-1 with

    D  = 2 eps0 kappa + (kappa alpha + sigma) dt
    a0 = (2 eps0 + alpha dt) / D,   a1 = (2 eps0 - alpha dt) / D
    RE = (2 eps0 kappa - (kappa alpha + sigma) dt) / D

which is the recursive integration of pipelines.physics.pml with RA = RB = a0 and
RF = (a1 - a0 RE) / a0; for kappa = 1 and alpha = 0 these are exactly its coefficients
(the default term, which keeps :func:`pipelines.physics.pml.slab_coefficients`).
Each parameter is graded over the slab from its minimum at the inner edge to its maximum
at the outer wall (``forward``; ``reverse`` swaps them) as (depth / T)^order, the order
being 0 (constant: the maximum throughout) to 6 (sextic).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .constants import EPS0, ETA0
from .grid import CellMap, pml_average_eps
from .model import Model, PmlCfs
from .pml import SIDES, SlabCoefficients, slab_coefficients

ORDERS = {"constant": 0, "linear": 1, "quadratic": 2, "cubic": 3, "quartic": 4, "quintic": 5,
          "sextic": 6}


def profile(part: tuple, depth: np.ndarray, thickness: int, top: Optional[float] = None) -> np.ndarray:
    """One parameter graded over the slab: depth in cells (0 = inner edge)."""
    scaling, direction, lo, hi = part
    hi = top if hi is None else hi
    order = ORDERS[scaling]
    if order == 0:
        return np.full_like(depth, hi, dtype=np.float64)
    r = depth / thickness
    if direction == "reverse":
        r = 1.0 - r
    return lo + (hi - lo) * r**order


def cfs_coefficients(alpha: np.ndarray, kappa: np.ndarray, sigma: np.ndarray,
                     dt: float) -> tuple[np.ndarray, ...]:
    """(RA - 1, RB, RE, RF) float32 for the given profiles (S/m, -, S/m) and dt (s)."""
    d = 2 * EPS0 * kappa + (kappa * alpha + sigma) * dt
    a0 = (2 * EPS0 + alpha * dt) / d
    a1 = (2 * EPS0 - alpha * dt) / d
    re = (2 * EPS0 * kappa - (kappa * alpha + sigma) * dt) / d
    rf = (a1 - a0 * re) / a0
    f32 = np.float32
    return (a0.astype(f32) - f32(1.0), a0.astype(f32), re.astype(f32), rf.astype(f32))


def cfs_slab(side: str, thickness: int, d: float, eps_r: float, dt: float,
             cfs: PmlCfs) -> SlabCoefficients:
    """A slab of ``thickness`` cells of size d (m) with one CFS term."""
    order = ORDERS[cfs.sigma[0]]
    top = 0.8 * (order + 1) / (ETA0 * d * np.sqrt(eps_r))  # gprMax's optimum for that order
    parts = []
    for depth in (np.arange(thickness, dtype=np.float64),
                  np.arange(thickness, dtype=np.float64) + 0.5):
        parts.append(cfs_coefficients(profile(cfs.alpha, depth, thickness),
                                      profile(cfs.kappa, depth, thickness),
                                      profile(cfs.sigma, depth, thickness, top), dt))
    return SlabCoefficients(side, thickness, parts[0], parts[1])


def model_slabs(model: Model, cells: CellMap, dt: float) -> list[SlabCoefficients]:
    """The four slabs (x0, xmax, y0, ymax) for time step dt (s)."""
    dx, dy = model.cell
    out = []
    for side in SIDES:
        d = dx if side[0] == "x" else dy
        eps = pml_average_eps(cells, side, model.pml_cells)
        if model.pml_cfs:
            out.append(cfs_slab(side, model.pml_cells, d, eps, dt, model.pml_cfs[0]))
        else:
            out.append(slab_coefficients(side, model.pml_cells, d, eps, dt))
    return out
