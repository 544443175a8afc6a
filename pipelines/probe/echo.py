"""A pipe's apex echo and the measures taken on it (pure functions, arrays in and out).

The echo is the apex trace minus the background trace of the same grid (Ez at the receiver,
V/m), so the direct wave, the ground's reflection and the PML's residue cancel. Amplitudes
are stated against the direct wave: the peak |Ez| of the background trace (the direct
air-ground wave dominates it). Traces from grids of different cells are compared on one
time axis (:func:`on_axis`: linear interpolation, exact enough since FDTD samples a Ricker's
highest significant frequency 50 times or more per period).

Shapes: a trace is float (n_samples,) with time step dt (s); times in seconds.
"""

from __future__ import annotations

import numpy as np


def on_axis(trace: np.ndarray, dt: float, t: np.ndarray) -> np.ndarray:
    """``trace`` (sampled at k dt) at times ``t`` (s); zero beyond its end."""
    k = np.arange(len(trace)) * dt
    return np.interp(t, k, np.asarray(trace, dtype=np.float64), left=0.0, right=0.0)


def direct_peak(background: np.ndarray) -> float:
    """Peak |Ez| of the background trace (V/m): the reference of every relative amplitude."""
    return float(np.max(np.abs(background)))


def echo_peak_ratio(echo: np.ndarray, background: np.ndarray) -> float:
    """Peak |echo| over the direct wave's peak (dimensionless)."""
    return float(np.max(np.abs(echo))) / max(direct_peak(background), 1e-300)


def _circular_xcorr(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_k a[k + lag] b[k] for every lag, by FFT on a power-of-two length that holds the full
    linear correlation: lag L >= 0 at index L, lag -L at index size - L."""
    n = len(a) + len(b) - 1
    size = 1 << (n - 1).bit_length()
    return np.fft.irfft(np.fft.rfft(a, size) * np.conj(np.fft.rfft(b, size)), size)


def echo_difference(a: np.ndarray, b: np.ndarray) -> float:
    """1 - the peak normalised cross-correlation of two echoes (same dt), in [0, 2]: 0 for
    echoes of one shape at any delay and scale. Polarity counts, but only as far as no delay
    re-aligns a reversed echo's lobes with the other's."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return 1.0
    xc = _circular_xcorr(a, b)
    return float(1.0 - xc.max() / (na * nb))


def relative_change(trace: np.ndarray, reference: np.ndarray) -> float:
    """max |trace - reference| / max |reference| (the convergence measure; same axis)."""
    ref = np.max(np.abs(reference))
    return float(np.max(np.abs(np.asarray(trace) - reference)) / ref) if ref > 0 else float("inf")


def delay_by_correlation(signal: np.ndarray, template: np.ndarray, dt: float) -> float:
    """Lag (s) of ``signal`` behind ``template`` at the peak of |cross-correlation|, refined
    by a parabola through the peak and its neighbours."""
    s = np.asarray(signal, dtype=np.float64)
    t = np.asarray(template, dtype=np.float64)
    xc = np.abs(_circular_xcorr(s, t))
    k = int(np.argmax(xc[: len(s)]))  # non-negative lags only
    if 0 < k < len(s) - 1:
        y0, y1, y2 = xc[k - 1], xc[k], xc[k + 1]
        den = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    else:
        frac = 0.0
    return float((k + frac) * dt)


def wall_echo_delay(hollow_echo: np.ndarray, solid_echo: np.ndarray, dt: float) -> float:
    """Measured two-way delay (s) of a wall's inner echo behind its outer one.

    ``solid_echo``: the echo of a solid cylinder of the wall's material and the same outer
    diameter (its first arrival is the outer face's echo alone); ``hollow_echo``: the pipe's.
    Their difference holds only what the bore adds, first the inner face's echo; its lag
    behind the solid cylinder's echo at the peak of |cross-correlation| is the wall's
    two-way time (compare :func:`pipelines.probe.scene.wall_delay`). Both (n,) on one dt."""
    solid = np.asarray(solid_echo, dtype=np.float64)
    inner = np.asarray(hollow_echo, dtype=np.float64) - solid
    env = np.abs(solid)
    onset = int(np.argmax(env > 0.05 * env.max()))
    peak = int(np.argmax(env))
    width = max(2 * (peak - onset), 8)
    template = solid[onset: onset + 2 * width]  # the outer face's echo
    return delay_by_correlation(inner[onset:], template, dt)


def onset_time(echo: np.ndarray, dt: float, fraction: float = 0.1) -> float:
    """First time (s) at which |echo| reaches ``fraction`` of its peak."""
    env = np.abs(np.asarray(echo))
    return float(np.argmax(env >= fraction * env.max()) * dt)


def aligned_change(trace: np.ndarray, reference: np.ndarray, dt: float) -> tuple[float, float]:
    """The relative change of ``trace`` against ``reference`` once the delay between them
    (the lag at the peak of their cross-correlation) is taken out, and that delay (s).

    A grid's numerical dispersion mostly delays an echo; this separates that delay (which
    time-zero correction and the soil's unknown velocity absorb) from a change of shape."""
    a = np.asarray(trace, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    xc = _circular_xcorr(a, ref)
    xc = np.concatenate([xc[-(len(ref) - 1):], xc[: len(a)]]) if len(ref) > 1 else xc[: len(a)]
    k = int(np.argmax(xc))
    frac = 0.0
    if 0 < k < len(xc) - 1:
        y0, y1, y2 = xc[k - 1], xc[k], xc[k + 1]
        den = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    lag = (k - (len(ref) - 1) + frac) * dt
    t = np.arange(len(a)) * dt
    shifted = np.interp(t + lag, t, a, left=0.0, right=0.0)
    return relative_change(shifted, ref), float(lag)
