"""cells.round_half_down, the one coordinate-to-cell rounding (the .in reader and the engine use it),
against decimal ROUND_HALF_DOWN, and its saturation on values no grid holds."""

from __future__ import annotations

from decimal import ROUND_HALF_DOWN, Decimal

import numpy as np

from pipelines.physics import cells


def decimal_half_down(v: float) -> int:
    """gprMax's rule: the exact binary value, nearest integer, exact halves towards zero."""
    return int(Decimal(v).quantize(Decimal("1"), rounding=ROUND_HALF_DOWN))


def sample_values() -> np.ndarray:
    rng = np.random.default_rng(1234)
    halves = np.arange(0, 200) + 0.5
    near = np.concatenate([np.nextafter(halves, 0), np.nextafter(halves, np.inf)])
    ints = np.arange(0.0, 200.0)
    near_ints = np.concatenate([np.nextafter(ints[1:], 0), np.nextafter(ints, np.inf)])
    # coordinate / cell-size ratios as the readers form them
    coords = np.round(np.arange(0, 1200) * 0.0005, 4)
    ratios = np.concatenate([coords / d for d in (0.002, 0.001, 0.0001, 0.0025, 0.003, 0.25)])
    return np.concatenate([halves, near, ints, near_ints, ratios,
                           [0.17 / 0.002, 0.147 / 0.003, 84.99999999999999, 0.0, 0.49],
                           rng.uniform(0, 1000, 2000)])


def test_known_cases():
    # quotients a hair below a whole number must round up to it
    assert 0.147 / 0.003 == 48.99999999999999 and 0.011 / 0.0001 == 109.99999999999999
    for f in (cells.round_half_down,):
        assert f(0.17 / 0.002) == 85
        assert f(0.147 / 0.003) == 49 and f(0.011 / 0.0001) == 110
        assert f(84.99999999999999) == 85
        assert [f(v) for v in (0.0, 0.5, 1.5, 2.5, 2.5000001, 2.51, 3.49, 84.5)] == \
            [0, 0, 1, 2, 3, 3, 3, 84]
        assert f(np.nextafter(2.5, np.inf)) == 3  # a hair above a half rounds up
        assert f(np.nextafter(2.5, 0)) == 2


def test_matches_decimal_for_non_negative_values():
    vals = sample_values()
    assert (vals >= 0).all()
    got = cells.round_half_down(vals)
    assert isinstance(got, np.ndarray) and got.shape == vals.shape
    assert np.issubdtype(got.dtype, np.integer)
    want = np.array([decimal_half_down(float(v)) for v in vals])
    assert np.array_equal(got, want)
    # scalars come back as Python ints, equal to the array results
    for v in vals[::37]:
        r = cells.round_half_down(float(v))
        assert type(r) is int and r == decimal_half_down(float(v))


def test_negative_values_round_halves_towards_zero():
    vals = -sample_values()
    want = np.array([decimal_half_down(float(v)) for v in vals])
    assert np.array_equal(cells.round_half_down(vals), want)


def test_vectorised_shapes():
    a = np.array([[0.5, 1.5], [2.5, 84.99999999999999]])
    assert cells.round_half_down(a).tolist() == [[0, 1], [2, 85]]
    assert cells.round_half_down(np.float64(3.5)) == 3
    assert cells.round_half_down(7) == 7


def test_saturates_instead_of_overflowing():
    big = cells.INDEX_LIMIT
    assert cells.round_half_down(float("inf")) == big and cells.round_half_down(-float("inf")) == -big
    assert cells.round_half_down(float("nan")) == big and cells.round_half_down(1e308) == big
    assert cells.round_half_down(np.array([1e300, -1e300, 2.5])).tolist() == [big, -big, 2]
