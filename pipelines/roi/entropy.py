"""Renyi entropy of B-scan rows and columns (paper eqs. 3-6).

A B-scan ``image`` is a float array of shape (n_traces, n_samples): traces (scan positions,
the paper's varpi axis) along axis 0, two-way travel time samples (the paper's tau axis)
along axis 1. Entropies are in nats (natural log). An entropy curve is low where the energy
of a row or column is concentrated on few cells ("singular", e.g. a hyperbola) and high,
up to log N, where it is spread evenly ("stationary" background or noise).
"""

from __future__ import annotations

import numpy as np

__all__ = ["renyi_entropy", "row_entropy", "column_entropy", "power_normalise"]

_SHANNON_TOL = 1e-12


def renyi_entropy(p: np.ndarray, alpha: float, axis: int = -1) -> np.ndarray:
    """Renyi entropy of order ``alpha`` of probability vectors ``p`` along ``axis`` (nats).

    E_alpha(p) = log(sum_i p_i^alpha) / (1 - alpha)   (paper eqs. 4 and 6).

    p: non-negative array whose slices along ``axis`` sum to 1 (not re-normalised here).
    alpha: order, > 0. ``alpha == 1`` gives the Shannon entropy -sum p log p (the limit of
    the formula as alpha -> 1, with 0 log 0 = 0); ``alpha == inf`` gives the min-entropy
    -log max p (the limit alpha -> inf).
    Returns an array of the shape of ``p`` without ``axis``. A uniform vector of length N
    has entropy log N and a one-hot vector 0, for every order.
    """
    alpha = float(alpha)
    if not alpha > 0.0:
        raise ValueError(f"Renyi entropy order alpha must be > 0, got {alpha}")
    p = np.asarray(p, dtype=np.float64)
    if np.isinf(alpha):
        return -np.log(np.max(p, axis=axis))
    if abs(alpha - 1.0) < _SHANNON_TOL:
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(p > 0.0, p * np.log(np.where(p > 0.0, p, 1.0)), 0.0)
        return -np.sum(terms, axis=axis)
    s = np.sum(p**alpha, axis=axis)
    return np.log(s) / (1.0 - alpha)


def power_normalise(image: np.ndarray, axis: int, floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Power-normalise ``image`` along ``axis``: p = |x|^2 / sum(|x|^2) (paper eqs. 3 and 5).

    image: real or complex array; axis: the axis summed over (the distribution's support).
    floor: relative energy floor; slices whose energy is <= floor * (largest slice energy)
    count as empty (``floor=0`` makes only exactly-zero slices empty).
    Returns (p, empty): p of the shape of ``image`` (empty slices are set uniform, 1/N),
    and the boolean mask ``empty`` of the shape of ``image`` without ``axis``.
    """
    power = np.abs(np.asarray(image)).astype(np.float64) ** 2
    energy = np.sum(power, axis=axis, keepdims=True)
    emax = float(np.max(energy)) if energy.size else 0.0
    empty = energy <= floor * emax  # with emax == 0 every slice is empty
    n = image.shape[axis]
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(empty, 1.0 / n, power / np.where(empty, 1.0, energy))
    return p, np.squeeze(empty, axis=axis)


def row_entropy(image: np.ndarray, alpha: float, floor: float = 0.0) -> np.ndarray:
    """E_alpha(tau): entropy across traces of each time row (paper eqs. 3-4).

    image: (n_traces, n_samples). For each time sample tau, p_i(tau) = |x_i,tau|^2 /
    sum_i |x_i,tau|^2 over the traces i, then the Renyi entropy of order ``alpha``.
    A row with no energy (or energy <= floor x the largest row energy) carries no
    information about where a reflector is: its entropy is defined as the maximum,
    log(n_traces), the entropy of the uniform distribution.
    Returns float64 (n_samples,), in nats, in [0, log n_traces].
    """
    image = np.asarray(image)
    if image.ndim != 2:
        raise ValueError(f"row_entropy needs a 2-D B-scan (n_traces, n_samples), got shape {image.shape}")
    p, empty = power_normalise(image, axis=0, floor=floor)
    e = renyi_entropy(p, alpha, axis=0)
    e[empty] = np.log(image.shape[0])
    return e


def column_entropy(image: np.ndarray, alpha: float, floor: float = 0.0) -> np.ndarray:
    """E_alpha(varpi): entropy across time of each trace (paper eqs. 5-6).

    image: (n_traces, n_samples). For each trace, p_j = |x_j|^2 / sum_j |x_j|^2 over the
    time samples j, then the Renyi entropy of order ``alpha``. A trace with no energy (or
    energy <= floor x the largest trace energy) gets the maximum, log(n_samples).
    Returns float64 (n_traces,), in nats, in [0, log n_samples].
    """
    image = np.asarray(image)
    if image.ndim != 2:
        raise ValueError(f"column_entropy needs a 2-D B-scan (n_traces, n_samples), got shape {image.shape}")
    p, empty = power_normalise(image, axis=1, floor=floor)
    e = renyi_entropy(p, alpha, axis=1)
    e[empty] = np.log(image.shape[1])
    return e
