"""CFS-PML (first-order recursive integration, gprMax's HORIPML with one CFS term).

kappa = 1, alpha = 0, sigma graded as (rho / T)^4 up to sigma_max = 4 / (eta0 d sqrt(eps_r)),
rho being the depth into the slab (in cells) of the E or H sample and eps_r the mean
relative permittivity of the slab's first cell layer. For each slab the corrections are

    E:  Ez += s cb ((RA - 1) dH + RB Phi_E);   Phi_E = RE Phi_E - RF dH
    H:  Hc += s db ((RA - 1) dE + RB Phi_H);   Phi_H = RE Phi_H - RF dE

with dH, dE the spatial derivatives normal to the slab and s = +1 for x slabs (Hy), -1 for
y slabs (Hx). This module computes the profiles and coefficients; the solvers apply them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import EPS0, ETA0

SIDES = ("x0", "xmax", "y0", "ymax")


@dataclass(frozen=True)
class SlabCoefficients:
    """RA-1, RB, RE, RF for the E samples (index 0 = slab's inner edge) and the H samples.

    Each array is float32 of shape (T,), ordered by depth into the slab.
    """

    side: str
    thickness: int
    e: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    h: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def sigma_max(d: float, eps_r: float, order: int = 4) -> float:
    """Optimal peak PML conductivity (S/m) for cell size d (m) and background eps_r."""
    return 0.8 * (order + 1) / (ETA0 * d * np.sqrt(eps_r))


def _coefficients(sigma: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    tmp = 2.0 * EPS0 + dt * sigma
    ra = (2.0 * EPS0 / tmp).astype(np.float32)
    rb = (2.0 * EPS0 / tmp).astype(np.float32)
    re = ((2.0 * EPS0 - dt * sigma) / tmp).astype(np.float32)
    rf = (2.0 * sigma * dt / tmp).astype(np.float32)
    return (ra - np.float32(1.0), rb, re, rf)


def slab_coefficients(side: str, thickness: int, d: float, eps_r: float, dt: float) -> SlabCoefficients:
    """Coefficients of one slab of ``thickness`` cells of size d (m), time step dt (s)."""
    depth = np.arange(thickness, dtype=np.float64)
    smax = sigma_max(d, eps_r)
    sig_e = (depth / thickness) ** 4 * smax
    sig_h = ((depth + 0.5) / thickness) ** 4 * smax
    return SlabCoefficients(side, thickness, _coefficients(sig_e, dt), _coefficients(sig_h, dt))


def slab_regions(side: str, thickness: int, nx: int, ny: int) -> tuple[slice, slice, slice, slice, bool]:
    """Index ranges of a slab: (E-node slice, H-sample slice) along the normal axis, the
    transverse slice, and whether the depth index runs against the array index (minus side).

    Along the normal: E nodes 1..T (x0/y0) or n-T..n-1 (xmax/ymax); H samples 0..T-1 or n-T..n-1.
    Transverse: 0..n_t-1 (all cells of the other axis).
    """
    n = nx if side[0] == "x" else ny
    nt = ny if side[0] == "x" else nx
    if side.endswith("0"):
        return slice(1, thickness + 1), slice(0, thickness), slice(0, nt), slice(0, nt), True
    return slice(n - thickness, n), slice(n - thickness, n), slice(0, nt), slice(0, nt), False


def oriented(coeffs: tuple[np.ndarray, ...], reverse: bool) -> tuple[np.ndarray, ...]:
    """Coefficient arrays in array-index order (reversed for the minus sides)."""
    return tuple(np.ascontiguousarray(c[::-1]) if reverse else c for c in coeffs)
