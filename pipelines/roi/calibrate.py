"""Calibrate the RoI detector on ground truth: what the paper leaves open (docs/design.md section 5).

The paper fixes the method (power-normalised Renyi entropy of the rows and the traces, two Otsu
thresholds, r_i = a dE(tau) dE(w) + b dtau dw) but not the entropy order alpha, the smoothing of
the entropy curves, the gain applied before them, nor the weights a and b. ``build-roi``
chooses them on the **training split only**, against the scenes' ground truth:

1. Detector grid search. Every combination of ``RoiConfig.alphas`` x ``smooth_samples`` x
   ``smooth_traces`` x ``gains`` (x ``thresholds``, by default only the paper's upper one) is a
   :class:`RoiDetectorConfig` (DC and background removal on, time-zero off, the other fields
   at their defaults). Each is run on the same training
   B-scans: at most ``RoiConfig.max_train_bscans`` of those whose apex lies inside the time
   window (``truth.in_window``), drawn with ``RoiConfig.seed``. Objective: the mean IoU of
   the detected box with the truth box (no RoI counts as IoU 0); ties are broken by the apex
   hit rate (apex inside the box), then by the grid order (the first listed wins).
1b. Box refinement (ours, ``RoiDetectorConfig.refine``; only when ``calibrate(refine=...)``):
   with the chosen entropy detector, each refinement of :func:`refine_grid` ("none", the
   paper's box, included) is scored on the same B-scans by the same objective; the best is kept.
2. Reward weights. With the chosen detector, each training B-scan i gives the two terms
   x1_i = dE(tau) dE(w) (nats^2) and x2_i = (dtau / n_samples)(dw / n_traces) (the box's
   area fraction), both 0 for no RoI. (a, b) = argmin_{a, b >= 0} sum_i (a x1_i + b x2_i
   - IoU_i)^2 (non-negative least squares, no intercept): **r_i is calibrated to predict the
   IoU of the box it rewards**, so r_i is about 1 for a box on the hyperbola, about 0 for a
   box on noise or no box, on the same scale whatever the image size. When neither term
   correlates positively with IoU the fit is (0, 0); then (a, b) = (1, 1), the paper's
   unweighted form, is kept and the fit says so (``fallback``). Both terms and the IoU are
   those of the paper's box (the two low-entropy runs), also when a refinement is chosen:
   :func:`~pipelines.roi.detector.roi_reward` reads the runs, not the refined box, so r_i
   keeps the meaning "predicted IoU of the paper's box" (on the quick dataset the refined
   boxes are uniformly good, IoU 0.75 +- 0.23, and neither term predicts their IoU: Pearson
   -0.03 against 0.62 for the paper's box).

Gain specifications (``RoiConfig.gains``): ``"none"``; ``"power"`` (t / T, linear) or
``"power:P"`` ((t / T)^P, T the record length); ``"exp"`` (+40 dB over the record) or
``"exp:DB"`` (exp(rate t) rising by DB decibels over the record: rate = DB ln 10 / (20 T)).
The record length T = n_samples dt of the calibration data turns "exp" into an absolute
rate (1/s), which the calibrated config stores.

Boxes follow :mod:`pipelines.roi.metrics`: (trace0, sample0, trace1, sample1), ends exclusive.
The dataset's truth ``box_index`` = (trace_lo, trace_hi, sample_lo, sample_hi) is inclusive;
:func:`truth_box` converts it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from scipy.optimize import nnls

from pipelines.config import REFINE_KINDS

from .detector import RoiDetectorConfig, _analyse, _envelope_energy, _prepare, _reject, direct_arrival, dominant_period, refine_box
from .entropy import column_entropy, row_entropy
from .metrics import apex_hit, box_iou
from .preprocess import PreprocessConfig

__all__ = [
    "CalibrationSample",
    "Calibration",
    "GridPoint",
    "truth_box",
    "parse_gain",
    "detector_grid",
    "evaluate_grid",
    "choose_detector",
    "fit_reward_weights",
    "calibrate",
    "select_samples",
    "detector_config_to_dict",
    "detector_config_from_dict",
    "refine_grid",
    "evaluate_refinements",
]

Box = tuple[int, int, int, int]

DEFAULT_EXP_DB = 40.0


def truth_box(box_index: Sequence[int]) -> Box:
    """The dataset's inclusive (trace_lo, trace_hi, sample_lo, sample_hi) as an exclusive
    (trace0, sample0, trace1, sample1) box of :mod:`pipelines.roi.metrics`."""
    t0, t1, s0, s1 = (int(v) for v in box_index)
    return (t0, s0, t1 + 1, s1 + 1)


@dataclass(frozen=True)
class CalibrationSample:
    """One ground-truthed B-scan: bscan (n_traces, n_samples) float, dt (s), the exclusive
    truth box, the fractional apex (trace, sample), and labels (for grouping; free-form)."""

    bscan: np.ndarray
    dt: float
    box: Box
    apex_trace: float
    apex_sample: float
    labels: dict = field(default_factory=dict)


def parse_gain(spec: str, record_length: float) -> dict:
    """PreprocessConfig gain fields of a gain specification (module docstring).

    record_length: n_samples * dt (s) of the data, for "exp". ValueError names a bad spec.
    """
    kind, _, arg = str(spec).strip().partition(":")
    kind = kind.strip().lower()
    try:
        value = float(arg) if arg.strip() else None
    except ValueError:
        raise ValueError(f"gain '{spec}': '{arg}' is not a number") from None
    if kind == "none" and value is None:
        return {"gain_kind": "none", "gain_rate": 0.0, "gain_power": 1.0}
    if kind == "power":
        p = 1.0 if value is None else value
        if not p > 0:
            raise ValueError(f"gain '{spec}': the power must be > 0")
        return {"gain_kind": "power", "gain_rate": 0.0, "gain_power": p}
    if kind == "exp":
        db = DEFAULT_EXP_DB if value is None else value
        if not record_length > 0:
            raise ValueError(f"gain '{spec}': needs a positive record length")
        return {"gain_kind": "exp", "gain_rate": db * math.log(10.0) / (20.0 * record_length), "gain_power": 1.0}
    raise ValueError(f"unknown gain '{spec}' (known: none, power[:P], exp[:DB])")


@dataclass(frozen=True)
class GridPoint:
    """One detector configuration of the grid and the coordinates it came from."""

    alpha: float
    smooth_samples: int
    smooth_traces: int
    gain: str
    config: RoiDetectorConfig
    threshold: str = "upper"

    def key(self) -> dict:
        return {"alpha": self.alpha, "smooth_samples": self.smooth_samples,
                "smooth_traces": self.smooth_traces, "gain": self.gain, "threshold": self.threshold}


def detector_grid(alphas: Iterable[float], smooth_samples: Iterable[int], smooth_traces: Iterable[int],
                  gains: Iterable[str], record_length: float,
                  base: RoiDetectorConfig = RoiDetectorConfig(),
                  thresholds: Iterable[str] = ("upper",)) -> list[GridPoint]:
    """Every combination, in the order threshold, gain, alpha, smooth_samples, smooth_traces
    (outer to inner); preprocessing: DC and background removal on, time-zero and AGC off.
    thresholds: which Otsu threshold bounds the run ("upper", the paper's, and/or "lower")."""
    alphas, ss, st, gains = list(alphas), list(smooth_samples), list(smooth_traces), list(gains)
    thresholds = list(thresholds)
    for th in thresholds:
        if th not in ("upper", "lower"):
            raise ValueError(f"roi.thresholds: 'upper' or 'lower' (got {th!r})")
    for name, values in (("alphas", alphas), ("smooth_samples", ss), ("smooth_traces", st), ("gains", gains),
                         ("thresholds", thresholds)):
        if not values:
            raise ValueError(f"roi.{name} is empty: the calibration grid needs at least one value")
    for a in alphas:
        if not float(a) > 0:
            raise ValueError(f"roi.alphas: entropy orders must be > 0 (got {a})")
    for w in ss + st:
        if int(w) < 1:
            raise ValueError(f"roi.smooth_samples / smooth_traces: windows must be >= 1 (got {w})")
    base_pre = base.preprocess or PreprocessConfig()
    points = []
    for th in thresholds:
        for g in gains:
            pre = replace(base_pre, dc=True, background=True, time_zero=False, agc_window=0,
                          **parse_gain(g, record_length))
            for a in alphas:
                for s in ss:
                    for t in st:
                        cfg = replace(base, alpha=float(a), smooth_samples=int(s), smooth_traces=int(t),
                                      threshold=th, preprocess=pre)
                        points.append(GridPoint(float(a), int(s), int(t), str(g), cfg, th))
    return points


# --- evaluating the grid ------------------------------------------------------------------------

def _grid_on_sample(sample: CalibrationSample, points: Sequence[GridPoint]) -> np.ndarray:
    """(len(points), 5) rows (iou, hit, detected, dE_tau * dE_w, area fraction) of one B-scan.

    Same decisions as :func:`~pipelines.roi.detector.detect_roi` for every point (the tests
    check it), sharing the preprocessing per gain, the raw entropy curves per (gain, alpha)
    and each axis' smoothing + Otsu analysis per window: the Otsu search dominates the cost.
    """
    out = np.zeros((len(points), 5))
    pre_cache: dict[Any, tuple[np.ndarray, bool]] = {}
    curve_cache: dict[Any, tuple[np.ndarray, np.ndarray]] = {}
    axis_cache: dict[Any, Any] = {}
    for k, pt in enumerate(points):
        cfg = pt.config
        pkey = cfg.preprocess
        if pkey not in pre_cache:
            pre_cache[pkey] = _prepare(sample.bscan, sample.dt, cfg)
        b, energetic = pre_cache[pkey]
        if not energetic:
            continue  # "no energy": no RoI, all zeros
        n_tr, n_s = b.shape
        ckey = (pkey, cfg.alpha, cfg.energy_floor)
        if ckey not in curve_cache:
            curve_cache[ckey] = (row_entropy(b, cfg.alpha, cfg.energy_floor),
                                 column_entropy(b, cfg.alpha, cfg.energy_floor))
        t_raw, w_raw = curve_cache[ckey]
        common = (ckey, cfg.threshold, cfg.otsu_bins)
        tk, wk = (common, "t", cfg.smooth_samples), (common, "w", cfg.smooth_traces)
        if tk not in axis_cache:
            axis_cache[tk] = _analyse(t_raw, cfg, cfg.smooth_samples)
        if wk not in axis_cache:
            axis_cache[wk] = _analyse(w_raw, cfg, cfg.smooth_traces)
        ta, wa = axis_cache[tk], axis_cache[wk]
        if (_reject(wa.run, wa.delta, n_tr, cfg.min_traces, cfg.min_delta)
                or _reject(ta.run, ta.delta, n_s, cfg.min_samples, cfg.min_delta)):
            continue
        box = (wa.run[0], ta.run[0], wa.run[1], ta.run[1])
        area = ((box[3] - box[1]) / n_s) * ((box[2] - box[0]) / n_tr)
        out[k] = (box_iou(box, sample.box), float(apex_hit(box, sample.apex_trace, sample.apex_sample)), 1.0,
                  ta.delta * wa.delta, area)
    return out


def _grid_chunk(args: tuple[list[CalibrationSample], list[GridPoint]]) -> np.ndarray:
    samples, points = args
    return np.stack([_grid_on_sample(s, points) for s in samples]) if samples else np.zeros((0, len(points), 5))


def evaluate_grid(samples: Sequence[CalibrationSample], points: Sequence[GridPoint], workers: int = 1,
                  on_done: Callable[[int], None] | None = None) -> np.ndarray:
    """Scores of every grid point on every sample: float64 (n_samples, n_points, 5) with the
    columns (iou, hit, detected, dE_tau * dE_w, area fraction); no RoI is all zeros.

    workers > 1 spreads the samples over processes (the result is identical);
    on_done(k) is called as k more samples are finished.
    """
    samples, points = list(samples), list(points)
    if not samples:
        return np.zeros((0, len(points), 5))
    chunk = 8
    chunks = [samples[i:i + chunk] for i in range(0, len(samples), chunk)]
    parts: list[np.ndarray] = []
    if workers <= 1 or len(chunks) == 1:
        for c in chunks:
            parts.append(_grid_chunk((c, points)))
            if on_done:
                on_done(len(c))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            for c, part in zip(chunks, pool.map(_grid_chunk, [(c, points) for c in chunks])):
                parts.append(part)
                if on_done:
                    on_done(len(c))
    return np.concatenate(parts, axis=0)


def _grid_table(scores: np.ndarray, points: Sequence[GridPoint]) -> list[dict]:
    rows = []
    for k, pt in enumerate(points):
        s = scores[:, k, :]
        rows.append({**pt.key(), "mean_iou": float(s[:, 0].mean()), "hit_rate": float(s[:, 1].mean()),
                     "no_roi_rate": float(1.0 - s[:, 2].mean())})
    return rows


def choose_detector(scores: np.ndarray, points: Sequence[GridPoint]) -> int:
    """Index of the best grid point: highest mean IoU, then highest hit rate, then first.

    Means are compared after rounding to 12 digits so float summation order cannot decide."""
    if scores.shape[0] == 0:
        raise ValueError("no calibration samples")
    iou = np.round(scores[:, :, 0].mean(axis=0), 12)
    hit = np.round(scores[:, :, 1].mean(axis=0), 12)
    order = sorted(range(len(points)), key=lambda k: (-iou[k], -hit[k], k))
    return order[0]


def fit_reward_weights(entropy_term: np.ndarray, area_term: np.ndarray, iou: np.ndarray) -> dict:
    """Non-negative least squares of IoU on the two terms of r_i (module docstring, step 2).

    Returns {"a", "b", "fallback", "n", "rmse", "r2", "pearson", "rmse_unit_weights"}: the
    weights (a, b) >= 0; fallback True when the fit is (0, 0) and (1, 1) was kept; rmse and
    r2 (against the mean IoU) of r_i with the returned weights; pearson: the correlation of
    r_i with IoU; rmse_unit_weights: the rmse of the paper's a = b = 1, for comparison.
    """
    x = np.column_stack([np.asarray(entropy_term, float), np.asarray(area_term, float)])
    y = np.asarray(iou, float)
    n = int(y.size)
    if n == 0:
        return {"a": 1.0, "b": 1.0, "fallback": True, "n": 0, "rmse": None, "r2": None, "pearson": None,
                "rmse_unit_weights": None}
    coef, _ = nnls(x, y) if np.any(x) else (np.zeros(2), 0.0)
    fallback = not np.any(coef > 0)
    a, b = (1.0, 1.0) if fallback else (float(coef[0]), float(coef[1]))
    r = a * x[:, 0] + b * x[:, 1]
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    rmse = float(np.sqrt(np.mean((r - y) ** 2)))
    r2 = 1.0 - float(np.sum((r - y) ** 2)) / ss_tot if ss_tot > 0 else None
    pearson = float(np.corrcoef(r, y)[0, 1]) if np.std(r) > 0 and np.std(y) > 0 else None
    return {"a": a, "b": b, "fallback": bool(fallback), "n": n, "rmse": rmse, "r2": r2, "pearson": pearson,
            "rmse_unit_weights": float(np.sqrt(np.mean((x[:, 0] + x[:, 1] - y) ** 2)))}


# --- the box refinement (our addition; RoiDetectorConfig.refine) ------------------------------------

REFINE_FIELDS: tuple[str, ...] = ("refine_mute", "refine_onset", "refine_before", "refine_after", "refine_lateral")


def refine_grid(base: RoiDetectorConfig, kinds: Iterable[str] = ("none", "energy"),
                mute: Iterable[float] = (1.25,), onset: Iterable[float] = (0.3,),
                before: Iterable[float] = (1.0,), after: Iterable[float] = (3.0,),
                lateral: Iterable[float] = (0.0,)) -> list[tuple[dict, RoiDetectorConfig]]:
    """(coordinates, config) of every refinement of ``base``: "none" once (if listed) first,
    then "energy" x mute x onset x before x after x lateral (outer to inner)."""
    kinds = list(kinds)
    for k in kinds:
        if k not in REFINE_KINDS:
            raise ValueError(f"roi.refine: one of {', '.join(REFINE_KINDS)} (got {k!r})")
    if not kinds:
        raise ValueError("roi.refine is empty: list 'none' and/or 'energy'")
    out: list[tuple[dict, RoiDetectorConfig]] = []
    if "none" in kinds:
        out.append(({"refine": "none"}, replace(base, refine="none")))
    if "energy" in kinds:
        values = [list(v) for v in (mute, onset, before, after, lateral)]
        for name, v in zip(REFINE_FIELDS, values):
            if not v:
                raise ValueError(f"roi.{name} is empty")
        for combo in _product(values):
            if combo[1] <= 0 or combo[1] > 1 or combo[2] < 0 or combo[3] <= 0 or combo[4] < 0 or combo[4] > 1:
                raise ValueError(f"roi refinement {dict(zip(REFINE_FIELDS, combo))}: needs 0 < onset <= 1, "
                                 "before >= 0, after > 0, 0 <= lateral <= 1")
            key = {"refine": "energy", **{n: float(c) for n, c in zip(REFINE_FIELDS, combo)}}
            out.append((key, replace(base, **key)))
    return out


def _product(values: list[list]) -> list[tuple]:
    import itertools

    return list(itertools.product(*values))


def evaluate_refinements(samples: Sequence[CalibrationSample], points: Sequence[tuple[dict, RoiDetectorConfig]],
                         on_done: Callable[[int], None] | None = None) -> np.ndarray:
    """Scores (n_samples, n_points, 5), columns as :func:`evaluate_grid`'s (the last two, r_i's
    terms, are the paper's box's whatever the refinement, as in ``roi_reward``), of refinements
    that share everything but the ``refine*`` fields (the entropy box is computed once per
    B-scan). Same boxes as :func:`~pipelines.roi.detector.detect_roi` with each config."""
    from .detector import detect_roi

    if not points:
        return np.zeros((len(samples), 0, 5))
    base = replace(points[0][1], refine="none")
    out = np.zeros((len(samples), len(points), 5))
    for i, smp in enumerate(samples):
        res = detect_roi(smp.bscan, smp.dt, base)
        if res.box is not None:
            b, _ = _prepare(smp.bscan, smp.dt, base)
            env, period, arrival = _envelope_energy(b), dominant_period(smp.bscan), direct_arrival(smp.bscan)
            n_tr, n_s = b.shape
            e = res.box  # r_i's area term is the paper's box's (roi_reward)
            area = ((e[3] - e[1]) / n_s) * ((e[2] - e[0]) / n_tr)
            for k, (_, cfg) in enumerate(points):
                box = res.box if cfg.refine == "none" else refine_box(smp.bscan, b, res.box, cfg, env, period,
                                                                       arrival)
                out[i, k] = (box_iou(box, smp.box), float(apex_hit(box, smp.apex_trace, smp.apex_sample)), 1.0,
                             res.delta_time * res.delta_trace, area)
        if on_done:
            on_done(1)
    return out


@dataclass
class Calibration:
    """The outcome of :func:`calibrate`.

    detector: the chosen RoiDetectorConfig, with the fitted a and b set; point: its grid
    coordinates; table: one dict per grid point (coordinates, mean_iou, hit_rate,
    no_roi_rate), in grid order; best_index: its index in the table; default: the same
    scores for the detector's defaults (RoiDetectorConfig()) on the same samples;
    reward_fit: :func:`fit_reward_weights`' dict; n_samples: B-scans used.
    """

    detector: RoiDetectorConfig
    point: dict
    table: list[dict]
    best_index: int
    default: dict
    reward_fit: dict
    n_samples: int
    refinement: dict | None = None

    @property
    def a(self) -> float:
        return self.detector.a

    @property
    def b(self) -> float:
        return self.detector.b

    @property
    def best(self) -> dict:
        """The chosen point's coordinates and training scores (after the refinement search)."""
        out = {**self.table[self.best_index], **self.point}
        if self.refinement is not None:
            out.update({k: self.refinement["best"][k] for k in ("mean_iou", "hit_rate")})
            out["entropy_box_mean_iou"] = self.table[self.best_index]["mean_iou"]
        return out

    def as_dict(self) -> dict:
        return {"objective": "mean IoU with the truth box (no RoI = 0); ties: apex hit rate, then grid order",
                "n_bscans": self.n_samples, "best": self.best,
                "default_detector": self.default, "reward_fit": self.reward_fit, "table": self.table,
                "refinement": self.refinement}


def calibrate(samples: Sequence[CalibrationSample], alphas: Iterable[float], smooth_samples: Iterable[int],
              smooth_traces: Iterable[int], gains: Iterable[str], workers: int = 1,
              base: RoiDetectorConfig = RoiDetectorConfig(),
              on_done: Callable[[int], None] | None = None,
              thresholds: Iterable[str] = ("upper",), refine: dict | None = None) -> Calibration:
    """Grid-search the detector and fit (a, b) on ``samples`` (module docstring).

    samples: ground-truthed B-scans of one shape and sample interval (one dataset);
    base: the fields not searched; refine: keyword arguments of :func:`refine_grid` (kinds,
    mute, onset, before, after, lateral); when given, step 1b searches the box refinement
    with the chosen entropy detector on the same samples, by the same objective ("none",
    the paper's box, competes). Raises ValueError when there are no samples.
    """
    samples = list(samples)
    if not samples:
        raise ValueError("no calibration samples (the training split has no B-scan with its apex in the window)")
    record_length = samples[0].bscan.shape[1] * samples[0].dt
    points = detector_grid(alphas, smooth_samples, smooth_traces, gains, record_length, base, thresholds)
    d = RoiDetectorConfig()
    default_point = GridPoint(d.alpha, d.smooth_samples, d.smooth_traces, "default", d, d.threshold)
    scores = evaluate_grid(samples, [*points, default_point], workers=workers, on_done=on_done)
    table = _grid_table(scores[:, :-1], points)
    best = choose_detector(scores[:, :-1], points)
    s = scores[:, best, :]  # the paper's (entropy) box: r_i's terms and its IoU, fitted below
    chosen = points[best].config
    point = points[best].key()
    refinement = None
    if refine is not None:
        rpoints = refine_grid(chosen, **refine)
        rscores = evaluate_refinements(samples, rpoints)
        iou = np.round(rscores[:, :, 0].mean(axis=0), 12)
        hit = np.round(rscores[:, :, 1].mean(axis=0), 12)
        rbest = sorted(range(len(rpoints)), key=lambda k: (-iou[k], -hit[k], k))[0]
        chosen = rpoints[rbest][1]
        point = {**point, **rpoints[rbest][0]}
        rtable = [{**key, "mean_iou": float(rscores[:, k, 0].mean()), "hit_rate": float(rscores[:, k, 1].mean())}
                  for k, (key, _) in enumerate(rpoints)]
        refinement = {"best": rtable[rbest], "n_points": len(rpoints),
                      "none": next((r for r in rtable if r["refine"] == "none"), None), "table": rtable}
    fit = fit_reward_weights(s[:, 3], s[:, 4], s[:, 0])
    detector = replace(chosen, a=fit["a"], b=fit["b"])
    default = _grid_table(scores[:, -1:], [default_point])[0]
    return Calibration(detector, point, table, best, default, fit, len(samples), refinement)


def select_samples(items: Iterable[Any], k: int, seed: int) -> list[Any]:
    """A seeded uniform sample of at most k items of a stream (reservoir sampling), in stream
    order; k <= 0 keeps all. Only k items are held at once."""
    items_iter = iter(items)
    if k <= 0:
        return list(items_iter)
    rng = np.random.default_rng(seed)
    reservoir: list[tuple[int, Any]] = []
    for i, item in enumerate(items_iter):
        if i < k:
            reservoir.append((i, item))
        else:
            j = int(rng.integers(0, i + 1))
            if j < k:
                reservoir[j] = (i, item)
    return [item for _, item in sorted(reservoir, key=lambda t: t[0])]


# --- (de)serialising a detector config -----------------------------------------------------------

def detector_config_to_dict(cfg: RoiDetectorConfig) -> dict:
    """JSON-ready dict of a RoiDetectorConfig (preprocess nested, or None)."""
    return dataclasses.asdict(cfg)


# Fields added after format version 1 files were written: absent means the default (the
# behaviour those files were calibrated with).
_OPTIONAL_FIELDS: dict[str, set[str]] = {
    "RoiDetectorConfig": {"refine", "refine_mute", "refine_onset", "refine_before", "refine_after",
                          "refine_lateral"},
}


def _fill(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected an object, got {type(data).__name__}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {', '.join(unknown)}")
    missing = sorted(set(known) - set(data) - _OPTIONAL_FIELDS.get(cls.__name__, set()))
    if missing:
        raise ValueError(f"{where}: missing field(s) {', '.join(missing)}")
    default = cls()
    out = {}
    for name, value in data.items():
        proto = getattr(default, name)
        if value is None and "None" in str(known[name].type):
            out[name] = None
            continue
        if name == "preprocess":
            out[name] = None if value is None else _fill(PreprocessConfig, value, f"{where}.preprocess")
            continue
        if isinstance(proto, bool):
            ok = isinstance(value, bool)
        elif isinstance(proto, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(proto, float):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            value = float(value) if ok else value
        elif isinstance(proto, str):
            ok = isinstance(value, str)
        elif proto is None:  # optional numbers (tz_max_shift, gain_t_ref)
            ok = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))
        else:
            ok = True
        if not ok:
            raise ValueError(f"{where}.{name}: bad value {value!r}")
        out[name] = value
    try:
        return cls(**out)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def detector_config_from_dict(data: dict) -> RoiDetectorConfig:
    """Inverse of :func:`detector_config_to_dict`; ValueError names a missing, unknown or
    ill-typed field."""
    cfg = _fill(RoiDetectorConfig, data, "detector")
    if cfg.threshold not in ("upper", "lower"):
        raise ValueError(f"detector.threshold: must be 'upper' or 'lower' (got {cfg.threshold!r})")
    if not cfg.alpha > 0:
        raise ValueError(f"detector.alpha: must be > 0 (got {cfg.alpha})")
    if cfg.refine not in REFINE_KINDS:
        raise ValueError(f"detector.refine: must be one of {', '.join(REFINE_KINDS)} (got {cfg.refine!r})")
    return cfg
