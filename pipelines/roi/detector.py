"""Renyi-entropy + multi-Otsu RoI detector and the RoI reward r_i (paper eqs. 3-11, Fig. 5).

A B-scan is (n_traces, n_samples): traces along axis 0, time samples along axis 1.
Method (docs/design.md section 5), after :func:`~pipelines.roi.preprocess.preprocess`:

1. E(tau): Renyi entropy across traces of each time row; E(w): across time of each trace
   (:mod:`pipelines.roi.entropy`); both curves are smoothed by a centred moving average.
2. Two Otsu thresholds (three classes: singular < t1 <= transition < t2 <= background) on
   each curve.
3. On each axis the RoI is the contiguous run of the curve below the chosen threshold (the
   upper one by default, as the paper's Fig. 5) that contains the curve's minimum; the box
   is the product of the two runs.
4. "No RoI" when the image has no energy, or a run is degenerate: shorter than the
   configured minimum, the whole axis, or with an entropy drop dE = threshold - min(E) not
   above ``min_delta``.

The reward is r_i = a dE(tau) dE(w) + b (dtau / n_samples)(dw / n_traces) (eqs. 7-11).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.ndimage import uniform_filter1d

from .entropy import column_entropy, row_entropy
from .otsu import multi_otsu_thresholds
from .preprocess import PreprocessConfig, preprocess

__all__ = [
    "RoiDetectorConfig",
    "RoiResult",
    "detect_roi",
    "detect_rois",
    "roi_reward",
    "smooth_curve",
    "low_run",
    "low_runs",
    "refine_box",
    "dominant_period",
    "direct_arrival",
]

Box = tuple[int, int, int, int]


@dataclass(frozen=True)
class RoiDetectorConfig:
    """Parameters of the RoI detector (those the paper leaves open; ``build-roi`` calibrates them).

    alpha: Renyi entropy order (> 0; 1 = Shannon).
    smooth_samples, smooth_traces: moving-average windows of E(tau) (in samples) and of
    E(w) (in traces); 1 = no smoothing.
    threshold: which Otsu threshold bounds the low-entropy run: "upper" (t2, the paper's
    J2*) or "lower" (t1).
    otsu_bins: histogram bins of the Otsu search.
    min_samples, min_traces: smallest accepted run on each axis.
    min_delta: smallest accepted entropy drop dE = threshold - min(E) on each axis (nats);
    0 accepts any run whose curve is not flat.
    energy_floor: rows/traces with energy <= energy_floor x the largest are empty
    (entropy log N), so float round-off after background removal is not read as signal.
    a, b: reward weights of the entropy term and of the box-area term of r_i (pass them
    on: ``roi_reward(result, a=config.a, b=config.b)``).
    preprocess: preprocessing applied first (None: use the B-scan as given).
    refine: "none" (the paper's box: the product of the two low-entropy runs) or "energy"
    (ours, :func:`refine_box`: the entropy box's traces locate the hyperbola, its time extent
    and optionally its width are then re-cut from the echo energy: on short survey lines the
    row entropy E(tau) barely dips at a flat hyperbola's apex, so the paper's time run spans
    most of the record). refine_mute: periods after the direct/surface arrival ignored;
    refine_onset: the echo's onset is the first sample whose smoothed envelope energy exceeds
    this fraction of the largest; refine_before / refine_after: periods kept before / after
    the onset; refine_lateral: 0 keeps the entropy run's traces, > 0 takes the run of traces
    around the strongest one whose energy in the new time window is at least this fraction of
    the strongest's. The period is the inverse spectral centroid of the mean trace.

    Defaults (the paper gives none): alpha = 2 (collision entropy), windows 9 samples and
    5 traces, chosen on 80 seeded synthetic hyperbolas on white noise (64-128 traces,
    256-512 samples, apex SNR 3-20): apex hit rate ~86 % with 5/3-point windows, ~92 %
    with 9/5, alpha 1, 2 and 3 within a few per cent of each other.
    """

    alpha: float = 2.0
    smooth_samples: int = 9
    smooth_traces: int = 5
    threshold: Literal["upper", "lower"] = "upper"
    otsu_bins: int = 256
    min_samples: int = 4
    min_traces: int = 3
    min_delta: float = 0.0
    energy_floor: float = 1e-6
    a: float = 1.0
    b: float = 1.0
    preprocess: PreprocessConfig | None = field(default_factory=PreprocessConfig)
    refine: Literal["none", "energy"] = "none"
    refine_mute: float = 1.25
    refine_onset: float = 0.3
    refine_before: float = 1.0
    refine_after: float = 3.0
    refine_lateral: float = 0.0


REFINE_SMOOTH = 9  # samples: moving average of the envelope energy in :func:`refine_box`


@dataclass(frozen=True)
class RoiResult:
    """Outcome of RoI detection on one B-scan of shape ``shape`` = (n_traces, n_samples).

    box: (trace0, sample0, trace1, sample1), ends exclusive, or None for "no RoI".
    reason: "ok" or why there is no RoI.
    entropy_time (n_samples,), entropy_trace (n_traces,): the smoothed curves E(tau), E(w)
    the decision used (nats); entropy_time_raw, entropy_trace_raw: before smoothing.
    thresholds_time, thresholds_trace: the two Otsu thresholds (t1, t2) of each curve;
    threshold_time, threshold_trace: the one that bounds the run.
    argmin_time, argmin_trace: index of the minimum the run is grown from (the curve's
    global minimum; for :func:`detect_rois`' trace axis, the run's local minimum);
    min_time, min_trace: the curve values there.
    delta_time, delta_trace: dE = threshold - min, per axis (nats).
    run_time, run_trace: the low-entropy runs (start, stop), ends exclusive, even when
    rejected.
    """

    box: Box | None
    reason: str
    shape: tuple[int, int]
    entropy_time: np.ndarray
    entropy_trace: np.ndarray
    entropy_time_raw: np.ndarray
    entropy_trace_raw: np.ndarray
    thresholds_time: tuple[float, float]
    thresholds_trace: tuple[float, float]
    threshold_time: float
    threshold_trace: float
    argmin_time: int
    argmin_trace: int
    min_time: float
    min_trace: float
    delta_time: float
    delta_trace: float
    run_time: tuple[int, int]
    run_trace: tuple[int, int]

    @property
    def detected(self) -> bool:
        """True when a box was found."""
        return self.box is not None

    def summary(self) -> dict:
        """JSON-ready scalars (no curves): box, reason, thresholds, minima, dE, runs."""
        return {
            "box": None if self.box is None else list(self.box),
            "reason": self.reason,
            "shape": list(self.shape),
            "thresholds_time": list(self.thresholds_time),
            "thresholds_trace": list(self.thresholds_trace),
            "threshold_time": self.threshold_time,
            "threshold_trace": self.threshold_trace,
            "argmin_time": self.argmin_time,
            "argmin_trace": self.argmin_trace,
            "min_time": self.min_time,
            "min_trace": self.min_trace,
            "delta_time": self.delta_time,
            "delta_trace": self.delta_trace,
            "run_time": list(self.run_time),
            "run_trace": list(self.run_trace),
        }


def smooth_curve(curve: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of a 1-D curve over ``window`` points (edges: nearest value).

    window <= 1 returns a float64 copy. (n,) -> (n,).
    """
    c = np.asarray(curve, dtype=np.float64)
    if window <= 1:
        return c.copy()
    return uniform_filter1d(c, size=int(window), mode="nearest")


def low_run(curve: np.ndarray, threshold: float, centre: int) -> tuple[int, int]:
    """The contiguous run of ``curve < threshold`` containing index ``centre``.

    Returns (start, stop), stop exclusive; (centre, centre) (empty) when curve[centre] is
    not below the threshold.
    """
    c = np.asarray(curve)
    below = c < threshold
    if not below[centre]:
        return int(centre), int(centre)
    start = int(centre)
    while start > 0 and below[start - 1]:
        start -= 1
    stop = int(centre) + 1
    while stop < c.size and below[stop]:
        stop += 1
    return start, stop


def low_runs(curve: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """All maximal contiguous runs of ``curve < threshold``, as (start, stop), in order."""
    below = np.concatenate([[False], np.asarray(curve) < threshold, [False]])
    d = np.diff(below.astype(np.int8))
    starts, stops = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    return [(int(s), int(e)) for s, e in zip(starts, stops)]


@dataclass(frozen=True)
class _Axis:
    """One axis' analysis: smoothed curve, thresholds, minimum and run."""

    curve: np.ndarray
    thresholds: tuple[float, float]
    threshold: float
    argmin: int
    minimum: float
    delta: float
    run: tuple[int, int]


def _thresholds(curve: np.ndarray, config: RoiDetectorConfig) -> tuple[tuple[float, float], float]:
    t1, t2 = multi_otsu_thresholds(curve, classes=3, bins=config.otsu_bins)
    if config.threshold == "upper":
        return (t1, t2), t2
    if config.threshold == "lower":
        return (t1, t2), t1
    raise ValueError(f"threshold must be 'upper' or 'lower', got {config.threshold!r}")


def _analyse(curve: np.ndarray, config: RoiDetectorConfig, window: int) -> _Axis:
    c = smooth_curve(curve, window)
    thresholds, t = _thresholds(c, config)
    i = int(np.argmin(c))
    return _Axis(c, thresholds, t, i, float(c[i]), float(t - c[i]), low_run(c, t, i))


def _reject(run: tuple[int, int], delta: float, n: int, min_len: int, min_delta: float) -> str | None:
    """Why a run is degenerate (None when it is accepted)."""
    length = run[1] - run[0]
    if length < max(1, min_len):
        return "run too short"
    if length >= n:
        return "run spans the whole axis"
    if not delta > min_delta:
        return "entropy drop too small"
    return None


_RELATIVE_ZERO = 1e-9  # peak amplitude after preprocessing, relative to the input's, that counts as none


def _prepare(bscan: np.ndarray, dt: float, config: RoiDetectorConfig) -> tuple[np.ndarray, bool]:
    """Checked, preprocessed B-scan and whether it holds any energy.

    "No energy": all zero, or (after preprocessing, e.g. background removal of identical
    traces) a peak below 1e-9 of the input's peak, i.e. float round-off.
    """
    b = np.asarray(bscan, dtype=np.float64)
    if b.ndim != 2 or min(b.shape) < 2:
        raise ValueError(f"a B-scan must be 2-D with at least 2 traces and 2 samples, got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError("the B-scan holds NaN or infinite values")
    peak_in = float(np.max(np.abs(b)))
    out = preprocess(b, dt, config.preprocess) if config.preprocess is not None else b
    peak_out = float(np.max(np.abs(out)))
    return out, peak_out > _RELATIVE_ZERO * peak_in and peak_out > 0.0


def _result(box, reason, shape, t_raw, w_raw, ta: _Axis, wa: _Axis) -> RoiResult:
    return RoiResult(
        box=box,
        reason=reason,
        shape=shape,
        entropy_time=ta.curve,
        entropy_trace=wa.curve,
        entropy_time_raw=t_raw,
        entropy_trace_raw=w_raw,
        thresholds_time=ta.thresholds,
        thresholds_trace=wa.thresholds,
        threshold_time=ta.threshold,
        threshold_trace=wa.threshold,
        argmin_time=ta.argmin,
        argmin_trace=wa.argmin,
        min_time=ta.minimum,
        min_trace=wa.minimum,
        delta_time=ta.delta,
        delta_trace=wa.delta,
        run_time=ta.run,
        run_trace=wa.run,
    )


def dominant_period(bscan: np.ndarray) -> float:
    """Period (samples) of the B-scan's dominant frequency: 1 / the power-weighted spectral
    centroid of the DC-removed mean trace (the direct and surface waves dominate it). About
    0.85-0.9 of the Ricker's nominal period 1/f on the quick dataset; inf for a flat trace."""
    b = np.asarray(bscan, dtype=np.float64)
    m = (b - b.mean(axis=1, keepdims=True)).mean(axis=0)
    power = np.abs(np.fft.rfft(m)) ** 2
    freqs = np.fft.rfftfreq(m.size)  # cycles per sample
    total = float(power.sum())
    centroid = float((power * freqs).sum()) / total if total > 0 else 0.0
    return 1.0 / centroid if centroid > 0 else float("inf")


def direct_arrival(bscan: np.ndarray) -> int:
    """Sample of the direct / surface wave: the peak of the envelope of the DC-removed mean
    trace."""
    from scipy.signal import hilbert

    b = np.asarray(bscan, dtype=np.float64)
    m = (b - b.mean(axis=1, keepdims=True)).mean(axis=0)
    return int(np.argmax(np.abs(hilbert(m))))


def _envelope_energy(b: np.ndarray) -> np.ndarray:
    from scipy.signal import hilbert

    return np.abs(hilbert(b, axis=1)) ** 2


def refine_box(bscan: np.ndarray, prepared: np.ndarray, box: Box, config: RoiDetectorConfig,
               envelope: np.ndarray | None = None, period: float | None = None,
               arrival: int | None = None) -> Box:
    """The ``refine="energy"`` box (see :class:`RoiDetectorConfig`) from the entropy box.

    bscan: the raw B-scan (period and direct arrival come from it); prepared: it after
    ``config.preprocess``; box: the entropy box (trace0, sample0, trace1, sample1). The echo
    energy is the squared Hilbert envelope of ``prepared`` summed over the box's traces,
    smoothed over :data:`REFINE_SMOOTH` samples, zero before the direct arrival plus
    ``refine_mute`` periods; its onset o (first sample above ``refine_onset`` x its maximum)
    gives samples [o - before T, o + after T) (clipped, at least ``min_samples`` long). With
    ``refine_lateral`` > 0 the traces are the run around the box's strongest trace (energy in
    the new window) with energy >= refine_lateral x that trace's, else the box's. No energy
    after the mute: the box is returned unchanged. envelope / period / arrival: precomputed
    :func:`_envelope_energy` of ``prepared``, :func:`dominant_period`, :func:`direct_arrival`.
    """
    n_tr, n_s = prepared.shape
    t0, s0, t1, s1 = box
    T = dominant_period(bscan) if period is None else float(period)
    if not np.isfinite(T) or T <= 0:
        return box
    env = _envelope_energy(prepared) if envelope is None else envelope
    e = uniform_filter1d(env[t0:t1].sum(axis=0), REFINE_SMOOTH, mode="nearest")
    mute = (direct_arrival(bscan) if arrival is None else int(arrival)) + int(config.refine_mute * T)
    e[: min(max(mute, 0), n_s)] = 0.0
    top = float(e.max())
    if not top > 0:
        return box
    onset = int(np.argmax(e > config.refine_onset * top))
    lo = max(0, int(onset - config.refine_before * T))
    hi = min(n_s, int(onset + config.refine_after * T))
    if hi - lo < config.min_samples:
        hi = min(n_s, lo + config.min_samples)
        lo = max(0, hi - config.min_samples)
    if config.refine_lateral > 0:
        w = env[:, lo:hi].sum(axis=1)
        c = t0 + int(np.argmax(w[t0:t1]))
        thr = config.refine_lateral * w[c]
        t0, t1 = c, c + 1
        while t0 > 0 and w[t0 - 1] >= thr:
            t0 -= 1
        while t1 < n_tr and w[t1] >= thr:
            t1 += 1
    return (int(t0), int(lo), int(t1), int(hi))


def detect_roi(bscan: np.ndarray, dt: float, config: RoiDetectorConfig = RoiDetectorConfig()) -> RoiResult:
    """Find the single RoI of a B-scan (paper section IV-A-1, Fig. 5; docs/design.md section 5).

    bscan: (n_traces, n_samples), traces along axis 0; dt: sample interval (s), used by
    the gain. Returns a :class:`RoiResult`; its box is the product of the low-entropy run
    around the minimum of E(w) (traces) and of E(tau) (samples), or None (see module doc).
    An all-zero B-scan (after preprocessing) has flat curves at log N: "no energy".

    Pure noise: Otsu always splits a curve into three classes, so a noise-only B-scan
    still has a run below the upper threshold around its deepest dip, and a box comes
    back (in nearly every seeded trial of white noise, for 24 to 128 traces). What tells it
    from a reflector is the entropy drop: dE is a few tenths of a nat on noise, so
    :func:`roi_reward` is small, and ``config.min_delta`` (e.g. 0.3 nats) turns such boxes
    into "no RoI" at the price of losing the weakest hyperbolas.
    """
    b, energetic = _prepare(bscan, dt, config)
    n_tr, n_s = b.shape
    if not energetic:
        b = np.zeros_like(b)
    t_raw = row_entropy(b, config.alpha, config.energy_floor)
    w_raw = column_entropy(b, config.alpha, config.energy_floor)
    ta = _analyse(t_raw, config, config.smooth_samples)
    wa = _analyse(w_raw, config, config.smooth_traces)
    if not energetic:
        return _result(None, "no energy", (n_tr, n_s), t_raw, w_raw, ta, wa)
    why_w = _reject(wa.run, wa.delta, n_tr, config.min_traces, config.min_delta)
    why_t = _reject(ta.run, ta.delta, n_s, config.min_samples, config.min_delta)
    if why_w or why_t:
        reason = f"trace axis: {why_w}" if why_w else f"time axis: {why_t}"
        return _result(None, reason, (n_tr, n_s), t_raw, w_raw, ta, wa)
    box = (wa.run[0], ta.run[0], wa.run[1], ta.run[1])
    if config.refine == "energy":
        box = refine_box(bscan, b, box, config)
    return _result(box, "ok", (n_tr, n_s), t_raw, w_raw, ta, wa)


def detect_rois(
    bscan: np.ndarray,
    dt: float,
    config: RoiDetectorConfig = RoiDetectorConfig(),
    max_rois: int = 5,
    relative_delta: float = 0.5,
) -> list[RoiResult]:
    """Find up to ``max_rois`` RoIs, for B-scans with several hyperbolas (e.g. real data).

    Method, extending :func:`detect_roi` (its base case is one low-entropy run):
    1. E(w) over traces, smoothed, with its Otsu threshold, as in :func:`detect_roi`.
    2. Every maximal run of E(w) below the threshold is a candidate, with its own local
       minimum and drop dE(w) = threshold - (local minimum); candidates that are too short,
       span the whole axis or drop too little (dE(w) <= config.min_delta, or below
       ``relative_delta`` x the largest candidate's dE(w): noise dips beside a real
       hyperbola) are discarded; the rest are ranked by dE(w), largest first.
    3. For each candidate trace run [trace0, trace1), E(tau) is computed on that sub-image
       only (rows power-normalised across the run's traces), smoothed, given its own Otsu
       thresholds, and the time run around its minimum is taken as in :func:`detect_roi`.
       A degenerate time run discards the candidate.
    On pure noise this still returns boxes (as :func:`detect_roi` does; see its doc), with
    small rewards. Returns the accepted RoIs, strongest trace drop first, at most ``max_rois``; each
    :class:`RoiResult` has the full-image E(w) and the sub-image E(tau), with box
    coordinates in the full image. An empty list means no RoI.
    """
    b, energetic = _prepare(bscan, dt, config)
    n_tr, n_s = b.shape
    if not energetic or max_rois < 1:
        return []
    w_raw = column_entropy(b, config.alpha, config.energy_floor)
    wc = smooth_curve(w_raw, config.smooth_traces)
    w_thr, tw = _thresholds(wc, config)
    candidates = []
    for run in low_runs(wc, tw):
        i = run[0] + int(np.argmin(wc[run[0] : run[1]]))
        axis = _Axis(wc, w_thr, tw, i, float(wc[i]), float(tw - wc[i]), run)
        if _reject(run, axis.delta, n_tr, config.min_traces, config.min_delta) is None:
            candidates.append(axis)
    candidates.sort(key=lambda a: -a.delta)
    if candidates:
        strongest = candidates[0].delta
        candidates = [c for c in candidates if c.delta >= relative_delta * strongest]
    results: list[RoiResult] = []
    env = _envelope_energy(b) if config.refine == "energy" and candidates else None
    period = dominant_period(bscan) if env is not None else None
    arrival = direct_arrival(bscan) if env is not None else None
    for wa in candidates:
        sub = b[wa.run[0] : wa.run[1]]
        t_raw = row_entropy(sub, config.alpha, config.energy_floor)
        ta = _analyse(t_raw, config, config.smooth_samples)
        if _reject(ta.run, ta.delta, n_s, config.min_samples, config.min_delta) is not None:
            continue
        box = (wa.run[0], ta.run[0], wa.run[1], ta.run[1])
        if env is not None:
            # lateral growth stays inside the candidate's run, so neighbouring RoIs do not merge
            r = refine_box(bscan, b, box, config, envelope=env, period=period, arrival=arrival)
            box = (max(r[0], wa.run[0]), r[1], min(r[2], wa.run[1]), r[3])
        results.append(_result(box, "ok", (n_tr, n_s), t_raw, w_raw, ta, wa))
        if len(results) == max_rois:
            break
    return results


def roi_reward(result: RoiResult, shape: tuple[int, int] | None = None, a: float = 1.0, b: float = 1.0) -> float:
    """RoI reward r_i = a dE(tau) dE(w) + b (dtau / n_samples) (dw / n_traces) (paper eqs. 7-11).

    result: a :class:`RoiResult`; shape: (n_traces, n_samples) of the image the box is in
    (default: result.shape); a, b: weights. The box sides are those of the paper's box, the
    two low-entropy runs (``run_trace`` x ``run_time``), which is ``result.box`` unless the
    detector's ``refine`` step re-cut it. dE are in nats, the box sides are fractions of
    the image, so the area term is in [0, 1]. No RoI gives 0 (nothing detected, nothing
    earned: neither term is paid).
    """
    if result.box is None:
        return 0.0
    n_tr, n_s = result.shape if shape is None else shape
    (tr0, tr1), (s0, s1) = result.run_trace, result.run_time  # the paper's box (= box unless refined)
    area = ((s1 - s0) / n_s) * ((tr1 - tr0) / n_tr)
    return float(a * result.delta_time * result.delta_trace + b * area)
