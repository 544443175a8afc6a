"""Learning curves and time steps to convergence (the paper's Fig. 10 and Table IV).

The paper does not define convergence; acgpr states its own. Let R_k be the trailing moving
average of the episode returns over ``window`` episodes (fewer at the start) and t_k the env
step at which episode k ended. Training has converged at t_k for the first k after which R
never leaves the band |R_j - R_final| <= tolerance x (max R - min R), j >= k, where R_final is
the last value of R; at least ``window`` episodes must follow k, otherwise the run is "not
converged within its budget" (None). Pure functions: arrays in, numbers out.
"""

from __future__ import annotations

import numpy as np

__all__ = ["moving_average", "convergence_index", "steps_to_convergence"]


def moving_average(x, window: int) -> np.ndarray:
    """Trailing mean of ``x`` (shape (n,)) over ``window`` values (fewer for the first ones)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if window < 1:
        raise ValueError(f"window must be at least 1 (got {window})")
    if x.size == 0:
        return x
    c = np.concatenate([[0.0], np.cumsum(x)])
    hi = np.arange(1, x.size + 1)
    lo = np.maximum(0, hi - window)
    return (c[hi] - c[lo]) / (hi - lo)


def convergence_index(returns, window: int = 20, tolerance: float = 0.1) -> int | None:
    """Index of the first episode from which the moving average stays in the final band
    (module doc); None when that leaves fewer than ``window`` episodes or there are none."""
    if not 0 < tolerance < 1:
        raise ValueError(f"tolerance must lie in (0, 1) (got {tolerance})")
    r = moving_average(returns, window)
    if r.size == 0:
        return None
    span = float(r.max() - r.min())
    outside = np.abs(r - r[-1]) > tolerance * span
    k = int(np.flatnonzero(outside)[-1]) + 1 if outside.any() else 0
    if r.size - k < window:
        return None
    return k


def steps_to_convergence(steps, returns, window: int = 20, tolerance: float = 0.1) -> int | None:
    """The env step (``steps[k]``, cumulative steps at the end of episode k) at which training
    converged (module doc), or None."""
    steps = np.asarray(steps).reshape(-1)
    if steps.size != np.asarray(returns).size:
        raise ValueError(f"steps and returns differ in length ({steps.size} vs {np.asarray(returns).size})")
    k = convergence_index(returns, window, tolerance)
    return None if k is None else int(steps[k])
