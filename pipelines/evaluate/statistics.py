"""Statistics for comparing survey methods on the same episodes (docs/design.md section 9; issue #30).

Pure functions, arrays in and numbers out:

- **Site bootstrap** (:func:`site_bootstrap_rate`, :func:`site_bootstrap_difference`). Episodes
  on one site are not independent: the same scene under the same pipe axis, often the same
  start, so a method that fails on a site tends to fail on every episode there. The episodes
  are grouped by site and the *sites* are resampled with replacement (seeded); each replicate
  pools the episodes of the drawn sites (a site drawn twice counts twice) and computes the
  success rate, or the difference of two methods' rates on the same episodes (paired: both
  methods' outcomes of a drawn site come along together). The interval is the percentile
  interval of the replicates (Efron and Tibshirani 1993, ch. 13). With one episode per site
  it is the ordinary episode bootstrap; the more the outcomes on a site agree, the wider it
  is than a Wilson interval that counts every episode as independent.
- **Exact McNemar test** (:func:`mcnemar_exact`, :func:`discordant_counts`): paired successes
  of two methods on the same episodes; only the discordant episodes count (b: A won and B
  lost, c: A lost and B won). Under H0 (equal success probabilities) b ~ Binomial(b + c, 1/2);
  the two-sided p-value is min(1, 2 P(X <= min(b, c))), 1 when b = c or b + c = 0.
- **Holm's step-down correction** (:func:`holm`): adjusted p-values for a family of m tests
  (Holm 1979): with the p-values sorted ascending, p~_(i) = max_{j <= i} min(1, (m - j + 1) p_(j)),
  returned in the input order; reject H_i at level alpha where p~_i <= alpha (controls the
  family-wise error rate without assuming independence).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["site_groups", "site_bootstrap_rate", "site_bootstrap_difference", "bootstrap_replicates",
           "discordant_counts", "mcnemar_exact", "holm"]


def site_groups(sites) -> tuple[np.ndarray, np.ndarray]:
    """(unique site labels (S,), each episode's group index (n,)) of the episodes' site labels."""
    sites = np.asarray(sites).reshape(-1)
    labels, inverse = np.unique(sites, return_inverse=True)
    return labels, inverse.reshape(-1)


def _per_site_sums(values: np.ndarray, groups: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    sums = np.bincount(groups, weights=values, minlength=n_groups)
    counts = np.bincount(groups, minlength=n_groups).astype(np.float64)
    return sums, counts


def bootstrap_replicates(values, sites, n_boot: int = 2000, seed: int = 0) -> np.ndarray:
    """(n_boot,) replicates of the mean of ``values`` (n,) over episodes, resampling the sites
    ``sites`` (n,) with replacement (module doc). Seeded: the same sites, values and seed give
    the same replicates; two calls with the same ``sites`` and seed draw the same sites, so
    replicates of two methods on the same episodes pair up."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    _, groups = site_groups(sites)
    if values.shape != groups.shape:
        raise ValueError(f"one site per episode: {values.shape[0]} values, {groups.shape[0]} sites")
    if values.size == 0:
        raise ValueError("no episodes to bootstrap")
    if n_boot < 1:
        raise ValueError(f"n_boot must be at least 1 (got {n_boot})")
    n_groups = int(groups.max()) + 1
    sums, counts = _per_site_sums(values, groups, n_groups)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n_groups, size=(int(n_boot), n_groups))
    return sums[draws].sum(axis=1) / counts[draws].sum(axis=1)


def _percentile_interval(replicates: np.ndarray, level: float) -> tuple[float, float]:
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1) (got {level})")
    lo, hi = np.quantile(replicates, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def site_bootstrap_rate(success, sites, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> dict:
    """The success rate of episodes ``success`` (n,) bool (or values in [0, 1]) on sites
    ``sites`` (n,) with its site-bootstrap percentile interval: ``{"rate", "ci", "n_episodes",
    "n_sites", "n_boot", "level"}``."""
    success = np.asarray(success, dtype=np.float64).reshape(-1)
    reps = bootstrap_replicates(success, sites, n_boot, seed)
    return {"rate": float(success.mean()), "ci": _percentile_interval(reps, level),
            "n_episodes": int(success.size), "n_sites": int(site_groups(sites)[0].size), "n_boot": int(n_boot),
            "level": float(level)}


def site_bootstrap_difference(success_a, success_b, sites, n_boot: int = 2000, seed: int = 0,
                              level: float = 0.95) -> dict:
    """Rate of A minus rate of B on the same episodes (``success_a``, ``success_b`` (n,) on
    ``sites`` (n,)) with its paired site-bootstrap percentile interval: ``{"difference", "ci",
    "rate_a", "rate_b", "n_episodes", "n_sites", "n_boot", "level"}``."""
    a = np.asarray(success_a, dtype=np.float64).reshape(-1)
    b = np.asarray(success_b, dtype=np.float64).reshape(-1)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes needed: {a.shape[0]} episodes of A, {b.shape[0]} of B")
    reps = bootstrap_replicates(a - b, sites, n_boot, seed)
    return {"difference": float(a.mean() - b.mean()), "ci": _percentile_interval(reps, level),
            "rate_a": float(a.mean()), "rate_b": float(b.mean()), "n_episodes": int(a.size),
            "n_sites": int(site_groups(sites)[0].size), "n_boot": int(n_boot), "level": float(level)}


def discordant_counts(success_a, success_b) -> tuple[int, int]:
    """(b, c): episodes A won and B lost, episodes A lost and B won (paired, same episodes)."""
    a = np.asarray(success_a, dtype=bool).reshape(-1)
    b = np.asarray(success_b, dtype=bool).reshape(-1)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes needed: {a.shape[0]} episodes of A, {b.shape[0]} of B")
    return int(np.sum(a & ~b)), int(np.sum(~a & b))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact (binomial) McNemar p-value of discordant counts ``b``, ``c`` (module
    doc): min(1, 2 sum_{k <= min(b, c)} C(b + c, k) / 2^(b + c)); 1 for b + c = 0."""
    b, c = int(b), int(c)
    if b < 0 or c < 0:
        raise ValueError(f"discordant counts must be >= 0 (got {b}, {c})")
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1))
    # exact integer arithmetic up to the one division (n of a few thousand is fine)
    return float(min(1.0, 2 * tail / 2 ** n))


def holm(pvalues) -> np.ndarray:
    """Holm's step-down adjusted p-values (module doc), float64 in the input's order."""
    p = np.asarray(pvalues, dtype=np.float64).reshape(-1)
    if p.size == 0:
        return p.copy()
    if np.any((p < 0) | (p > 1)) or not np.all(np.isfinite(p)):
        raise ValueError("p-values must lie in [0, 1]")
    m = p.size
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted
