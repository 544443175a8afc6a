"""Peplinski soil mixing model, as gprMax 4 turns it into Debye materials.

The semi-empirical model of Peplinski, Ulaby and Dobson (IEEE TGRS 33(3), 1995,
doi:10.1109/36.387598) gives the permittivity and conductivity of a moist soil from
its texture (sand and clay mass fractions), its densities and its volumetric water
content. gprMax's ``#soil_peplinski`` approximates it with one single-pole Debye
material per water fraction; the formulas are restated in docs/design.md section 4:

* water: Debye with eps_inf_w = 4.9, eps_s_w and tau_w of fresh water at 25 degC
  (eps_s_w = 78.23890625, tau_w = 5.089e-11 / (2 pi) s = 8.0994e-12 s);
* its real permittivity eps_w' is taken at f = 1.3 GHz;
* the mixture's real permittivity uses the 1.4-18 GHz power law (alpha = 0.65) with the
  linear correction 1.15 eps' - 0.68 to the 0.3-1.3 GHz band;
* the relaxing part of the mixture is mv^(beta2/alpha) (eps_s_w - eps_inf_w), so
  eps_inf = eps' - mv^(beta2/alpha) (eps_s_w - eps_inf_w) and delta_eps = eps' - eps_inf;
* the static conductivity is mv^(beta2/alpha) sigma_f (rho_s - rho_b) / (rho_s mv) S/m
  with sigma_f from the 0.3-1.3 GHz regression.

Every material relaxes with the water's tau_w.

Units: densities in g/cm^3, fractions dimensionless (0..1), conductivity in S/m,
relaxation time in s.
"""

from __future__ import annotations

import math
from typing import Union

import numpy as np

from pipelines.physics.model import DebyePole, Material, ModelError

# Fresh water (zero salinity) at 25 degC, the state gprMax 4 uses for soils. The static
# permittivity and the relaxation time come from the temperature polynomials of
# Klein & Swift (doi:10.1109/JOE.1977.1145319) evaluated at T = 25 degC.
EPS_INF_WATER = 4.9
EPS_S_WATER = 78.23890625
TAU_WATER = 5.089e-11 / (2.0 * math.pi)  # s, = 8.0994e-12 s

#: Frequency (Hz) at which the water's real permittivity enters the mixing law.
MIXING_FREQUENCY = 1.3e9
#: Empirical shape exponent of the Peplinski mixing law.
ALPHA = 0.65
#: Largest density (g/cm^3) accepted for the soil and its sand particles: no mineral is
#: denser than ~22.6 (osmium), and far larger values overflow the mixing law.
MAX_DENSITY = 30.0
#: Largest number of Peplinski materials one soil may be binned into.
MAX_SOIL_MATERIALS = 10_000

ArrayLike = Union[float, np.ndarray]


def _water_real_permittivity(frequency: float = MIXING_FREQUENCY) -> float:
    """Real part of the water's Debye permittivity at ``frequency`` (Hz)."""
    wt = 2.0 * math.pi * frequency * TAU_WATER
    return EPS_INF_WATER + (EPS_S_WATER - EPS_INF_WATER) / (1.0 + wt * wt)


def _libm_power(base: np.ndarray, exponent: float) -> np.ndarray:
    """``base ** exponent`` element by element through the C library's ``pow`` (``math.pow``).

    numpy's own float64 power takes a SIMD routine where the CPU has AVX-512 and the C
    library's ``pow`` where it has not; the two differ in the last bit for some inputs, which
    moved scene line lengths and ground-truth times between machines (docs/robustness.md,
    "The same numbers on every CPU"). ``base``: float64, any shape; returns float64 of its shape.
    """
    flat = [math.pow(float(b), exponent) for b in base.ravel()]
    return np.array(flat, dtype=np.float64).reshape(base.shape)


def _check_finite(**values: float) -> None:
    for key, value in values.items():
        try:
            ok = math.isfinite(float(value))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ModelError(f"Peplinski soil: {key} must be a finite number (got {value!r})")


def _check_soil(sand: float, clay: float, bulk_density: float, sand_density: float) -> None:
    """Raise ModelError naming the first soil parameter that makes no physical sense."""
    _check_finite(sand=sand, clay=clay, bulk_density=bulk_density, sand_density=sand_density)
    if not 0.0 <= sand <= 1.0:
        raise ModelError(f"Peplinski soil: sand fraction must lie in [0, 1] (got {sand})")
    if not 0.0 <= clay <= 1.0:
        raise ModelError(f"Peplinski soil: clay fraction must lie in [0, 1] (got {clay})")
    if sand + clay > 1.0 + 1e-12:
        raise ModelError(f"Peplinski soil: sand + clay fractions must not exceed 1 (got {sand} + {clay})")
    if not 0.0 < bulk_density <= MAX_DENSITY:
        raise ModelError(f"Peplinski soil: bulk_density must lie in (0, {MAX_DENSITY:g}] g/cm3 "
                         f"(got {bulk_density})")
    if not 0.0 < sand_density <= MAX_DENSITY:
        raise ModelError(f"Peplinski soil: sand_density must lie in (0, {MAX_DENSITY:g}] g/cm3 "
                         f"(got {sand_density})")
    if bulk_density >= sand_density:
        # rho_b = (1 - porosity) rho_s, so a soil with pores needs rho_b < rho_s; at or above it
        # the conductivity formula turns zero or negative.
        raise ModelError(
            f"Peplinski soil: bulk_density ({bulk_density}) must be below sand_density "
            f"({sand_density}) g/cm3 (the soil needs a positive porosity)"
        )


def peplinski_at(sand: float, clay: float, bulk_density: float, sand_density: float,
                 mv: ArrayLike) -> tuple[ArrayLike, ArrayLike, ArrayLike]:
    """Debye parameters of a Peplinski soil at volumetric water fraction(s) ``mv``.

    Args:
        sand: sand mass fraction S, 0..1.
        clay: clay mass fraction C, 0..1 (S + C <= 1).
        bulk_density: soil bulk density rho_b in g/cm^3 (0 < rho_b < rho_s).
        sand_density: density of the sand particles rho_s in g/cm^3.
        mv: volumetric water fraction(s), each in (0, 1); a scalar or any numpy array.

    Returns:
        ``(eps_inf, delta_eps, sigma)``: the permittivity at infinite frequency
        (dimensionless), the Debye step (dimensionless, relaxation time ``TAU_WATER``) and
        the static conductivity in S/m. Floats for a scalar ``mv``, else arrays of its shape.

    Raises:
        ModelError: naming the parameter that is out of range.

    Peplinski's model assumes mv does not exceed the porosity 1 - rho_b / rho_s; like
    gprMax this function does not enforce that.
    """
    _check_soil(sand, clay, bulk_density, sand_density)
    m = np.asarray(mv, dtype=np.float64)
    if not np.all(np.isfinite(m)) or np.any(m <= 0.0) or np.any(m >= 1.0):
        raise ModelError(f"Peplinski soil: water fraction mv must lie in (0, 1) (got {mv!r})")

    eps_sand = (1.01 + 0.44 * sand_density) ** 2 - 0.062
    beta1 = 1.2748 - 0.519 * sand - 0.152 * clay
    beta2 = 1.33797 - 0.603 * sand - 0.166 * clay
    sigma_f = 0.0467 + 0.2204 * bulk_density - 0.411 * sand + 0.6614 * clay  # 0.3-1.3 GHz

    eps_w = _water_real_permittivity()
    # Power-law mixture (1.4-18 GHz form), then the linear shift to 0.3-1.3 GHz.
    base = 1.0 + (bulk_density / sand_density) * (eps_sand ** ALPHA - 1.0)
    eps_real = _libm_power(base + _libm_power(m, beta1) * eps_w ** ALPHA - m, 1.0 / ALPHA)
    eps_real = 1.15 * eps_real - 0.68
    # Part of the mixture that relaxes like free water.
    water_weight = _libm_power(m, beta2 / ALPHA)
    eps_inf = eps_real - water_weight * (EPS_S_WATER - EPS_INF_WATER)
    delta_eps = eps_real - eps_inf
    sigma = water_weight * sigma_f * (sand_density - bulk_density) / (sand_density * m)

    if m.ndim == 0:
        return float(eps_inf), float(delta_eps), float(sigma)
    return eps_inf, delta_eps, sigma


def water_fraction_bins(mv_lo: float, mv_hi: float, n: int) -> np.ndarray:
    """Water fractions at the midpoints of ``n`` equal bins of ``[mv_lo, mv_hi]``.

    This is gprMax 4's rule (the end points themselves are never used unless
    ``mv_lo == mv_hi``, when all n values equal mv_lo). Returns float64 of shape (n,).
    """
    _check_finite(mv_lo=mv_lo, mv_hi=mv_hi)
    try:
        whole = not isinstance(n, bool) and int(n) == n
    except (TypeError, ValueError, OverflowError):
        whole = False
    if not whole or not 1 <= n <= MAX_SOIL_MATERIALS:
        raise ModelError(f"Peplinski soil: number of materials n must be an integer in "
                         f"[1, {MAX_SOIL_MATERIALS:,}] (got {n!r})")
    n = int(n)
    if mv_lo < 0.0 or mv_lo >= 1.0:
        raise ModelError(f"Peplinski soil: mv_lo must lie in [0, 1) (got {mv_lo})")
    if mv_hi <= 0.0 or mv_hi >= 1.0:
        raise ModelError(f"Peplinski soil: mv_hi must lie in (0, 1) (got {mv_hi})")
    if mv_lo > mv_hi:
        raise ModelError(f"Peplinski soil: mv_lo ({mv_lo}) must not exceed mv_hi ({mv_hi})")
    edges = np.linspace(mv_lo, mv_hi, n + 1)
    return 0.5 * (edges[:-1] + edges[1:])


def peplinski_materials(name: str, sand: float, clay: float, bulk_density: float,
                        sand_density: float, mv_lo: float, mv_hi: float, n: int) -> list[Material]:
    """The ``n`` Debye materials gprMax 4 makes for a ``#soil_peplinski`` soil.

    Args:
        name: soil name; material k is called ``f"{name}_{k}"``, k = 0 .. n-1, driest first.
            (gprMax itself names them by their rounded properties; the order is the same.)
        sand, clay: sand and clay mass fractions, 0..1, sand + clay <= 1.
        bulk_density: bulk density rho_b in g/cm^3, 0 < rho_b < sand_density.
        sand_density: sand particle density rho_s in g/cm^3.
        mv_lo, mv_hi: volumetric water fraction range, 0 <= mv_lo <= mv_hi < 1 and mv_hi > 0
            (gprMax accepts a lower limit of 0; the midpoints are then still > 0).
        n: number of materials (>= 1). Material k sits at the midpoint of the k-th of n equal
            bins of [mv_lo, mv_hi]; n = 1 gives the single midpoint (gprMax's #fractal_box
            refuses n = 1 for a mixing model, but the soil rule itself is well defined).

    Returns:
        A list of n :class:`Material` with ``eps_r`` = eps_inf, ``sigma`` = static
        conductivity (S/m) and one :class:`DebyePole` (delta_eps, ``TAU_WATER`` s).

    Raises:
        ModelError: naming the offending parameter.
    """
    if not isinstance(name, str) or not name:
        raise ModelError(f"Peplinski soil: name must be a non-empty string (got {name!r})")
    mvs = water_fraction_bins(mv_lo, mv_hi, n)
    eps_inf, delta_eps, sigma = peplinski_at(sand, clay, bulk_density, sand_density, mvs)
    return [
        Material(f"{name}_{k}", float(eps_inf[k]), float(sigma[k]),
                 (DebyePole(float(delta_eps[k]), TAU_WATER),))
        for k in range(len(mvs))
    ]
