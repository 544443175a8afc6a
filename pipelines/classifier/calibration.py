"""Calibrating the material classifier's probabilities: temperature scaling and the
expected calibration error (docs/design.md section 12: a belief fused over several windows
needs probabilities that mean what they say).

Temperature scaling divides every logit by one positive T fitted on held-out data (the val
split) by minimising the negative log-likelihood; the arg-max, so the accuracy, is unchanged.
Because softmax(log p / T) = softmax(z / T) for any logits z with p = softmax(z), the
functions take probabilities (N, K) and work on their logarithms.

Fusing views: V calibrated looks at one pipe combine as log p(m | views) = (V_eff / V) * sum
of their log-probabilities + const (a uniform prior), where V_eff = 1 + tau (V - 1) is the
number of independent views they are worth. Views of one pipe are not independent, so tau in
[0, 1] (1: independent, the product of the views; 0: V views worth one, their geometric mean)
is fitted on the val split's scenes, each seen at several frequencies, by minimising the
fused posteriors' NLL. One view is its own posterior whatever tau is.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar

__all__ = ["apply_temperature", "fit_temperature", "negative_log_likelihood", "expected_calibration_error",
           "reliability_bins", "calibration_report", "fuse_log_probabilities", "fit_tempering", "fusion_report",
           "TAU_BOUNDS"]

_TINY = 1e-12
#: the temperatures searched (log-uniform bounds): a factor 20 either way of T = 1
T_BOUNDS = (0.05, 20.0)
#: the independence corrections searched by :func:`fit_tempering`
TAU_BOUNDS = (0.0, 1.0)


def apply_temperature(probs: np.ndarray, temperature: float) -> np.ndarray:
    """Probabilities (N, K) rescaled as softmax(log p / T); T > 1 flattens, T < 1 sharpens."""
    if not temperature > 0:
        raise ValueError(f"temperature must be positive (got {temperature})")
    z = np.log(np.clip(np.asarray(probs, dtype=np.float64), _TINY, None)) / temperature
    z -= z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def negative_log_likelihood(probs: np.ndarray, labels: np.ndarray) -> float:
    """Mean -log p[label] over the N rows (nats)."""
    p = np.asarray(probs, dtype=np.float64)
    return float(-np.mean(np.log(np.clip(p[np.arange(len(p)), np.asarray(labels)], _TINY, None))))


def fit_temperature(probs: np.ndarray, labels: np.ndarray) -> float:
    """The T in ``T_BOUNDS`` that minimises the NLL of ``apply_temperature(probs, T)`` on
    (probs (N, K), labels (N,) int); 1.0 for an empty set."""
    labels = np.asarray(labels)
    if len(labels) == 0:
        return 1.0
    res = minimize_scalar(lambda log_t: negative_log_likelihood(apply_temperature(probs, float(np.exp(log_t))),
                                                                labels),
                          bounds=tuple(np.log(T_BOUNDS)), method="bounded", options={"xatol": 1e-4})
    return float(np.exp(res.x))


def reliability_bins(probs: np.ndarray, labels: np.ndarray, n_bins: int = 10) -> list[dict]:
    """Equal-width bins of the top-class confidence over [1/K, 1]: per bin its edges, count,
    mean confidence and accuracy (None where empty)."""
    p = np.asarray(probs, dtype=np.float64)
    conf, pred = p.max(axis=1), p.argmax(axis=1)
    correct = pred == np.asarray(labels)
    edges = np.linspace(1.0 / p.shape[1], 1.0, n_bins + 1)
    idx = np.clip(np.searchsorted(edges, conf, side="right") - 1, 0, n_bins - 1)
    out = []
    for b in range(n_bins):
        m = idx == b
        out.append({"low": float(edges[b]), "high": float(edges[b + 1]), "count": int(m.sum()),
                    "confidence": float(conf[m].mean()) if m.any() else None,
                    "accuracy": float(correct[m].mean()) if m.any() else None})
    return out


def expected_calibration_error(probs: np.ndarray, labels: np.ndarray, n_bins: int = 10) -> float:
    """Sum over the bins of :func:`reliability_bins` of (count / N) |accuracy - confidence|."""
    bins = reliability_bins(probs, labels, n_bins)
    n = sum(b["count"] for b in bins)
    if n == 0:
        return 0.0
    return float(sum(b["count"] / n * abs(b["accuracy"] - b["confidence"]) for b in bins if b["count"]))


def calibration_report(val_probs: np.ndarray, val_labels: np.ndarray, eval_probs: np.ndarray,
                       eval_labels: np.ndarray, n_bins: int = 10) -> dict:
    """Fit T on the val set; ECE, NLL and reliability bins of the evaluated set before and after."""
    t = fit_temperature(val_probs, val_labels)
    after = apply_temperature(eval_probs, t)
    return {"temperature": t, "fitted_on": "val", "n_bins": n_bins,
            "ece_before": expected_calibration_error(eval_probs, eval_labels, n_bins),
            "ece_after": expected_calibration_error(after, eval_labels, n_bins),
            "nll_before": negative_log_likelihood(eval_probs, eval_labels),
            "nll_after": negative_log_likelihood(after, eval_labels),
            "val_ece_before": expected_calibration_error(val_probs, val_labels, n_bins),
            "val_ece_after": expected_calibration_error(apply_temperature(val_probs, t), val_labels, n_bins),
            "reliability_before": reliability_bins(eval_probs, eval_labels, n_bins),
            "reliability_after": reliability_bins(after, eval_labels, n_bins)}


def fuse_log_probabilities(log_probs: np.ndarray, tempering: float = 1.0) -> np.ndarray:
    """The fused posterior (K,) of views' log-probabilities (V, K): softmax((V_eff / V) * sum
    over views) with V_eff = 1 + tau (V - 1) (module doc), a uniform prior; uniform (1/K) for
    no views, the view itself for one. ``tempering`` tau in [0, 1]."""
    if not 0 <= tempering <= 1:
        raise ValueError(f"tempering must lie in [0, 1] (got {tempering})")
    lp = np.asarray(log_probs, dtype=np.float64)
    if lp.ndim != 2:
        raise ValueError(f"log_probs must be (views, classes) (got shape {lp.shape})")
    if lp.shape[0] == 0:
        return np.full(lp.shape[1], 1.0 / lp.shape[1])
    v = lp.shape[0]
    z = ((1.0 + tempering * (v - 1)) / v) * lp.sum(axis=0)
    z -= z.max()
    e = np.exp(z)
    return e / e.sum()


def fit_tempering(probs: np.ndarray, labels: np.ndarray, groups: np.ndarray) -> float:
    """The tau in ``TAU_BOUNDS`` that minimises the mean NLL of the fused posteriors of the
    groups (views of one scene: ``groups`` (N,) ids) with two or more views, from calibrated
    probabilities (N, K) and labels (N,); 1.0 when no group has two views."""
    p = np.log(np.clip(np.asarray(probs, dtype=np.float64), _TINY, None))
    labels, groups = np.asarray(labels), np.asarray(groups)
    sets = []
    for g in np.unique(groups):
        m = groups == g
        if m.sum() >= 2 and len(np.unique(labels[m])) == 1:
            sets.append((p[m], int(labels[m][0])))
    if not sets:
        return 1.0

    def nll(tau: float) -> float:
        return float(-np.mean([np.log(max(fuse_log_probabilities(lp, tau)[y], _TINY)) for lp, y in sets]))

    res = minimize_scalar(nll, bounds=TAU_BOUNDS, method="bounded", options={"xatol": 1e-3})
    # the bounded search does not try the ends: keep an end that is better
    return float(min((res.x, *TAU_BOUNDS), key=nll))


def fusion_report(val_probs: np.ndarray, val_labels: np.ndarray, val_groups: np.ndarray, eval_probs: np.ndarray,
                  eval_labels: np.ndarray, eval_groups: np.ndarray, metal_class: int | None = None) -> dict:
    """Fit tau on the val groups (calibrated probabilities); on the evaluated set's groups the
    accuracy and NLL of one view (every view scored alone) against the fused posterior of the
    group's views, with tau and with independent views (tau = 1); with ``metal_class`` (the
    metal column) also the metal vs non-metal accuracy of each."""
    tau = fit_tempering(val_probs, val_labels, val_groups)
    p, y, g = np.asarray(eval_probs, dtype=np.float64), np.asarray(eval_labels), np.asarray(eval_groups)
    lp = np.log(np.clip(p, _TINY, None))
    fused = {"tau": [], "independent": []}
    labels, sizes = [], []
    for k in np.unique(g):
        m = g == k
        if len(np.unique(y[m])) != 1:
            continue
        labels.append(int(y[m][0]))
        sizes.append(int(m.sum()))
        fused["tau"].append(fuse_log_probabilities(lp[m], tau))
        fused["independent"].append(fuse_log_probabilities(lp[m], 1.0))
    def scores(q: np.ndarray, t: np.ndarray) -> dict:
        if not len(t):
            return {"accuracy": None, "nll": None}
        out = {"accuracy": float((q.argmax(1) == t).mean()), "nll": negative_log_likelihood(q, t)}
        if metal_class is not None:
            out["metal_vs_nonmetal_accuracy"] = float(((q.argmax(1) == metal_class) == (t == metal_class)).mean())
        return out

    out = {"tempering": tau, "fitted_on": "val", "groups": len(labels),
           "mean_views": float(np.mean(sizes)) if sizes else None, "one_view": scores(p, y)}
    for name, post in fused.items():
        out[f"fused_{name}"] = scores(np.array(post).reshape(len(labels), p.shape[1]), np.array(labels, dtype=int))
    return out
