"""The receiver's noise floor: what a field GPR records under every echo (docs/design.md
section 4, "The noise floor decides more than the frequency").

A B-scan's floor is Gaussian noise band-limited to its antenna's band (0.2-2.8 x the centre
frequency, the Ricker's band), independent from trace to trace, of RMS ``floor_db`` dB of the
B-scan's direct-wave peak (its largest |sample|: the direct air-ground wave is the strongest
arrival of every scene). Receiver noise and residual clutter are one floor here, as in the
pipe-physics probe (:mod:`pipelines.probe.separability`), so the classifier can be judged
against the probe's ceiling at the same floor. Times in seconds, frequencies in Hz, field in V/m.
"""

from __future__ import annotations

import numpy as np

from pipelines.scenes.seeds import scene_rng

__all__ = ["band_noise", "receiver_noise", "with_receiver_noise"]

#: The band the noise is limited to, as multiples of the centre frequency (the Ricker's band).
BAND = (0.2, 2.8)


def band_noise(n: int, dt: float, frequency: float, level: float,
               rng: np.random.Generator) -> np.ndarray:
    """Gaussian noise of RMS ``level`` (V/m) band-limited to :data:`BAND` x ``frequency`` Hz,
    ``n`` samples ``dt`` s apart. float64 (n,)."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, dt)
    spec[(f < BAND[0] * frequency) | (f > BAND[1] * frequency)] = 0.0
    out = np.fft.irfft(spec, n)
    rms = np.sqrt(np.mean(out ** 2))
    return out * (level / rms) if rms > 0 else out


def receiver_noise(shape: tuple[int, int], dt: float, frequency: float, level: float,
                   rng: np.random.Generator) -> np.ndarray:
    """Band noise of RMS ``level`` (V/m) for a B-scan of ``shape`` (n_traces, n_samples),
    one independent draw per trace. float64 ``shape``."""
    n_traces, n_samples = (int(v) for v in shape)
    return np.stack([band_noise(n_samples, dt, frequency, level, rng) for _ in range(n_traces)]) if n_traces \
        else np.zeros((0, n_samples))


def with_receiver_noise(bscan: np.ndarray, dt: float, frequency: float, floor_db: float | None,
                        seed: int, frequency_index: int) -> np.ndarray:
    """``bscan`` (n_traces, n_samples), sampled every ``dt`` s, plus its receiver floor at
    ``floor_db`` dB (negative) of its direct-wave peak; ``floor_db=None``: ``bscan`` unchanged
    (a noise-free receiver, the paper's world). The draw is the scene's own (``seed``, the
    antenna's ``frequency_index``), so a scene's floor is the same on every run. float64."""
    x = np.asarray(bscan, dtype=np.float64)
    if floor_db is None:
        return x
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak == 0.0:
        return x
    level = peak * 10.0 ** (float(floor_db) / 20.0)
    return x + receiver_noise(x.shape, dt, frequency, level, scene_rng(seed, "receiver_noise", frequency_index))
