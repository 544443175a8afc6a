"""Anti-aliased resampling of engine traces onto the dataset's fixed time axis.

The engine records a trace every ``dt`` (the CFL step of each grid, different per frequency
and medium) for ``iterations`` steps, sample ``i`` at time ``i * dt``. The dataset stores
every B-scan on one axis: ``n_samples`` samples over ``[0, time_window)``, sample ``j`` at
``j * time_window / n_samples`` (see :func:`stored_times`; the same axis as
:func:`pipelines.scenes.truth.sample_times`, on which the ground truth's indices are given).

Downsampling first low-passes the trace with a zero-phase Butterworth filter (forward and
backward, so no delay is added) whose cut-off is a fraction of the new Nyquist frequency,
then evaluates a cubic spline of the filtered trace at the new times. Content above the new
Nyquist frequency is suppressed instead of folding back into the band as aliases.

A trace simulated for less than the stored window (``generate.window_rule = "pipe"``) is first
faded to zero over its last stretch (:func:`fade_out`); the stored samples after its end are zero.
"""

from __future__ import annotations

import math

import numpy as np

#: Low-pass cut-off as a fraction of the new Nyquist frequency.
CUTOFF_FRACTION = 0.8
#: Butterworth order (applied twice by filtfilt: the response is squared).
FILTER_ORDER = 8


def stored_dt(time_window: float, n_samples: int) -> float:
    """Sample interval (s) of the stored axis: ``time_window / n_samples``."""
    if n_samples < 2:
        raise ValueError(f"n_samples must be at least 2 (got {n_samples})")
    if not time_window > 0:
        raise ValueError(f"time_window must be positive (got {time_window})")
    return time_window / n_samples


def stored_times(time_window: float, n_samples: int) -> np.ndarray:
    """Times (s) of the stored samples: ``j * time_window / n_samples``, j = 0 .. n_samples - 1."""
    return np.arange(n_samples) * stored_dt(time_window, n_samples)


def lowpass(traces: np.ndarray, dt: float, cutoff: float, axis: int = -1) -> np.ndarray:
    """Zero-phase low-pass of ``traces`` (sampled every ``dt``) at ``cutoff`` Hz, float64.

    Returns the input (as float64) unchanged when the cut-off is at or above its Nyquist.
    """
    from scipy.signal import butter, sosfiltfilt

    x = np.asarray(traces, dtype=np.float64)
    nyquist = 0.5 / dt
    if cutoff >= nyquist:
        return x
    sos = butter(FILTER_ORDER, cutoff / nyquist, btype="low", output="sos")
    n = x.shape[axis]
    padlen = min(3 * (2 * len(sos) + 1), n - 1)
    return sosfiltfilt(sos, x, axis=axis, padtype="odd" if padlen > 0 else None, padlen=max(padlen, 0))


def resample_traces(traces: np.ndarray, dt: float, n_samples: int, time_window: float,
                    axis: int = -1) -> np.ndarray:
    """Resample ``traces`` (sample ``i`` at ``i * dt`` along ``axis``) to ``n_samples``
    samples over ``[0, time_window)`` (:func:`stored_times`); float32.

    Anti-aliased: when the new sample interval is longer than ``dt`` the traces are first
    low-passed at ``CUTOFF_FRACTION`` of the new Nyquist frequency. Times beyond the last
    recorded sample (more than half a native step) are zero. A pure function.
    """
    from scipy.interpolate import CubicSpline

    x = np.moveaxis(np.asarray(traces, dtype=np.float64), axis, -1)
    if x.shape[-1] < 2:
        raise ValueError(f"need at least 2 samples per trace to resample (got {x.shape[-1]})")
    if not dt > 0:
        raise ValueError(f"dt must be positive (got {dt})")
    new_dt = stored_dt(time_window, n_samples)
    if new_dt > dt:
        x = lowpass(x, dt, CUTOFF_FRACTION * 0.5 / new_dt, axis=-1)
    t_native = np.arange(x.shape[-1]) * dt
    t_new = stored_times(time_window, n_samples)
    spline = CubicSpline(t_native, x, axis=-1, extrapolate=False)
    out = spline(np.clip(t_new, 0.0, t_native[-1]))
    out[..., t_new > t_native[-1] + 0.5 * dt] = 0.0
    return np.moveaxis(out.astype(np.float32), -1, axis)


def fade_out(traces: np.ndarray, dt: float, end: float, fade: float, axis: int = -1) -> np.ndarray:
    """``traces`` (sample ``i`` at ``i * dt`` s along ``axis``) faded to zero at ``end`` s:
    unchanged before ``end - fade``, times 0.5 (1 + cos(pi (t - end + fade) / fade)) in
    [end - fade, end], zero after ``end``. float64; a pure function."""
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number of seconds (got {dt})")
    if not (fade >= 0 and end >= fade and math.isfinite(end)):
        raise ValueError(f"need 0 <= fade <= end (got fade {fade}, end {end})")
    x = np.moveaxis(np.asarray(traces, dtype=np.float64), axis, -1)
    t = np.arange(x.shape[-1]) * dt
    u = np.clip((t - (end - fade)) / fade, 0.0, 1.0) if fade > 0 else (t > end).astype(np.float64)
    weight = np.where(t > end, 0.0, 0.5 * (1.0 + np.cos(np.pi * u)))
    return np.moveaxis(x * weight, -1, axis)
