"""Statistics for comparing survey methods (pipelines/evaluate/statistics.py; docs/design.md
section 9): the site bootstrap, the exact McNemar test and Holm's correction, on known counts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.evaluate.statistics import (bootstrap_replicates, discordant_counts, holm, mcnemar_exact,
                                           site_bootstrap_difference, site_bootstrap_rate)


def binomial_two_sided(b: int, c: int) -> float:
    """The exact McNemar p-value by its definition: twice the smaller binomial tail, at most 1."""
    n = b + c
    tail = sum(math.comb(n, k) for k in range(min(b, c) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def test_mcnemar_on_known_counts():
    # b = 10, c = 2: 2 * (C(12,0) + C(12,1) + C(12,2)) / 2^12 = 2 * 79 / 4096
    assert mcnemar_exact(10, 2) == pytest.approx(2 * 79 / 4096, rel=1e-12)
    assert mcnemar_exact(10, 2) == pytest.approx(binomial_two_sided(10, 2), rel=1e-12)
    assert mcnemar_exact(2, 10) == mcnemar_exact(10, 2)  # symmetric
    for k in (0, 1, 7, 40):
        assert mcnemar_exact(k, k) == 1.0  # b = c: no evidence either way
    assert mcnemar_exact(5, 0) == pytest.approx(2 / 32)
    for b, c in ((3, 9), (0, 13), (25, 40), (100, 70)):
        assert mcnemar_exact(b, c) == pytest.approx(binomial_two_sided(b, c), rel=1e-12)
    with pytest.raises(ValueError):
        mcnemar_exact(-1, 2)


def test_mcnemar_matches_scipy_binomtest():
    stats = pytest.importorskip("scipy.stats")
    for b, c in ((10, 2), (3, 9), (0, 13), (25, 40), (17, 17), (1, 0)):
        ref = stats.binomtest(b, b + c, 0.5, alternative="two-sided").pvalue
        assert mcnemar_exact(b, c) == pytest.approx(ref, rel=1e-9, abs=1e-15)


def test_discordant_counts():
    a = np.array([1, 1, 0, 0, 1, 1, 0], bool)
    b = np.array([1, 0, 1, 0, 0, 0, 0], bool)
    assert discordant_counts(a, b) == (3, 1)
    with pytest.raises(ValueError):
        discordant_counts(a, b[:3])


def holm_by_definition(p):
    """Holm's adjusted p-values straight from the definition (an O(m^2) loop)."""
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    adj = [0.0] * m
    for rank, i in enumerate(order):
        adj[i] = max(min(1.0, (m - j) * p[order[j]]) for j in range(rank + 1))
    return adj


def test_holm_textbook_example():
    p = [0.01, 0.04, 0.03, 0.005]
    got = holm(p)
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> running max 0.06
    np.testing.assert_allclose(got, [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    np.testing.assert_allclose(got, holm_by_definition(p), rtol=1e-12)


def test_holm_is_monotone_capped_and_matches_the_definition():
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = rng.uniform(0, 0.3, size=int(rng.integers(1, 9)))
        adj = holm(p)
        np.testing.assert_allclose(adj, holm_by_definition(list(p)), rtol=1e-12)
        order = np.argsort(p)
        assert np.all(np.diff(adj[order]) >= -1e-15)  # monotone in the raw p-values
        assert np.all(adj >= p) and np.all(adj <= 1)
    assert holm([0.5, 0.9]).tolist() == [1.0, 1.0]  # capped at 1
    assert holm([]).size == 0
    with pytest.raises(ValueError):
        holm([0.1, 1.2])


def test_site_bootstrap_is_seeded_and_contains_the_rate():
    rng = np.random.default_rng(0)
    sites = np.repeat(np.arange(20), 5)
    success = rng.random(100) < 0.6
    r1 = site_bootstrap_rate(success, sites, n_boot=500, seed=4)
    r2 = site_bootstrap_rate(success, sites, n_boot=500, seed=4)
    assert r1 == r2 and r1["n_sites"] == 20 and r1["n_episodes"] == 100
    lo, hi = r1["ci"]
    assert lo <= r1["rate"] <= hi and r1["rate"] == pytest.approx(success.mean())
    assert site_bootstrap_rate(success, sites, n_boot=500, seed=5)["ci"] != r1["ci"]
    # every replicate pools whole sites: with all-equal outcomes there is no spread at all
    assert site_bootstrap_rate(np.ones(100, bool), sites, n_boot=50)["ci"] == (1.0, 1.0)


def test_site_bootstrap_widens_when_a_site_decides_all_its_episodes():
    sites = np.repeat(np.arange(30), 10)  # 30 sites x 10 episodes
    correlated = np.repeat(np.arange(30) % 2 == 0, 10)  # each site all wins or all losses: rate 0.5
    independent = np.tile(np.arange(10) % 2 == 0, 30)  # every site half its episodes: rate 0.5
    assert correlated.mean() == independent.mean() == 0.5
    wide = site_bootstrap_rate(correlated, sites, n_boot=2000, seed=1)["ci"]
    narrow = site_bootstrap_rate(independent, sites, n_boot=2000, seed=1)["ci"]
    assert wide[1] - wide[0] > 0.25  # like 30 coin flips: +-0.18
    assert narrow == (0.5, 0.5)  # every site has the same rate: resampling sites changes nothing
    # shuffled independent outcomes: narrower than the perfectly correlated ones
    rng = np.random.default_rng(2)
    shuffled = rng.permutation(correlated)
    mid = site_bootstrap_rate(shuffled, sites, n_boot=2000, seed=1)["ci"]
    assert mid[1] - mid[0] < 0.6 * (wide[1] - wide[0])


def test_site_bootstrap_difference_is_paired():
    sites = np.repeat(np.arange(25), 4)
    rng = np.random.default_rng(7)
    a = rng.random(100) < 0.5
    same = site_bootstrap_difference(a, a, sites, n_boot=300)
    assert same["difference"] == 0.0 and same["ci"] == (0.0, 0.0)  # paired: identical methods never differ
    b = a.copy()
    b[:10] = False  # B loses 10 episodes A may have won
    d = site_bootstrap_difference(a, b, sites, n_boot=1000, seed=3)
    assert d["difference"] == pytest.approx(a.mean() - b.mean())
    assert d["ci"][0] >= 0.0 and d["ci"][0] <= d["difference"] <= d["ci"][1]
    # the replicates of each method alone pair up with the difference's
    ra = bootstrap_replicates(a, sites, 200, seed=9)
    rb = bootstrap_replicates(b, sites, 200, seed=9)
    np.testing.assert_allclose(ra - rb, bootstrap_replicates(a.astype(float) - b, sites, 200, seed=9))
    with pytest.raises(ValueError):
        site_bootstrap_difference(a, b[:5], sites)
