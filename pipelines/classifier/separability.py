"""Does the stored dataset itself separate the classes? A diagnostic beside the CNN.

Simple physical features of each B-scan's ground-truth RoI (:func:`crop_features`) and a
multinomial logistic regression on them (:func:`fit_logistic`, trained on the training split,
scored on the evaluated split). If it cannot tell PVC from concrete either, the CNN's failure
there is the data's (eps_r 4.0 vs 4.94 in soils of eps_r 3-25, hollow pipes whose fill
dominates the echo), not the network's.

Features (:data:`FEATURES`), all from the B-scan preprocessed as the detector does (``prepared``)
and its raw DC-removed mean trace (the direct / surface wave, the amplitude reference):

- ``log_peak``: log10 of the crop's peak |amplitude| over the direct wave's peak;
- ``log_rms``: log10 of the crop's RMS over the direct wave's peak;
- ``polarity``: +1 when the crop's largest sample has the sign of the direct wave's largest
  sample, -1 otherwise (a metal pipe reflects with r ~ -1);
- ``peak_to_rms``: how concentrated the echo is;
- ``lobe_ratio``: signed largest sample over the largest |sample| of the other sign;
- ``onset``: the crop's first sample over the record length (depth x slowness);
- ``height``: the crop's length in samples over the record length;
- ``period``: :func:`pipelines.roi.detector.dominant_period` over the record length (frequency).
"""

from __future__ import annotations

import numpy as np

FEATURES: tuple[str, ...] = ("log_peak", "log_rms", "polarity", "peak_to_rms", "lobe_ratio", "onset", "height",
                             "period")
#: The three features of the trivial physical baseline (echo amplitude, polarity, apex time),
#: :mod:`pipelines.classifier.baselines`.
BASELINE_FEATURES: tuple[str, ...] = ("log_peak", "polarity", "onset")


def crop_features(bscan: np.ndarray, prepared: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """float64 (len(FEATURES),) features of ``box`` (trace0, sample0, trace1, sample1,
    exclusive ends) of ``prepared`` (the preprocessed ``bscan``), see the module doc."""
    from pipelines.roi.detector import dominant_period

    from .crops import direct_wave_reference

    raw = np.asarray(bscan, dtype=np.float64)
    ref_signed = direct_wave_reference(raw)  # the amplitude plane's reference too
    ref = abs(ref_signed) or 1.0
    t0, s0, t1, s1 = (int(v) for v in box)
    x = np.asarray(prepared, dtype=np.float64)[t0:t1, s0:s1]
    n_s = prepared.shape[1]
    flat = x.ravel()
    j = int(np.argmax(np.abs(flat))) if flat.size else 0
    peak = float(abs(flat[j])) if flat.size else 0.0
    rms = float(np.sqrt(np.mean(flat ** 2))) if flat.size else 0.0
    sign = float(np.sign(flat[j])) if flat.size else 0.0
    other = flat[np.sign(flat) == -sign] if flat.size else flat
    opposite = float(np.abs(other).max()) if other.size else 0.0
    tiny = 1e-12
    return np.array([
        np.log10(max(peak, tiny) / ref),
        np.log10(max(rms, tiny) / ref),
        sign * float(np.sign(ref_signed) or 1.0),
        peak / max(rms, tiny),
        sign * peak / max(opposite, peak * 1e-3, tiny),
        s0 / n_s,
        (s1 - s0) / n_s,
        min(dominant_period(raw), n_s) / n_s,
    ])


def fit_logistic(x: np.ndarray, y: np.ndarray, n_classes: int, l2: float = 1e-2, iters: int = 500,
                 lr: float = 0.5) -> dict:
    """Multinomial logistic regression on standardised features by full-batch gradient
    descent (deterministic). Returns {"mean", "std", "w" (F+1, K)}; see :func:`predict_logistic`."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.int64)
    mu, sd = x.mean(axis=0), x.std(axis=0)
    sd[sd == 0] = 1.0
    z = np.column_stack([(x - mu) / sd, np.ones(len(x))])
    onehot = np.eye(n_classes)[y]
    w = np.zeros((z.shape[1], n_classes))
    for _ in range(iters):
        p = _softmax(z @ w)
        grad = z.T @ (p - onehot) / len(x) + l2 * np.vstack([w[:-1], np.zeros((1, n_classes))])
        w -= lr * grad
    return {"mean": mu, "std": sd, "w": w}


def predict_logistic(model: dict, x: np.ndarray) -> np.ndarray:
    """Class probabilities (N, K) of :func:`fit_logistic`'s model."""
    z = np.column_stack([(np.asarray(x, dtype=np.float64) - model["mean"]) / model["std"], np.ones(len(x))])
    return _softmax(z @ model["w"])


def _softmax(a: np.ndarray) -> np.ndarray:
    a = a - a.max(axis=1, keepdims=True)
    e = np.exp(a)
    return e / e.sum(axis=1, keepdims=True)


__all__ = ["BASELINE_FEATURES", "FEATURES", "crop_features", "fit_logistic", "predict_logistic"]
