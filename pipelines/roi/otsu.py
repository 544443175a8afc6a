"""Multi-level Otsu thresholds on a histogram (Otsu 1979; paper's thresholds J1*, J2*).

The values (here: an entropy curve) are binned into ``bins`` equal bins over [min, max];
``classes`` contiguous groups of bins are chosen to maximise the between-class variance
sum_c w_c (mu_c - mu)^2, with w_c the class's probability mass and mu_c its mean bin centre.
The search is exact: a dynamic programme over all partitions of the bins into contiguous
classes (for three classes it visits the same optima as an exhaustive search over bin pairs).
It runs as a compiled loop (``otsu_dp.c``, built once with the system C compiler by
:mod:`pipelines.native_build`; the detector searches twice per window, and the whole threshold
search, histogram included, is 4.9x faster than with the NumPy programme in
``benchmarks/env_step.py``) and falls back to the NumPy programme, with identical results, when
no compiler is available.
"""

from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path

import numpy as np

from pipelines.native_build import load_library

__all__ = ["multi_otsu_thresholds", "histogram", "between_class_variance"]


def histogram(values: np.ndarray, bins: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Probability histogram of ``values`` on ``bins`` equal bins over [min, max].

    Returns (p, edges): p float64 (bins,) summing to 1, edges float64 (bins + 1,).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    counts, edges = np.histogram(v, bins=bins, range=(float(v.min()), float(v.max())))
    return counts / v.size, edges


def between_class_variance(p: np.ndarray, centres: np.ndarray, splits: tuple[int, ...]) -> float:
    """Between-class variance of the histogram ``p`` (bins,) with bin ``centres`` (bins,)
    cut after the bins listed in ``splits`` (increasing indices; class c holds bins
    splits[c-1]+1 .. splits[c]). Empty classes contribute 0. Units: value units squared.
    """
    mu = float(np.sum(p * centres))
    bounds = [-1, *splits, p.size - 1]
    total = 0.0
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        w = float(np.sum(p[lo + 1 : hi + 1]))
        if w > 0.0:
            m = float(np.sum(p[lo + 1 : hi + 1] * centres[lo + 1 : hi + 1])) / w
            total += w * (m - mu) ** 2
    return total


@lru_cache(maxsize=1)
def _native_splits():
    """The compiled ``acgpr_otsu_splits``, or None when it cannot be built."""
    lib = load_library(Path(__file__).with_name("otsu_dp.c"), ["-O2", "-std=c99", "-ffp-contract=off"])
    if lib is None:
        return None
    fn = lib.acgpr_otsu_splits
    fn.argtypes = [ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 5
    fn.restype = None
    return fn


def _cumulative_moments(p: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(W, M), each (bins + 1,): mass and centred first moment of bins 0..k-1 at index k."""
    c = centres - float(np.sum(p * centres))  # centred: better conditioned, same optimum
    return np.concatenate([[0.0], np.cumsum(p)]), np.concatenate([[0.0], np.cumsum(p * c)])


def _best_splits(p: np.ndarray, centres: np.ndarray, classes: int, native: bool = True) -> tuple[int, ...]:
    """Indices of the last bin of each class but the last, maximising the between-class variance
    (``native=False``: always the NumPy programme)."""
    nb = p.size
    W, M = _cumulative_moments(p, centres)
    fn = _native_splits() if native else None
    if fn is not None:
        F = np.empty(classes * nb, dtype=np.float64)
        arg = np.empty(classes * nb, dtype=np.int32)
        splits = np.empty(classes - 1, dtype=np.int32)
        fn(nb, classes, W.ctypes.data, M.ctypes.data, F.ctypes.data, arg.ctypes.data, splits.ctypes.data)
        return tuple(int(s) for s in splits)

    # F[k][b]: best score of bins 0..b split into k+1 classes; arg[k][b]: first bin of the last class
    F = np.full((classes, nb), -np.inf)
    arg = np.zeros((classes, nb), dtype=np.int64)
    w0, m0 = W[1:], M[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        F[0] = np.where(w0 > 0.0, m0 * m0 / np.where(w0 > 0.0, w0, 1.0), 0.0)
    a_idx = np.arange(nb)[:, None]  # first bin of the last class
    b_idx = np.arange(nb)[None, :]  # last bin of the last class
    with np.errstate(divide="ignore", invalid="ignore"):
        w = W[b_idx + 1] - W[a_idx]
        m = M[b_idx + 1] - M[a_idx]
        last = np.where(w > 0.0, m * m / np.where(w > 0.0, w, 1.0), 0.0)  # (a, b)
    for k in range(1, classes):
        prev = np.concatenate([[-np.inf], F[k - 1][:-1]])[:, None]  # F[k-1][a-1]
        score = np.where((a_idx >= k) & (a_idx <= b_idx), prev + last, -np.inf)
        best = np.argmax(score, axis=0)  # first maximiser, as an ascending scan finds
        F[k] = score[best, np.arange(nb)]
        arg[k] = best
        F[k][:k] = -np.inf
    splits = []
    b = nb - 1
    for k in range(classes - 1, 0, -1):
        a = int(arg[k][b])
        splits.append(a - 1)
        b = a - 1
    return tuple(reversed(splits))


def multi_otsu_thresholds(values: np.ndarray, classes: int = 3, bins: int = 256) -> tuple[float, ...]:
    """Otsu thresholds splitting ``values`` into ``classes`` classes (default 3: returns (t1, t2)).

    values: any-shape array of finite numbers (e.g. an entropy curve, nats).
    bins: histogram bins over [min(values), max(values)].
    Returns ``classes - 1`` increasing thresholds, each the upper edge of the last bin of a
    class, so that the classes are exactly ``v < t1``, ``t1 <= v < t2``, ``v >= t2``
    (scikit-image's ``threshold_multiotsu`` returns the centre of that bin instead: half a
    bin width lower). Constant values give every threshold equal to that value (the two
    lower classes are then empty).
    """
    if classes < 2:
        raise ValueError(f"Otsu needs at least 2 classes, got {classes}")
    if bins < classes:
        raise ValueError(f"Otsu needs at least as many bins ({bins}) as classes ({classes})")
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        raise ValueError("Otsu thresholds of an empty array")
    if not np.all(np.isfinite(v)):
        raise ValueError("Otsu thresholds need finite values")
    lo, hi = float(v.min()), float(v.max())
    width = (hi - lo) / bins
    # flat up to round-off (or bins narrower than the floats can tell apart): nothing to split
    if hi - lo <= 1e-12 * max(1.0, abs(hi)) or lo + width == lo or hi - width == hi:
        return tuple([lo] * (classes - 1))
    p, edges = histogram(v, bins)
    centres = 0.5 * (edges[:-1] + edges[1:])
    splits = _best_splits(p, centres, classes)
    return tuple(float(edges[s + 1]) for s in splits)
