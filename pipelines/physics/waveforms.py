"""Source time functions (gprMax 4.0.1 definitions), evaluated on arrays of times.

Each function maps times t (seconds, any shape) to the waveform value at those times,
scaled by the amplitude. Centre frequencies are in Hz.
"""

from __future__ import annotations

import math

import numpy as np

from .model import Waveform


def waveform_values(wave: Waveform, t: np.ndarray) -> np.ndarray:
    """Waveform ``wave`` at times ``t`` (seconds). Returns float64 of the same shape."""
    f = wave.frequency
    t = np.asarray(t, dtype=np.float64)
    if wave.kind in ("ricker", "gaussiandotdot", "gaussiandotdotnorm"):
        chi, zeta = math.sqrt(2.0) / f, math.pi**2 * f**2
    else:
        chi, zeta = 1.0 / f, 2.0 * math.pi**2 * f**2
    u = t - chi
    g = np.exp(-zeta * u**2)
    kind = wave.kind
    if kind == "gaussian":
        v = g
    elif kind in ("gaussiandot", "gaussianprime"):
        v = -2.0 * zeta * u * g
    elif kind == "gaussiandotnorm":
        v = -2.0 * zeta * u * g * math.sqrt(math.e / (2.0 * zeta))
    elif kind in ("gaussiandotdot", "gaussiandoubleprime"):
        v = 2.0 * zeta * (2.0 * zeta * u**2 - 1.0) * g
    elif kind == "gaussiandotdotnorm":
        v = (2.0 * zeta * u**2 - 1.0) * g
    elif kind == "ricker":
        v = -(2.0 * zeta * u**2 - 1.0) * g
    else:
        raise ValueError(f"unknown waveform kind '{kind}'")
    return wave.amplitude * v


def highest_significant_frequency(wave: Waveform) -> float:
    """Frequency (Hz) above which the waveform's spectrum is below about -40 dB of its peak.

    gprMax-style resolution checks use this to count cells per wavelength. Computed
    numerically from the spectrum of the pulse sampled finely.
    """
    f = wave.frequency
    dt = 1.0 / (200.0 * f)
    t = np.arange(0, 40.0 / f, dt)
    spec = np.abs(np.fft.rfft(waveform_values(wave, t)))
    freqs = np.fft.rfftfreq(t.size, dt)
    above = np.nonzero(spec >= spec.max() * 1e-2)[0]
    return float(freqs[above[-1]])


def source_waveform(wave, t: np.ndarray, dt: float) -> np.ndarray:
    """A source's time function at times ``t`` (s): a built-in :class:`Waveform`, or the
    samples of an ``#excitation_file`` column interpolated as gprMax does (sample k at
    k dt unless the file gives a time column)."""
    from .model import ExcitationWaveform

    if not isinstance(wave, ExcitationWaveform):
        return waveform_values(wave, t)
    from scipy.interpolate import interp1d

    from .model import ModelError

    values, times = wave.values, wave.times
    if times is None:  # samples at 0, dt, 2 dt, ...; zeros after the last one (gprMax)
        need = int(math.ceil(float(np.max(t)) / dt)) + 2
        values = np.concatenate([values, np.zeros(max(0, need - len(values)))])
        times = np.arange(len(values)) * dt
    kw = {} if wave.fill_value is None else {"fill_value": wave.fill_value, "bounds_error": False}
    try:
        f = interp1d(times, values, kind=wave.interpolation, **kw)
        return np.asarray(f(t), dtype=np.float64)
    except ValueError as e:
        raise ModelError(f"excitation waveform '{wave.name}': {e} (the file's times must cover "
                         f"the time window, or give a fill value)") from None
