"""gprMax's coordinate-to-cell rounding (a leaf of the physics package: imports nothing of it)."""

from __future__ import annotations

import numpy as np


#: round_half_down saturates at +-INDEX_LIMIT: a value beyond it (or infinite, or NaN, taken
#: as +) lies far outside any grid (resources.MAX_CELLS_PER_AXIS), so callers report it as such.
INDEX_LIMIT = 2**62


def round_half_down(v: float | np.ndarray) -> np.ndarray | int:
    """Nearest integer, exact halves rounded towards zero (gprMax's coordinate-to-cell rule).

    The same as decimal ROUND_HALF_DOWN of the exact binary value: ``|v| - floor(|v|)`` is
    exact in floating point, so only a true half rounds down (2.5 -> 2, -0.5 -> 0, but
    0.17 / 0.002 = 84.99999999999999 -> 85). Element-wise over arrays; values beyond
    +-INDEX_LIMIT, infinities and NaN saturate there instead of overflowing."""
    a = np.asarray(v, dtype=np.float64)
    a = np.where(np.isnan(a), float(INDEX_LIMIT), np.clip(a, -float(INDEX_LIMIT), float(INDEX_LIMIT)))
    m = np.abs(a)
    f = np.floor(m)
    r = np.copysign(f + (m - f > 0.5), a)
    return int(r) if np.ndim(r) == 0 else r.astype(np.int64)
