"""Synthetic B-scans with a diffraction hyperbola on Gaussian noise, for tests and demos.

A point (or pipe) reflector under a straight survey line gives the two-way travel time
t(x) = sqrt(t0^2 + (x - x0)^2 / k), in samples, over trace positions x (in traces), with the
apex at (x0, t0). For a reflector at depth d in a medium of velocity v, sampled every
dx metres and dt seconds, t0 = 2 d / (v dt) and k = (v dt / (2 dx))^2: a large k is a flat
hyperbola, a small one a steep one. Arrays follow the roi convention: (n_traces, n_samples).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ricker", "hyperbola_times", "synthetic_hyperbola"]


def ricker(s: np.ndarray, width: float) -> np.ndarray:
    """Ricker wavelet of unit peak at lag ``s`` (samples): (1 - u^2) exp(-u^2 / 2), u = s / width.

    width: samples from the peak to the first zero crossing. Beyond 3 widths the wavelet
    is below 9 % of its peak. Returns float64 of the shape of ``s``.
    """
    u = np.asarray(s, dtype=np.float64) / float(width)
    return (1.0 - u * u) * np.exp(-0.5 * u * u)


def hyperbola_times(n_traces: int, apex_trace: float, apex_sample: float, curvature: float) -> np.ndarray:
    """Arrival times t(x) = sqrt(t0^2 + (x - x0)^2 / k) in samples at traces x = 0..n_traces-1.

    curvature k in (traces / sample)^2, > 0. Returns float64 (n_traces,).
    """
    if curvature <= 0:
        raise ValueError(f"hyperbola curvature k must be > 0, got {curvature}")
    x = np.arange(n_traces, dtype=np.float64)
    return np.sqrt(float(apex_sample) ** 2 + (x - float(apex_trace)) ** 2 / float(curvature))


def synthetic_hyperbola(
    n_traces: int = 64,
    n_samples: int = 256,
    apex_trace: float = 32.0,
    apex_sample: float = 60.0,
    curvature: float = 0.02,
    wavelet_width: float = 3.0,
    noise: float = 0.1,
    seed: int = 0,
    amplitude: float = 1.0,
    spreading: float = 1.0,
    direct_wave: float = 0.0,
    direct_sample: float | None = None,
    box_floor: float = 0.1,
) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """A B-scan with one Ricker hyperbola on white Gaussian noise, and its true box.

    n_traces, n_samples: image size; trace i holds samples k = 0..n_samples-1.
    apex_trace, apex_sample: apex (x0, t0) in traces and samples (t0 > 0).
    curvature: k of t(x) = sqrt(t0^2 + (x - x0)^2 / k), in (traces / sample)^2.
    wavelet_width: Ricker width in samples (see :func:`ricker`).
    noise: standard deviation of the additive white Gaussian noise; amplitude: the
    wavelet's peak at the apex (so the apex SNR is amplitude / noise).
    spreading: the wavelet's peak on trace x is amplitude * (t0 / t(x))^spreading
    (geometric spreading and obliquity; 0 for a constant amplitude).
    direct_wave: peak of a flat Ricker (the direct air/ground wave, the same in every
    trace) at ``direct_sample`` (default 3 widths + 1); 0 for none.
    seed: seed of the noise (numpy default_rng).

    Returns (bscan, box): bscan float64 (n_traces, n_samples); box = (trace0, sample0,
    trace1, sample1), ends exclusive, the traces whose arrival lies inside the record with
    a peak >= box_floor * amplitude, and the samples from 3 widths before the apex to
    3 widths after the latest of their arrivals (clipped to the image).
    """
    if apex_sample <= 0:
        raise ValueError(f"apex_sample must be > 0, got {apex_sample}")
    rng = np.random.default_rng(seed)
    t = hyperbola_times(n_traces, apex_trace, apex_sample, curvature)
    amp = amplitude * (float(apex_sample) / t) ** spreading
    k = np.arange(n_samples, dtype=np.float64)
    bscan = amp[:, None] * ricker(k[None, :] - t[:, None], wavelet_width)
    if direct_wave:
        ds = 3.0 * wavelet_width + 1.0 if direct_sample is None else float(direct_sample)
        bscan = bscan + direct_wave * ricker(k - ds, wavelet_width)[None, :]
    if noise:
        bscan = bscan + noise * rng.standard_normal((n_traces, n_samples))
    seen = (t <= n_samples - 1) & (amp >= box_floor * amplitude)
    if not seen.any():
        raise ValueError("the hyperbola lies outside the record")
    idx = np.nonzero(seen)[0]
    half = 3.0 * wavelet_width
    box = (
        int(idx[0]),
        max(0, int(math.floor(apex_sample - half))),
        int(idx[-1]) + 1,
        min(n_samples, int(math.ceil(t[idx].max() + half)) + 1),
    )
    return bscan, box
