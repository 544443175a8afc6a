"""Tests of the Peplinski soil model (pipelines.physics.peplinski)."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from pipelines.physics.model import ModelError
from pipelines.physics.peplinski import (
    EPS_INF_WATER,
    EPS_S_WATER,
    TAU_WATER,
    peplinski_at,
    peplinski_materials,
    water_fraction_bins,
)


def test_design_check_values():
    # docs/design.md section 4: gprMax 4's values for S = C = 0.5, rho_b 2.0, rho_s 2.66, mv 0.21265.
    eps_inf, delta, sigma = peplinski_at(0.5, 0.5, 2.0, 2.66, 0.21265)
    assert eps_inf == pytest.approx(10.1009, rel=1e-5)
    assert sigma == pytest.approx(0.0737926, rel=1e-5)
    assert delta == pytest.approx(7.57011, rel=1e-5)
    assert isinstance(eps_inf, float)


def test_water_constants():
    assert EPS_INF_WATER == 4.9
    assert EPS_S_WATER == pytest.approx(78.2389, rel=1e-6)
    assert TAU_WATER == pytest.approx(8.0994e-12, rel=1e-5)


def test_wetter_soil_has_higher_permittivity_and_conductivity():
    mv = np.linspace(0.01, 0.3, 30)
    for sand, clay in [(0.3, 0.1), (0.5, 0.5), (0.9, 0.05), (0.1, 0.9)]:
        eps_inf, delta, sigma = peplinski_at(sand, clay, 2.0, 2.66, mv)
        assert eps_inf.shape == mv.shape
        assert np.all(np.diff(eps_inf + delta) > 0)  # static permittivity
        assert np.all(np.diff(delta) > 0)
        assert np.all(np.diff(sigma) > 0)
        assert np.all(eps_inf > 1.0) and np.all(sigma > 0)


def test_vectorised_equals_scalar():
    mv = np.array([[0.02, 0.1], [0.15, 0.2]])
    arr = peplinski_at(0.3, 0.1, 1.8, 2.66, mv)
    for idx in np.ndindex(mv.shape):
        one = peplinski_at(0.3, 0.1, 1.8, 2.66, float(mv[idx]))
        for a, b in zip(arr, one):
            assert a[idx] == pytest.approx(b, rel=1e-14)


def _peplinski_in_python_floats(sand, clay, rho_b, rho_s, mv):
    """The Peplinski mixture of the module restated with Python floats only, every power
    through the C library's pow: what numpy's float64 power gives on a CPU without AVX-512."""
    from pipelines.physics.peplinski import ALPHA, MIXING_FREQUENCY

    eps_sand = (1.01 + 0.44 * rho_s) ** 2 - 0.062
    beta1 = 1.2748 - 0.519 * sand - 0.152 * clay
    beta2 = 1.33797 - 0.603 * sand - 0.166 * clay
    sigma_f = 0.0467 + 0.2204 * rho_b - 0.411 * sand + 0.6614 * clay
    wt = 2.0 * math.pi * MIXING_FREQUENCY * TAU_WATER
    eps_w = EPS_INF_WATER + (EPS_S_WATER - EPS_INF_WATER) / (1.0 + wt * wt)
    base = 1.0 + (rho_b / rho_s) * (eps_sand ** ALPHA - 1.0)
    eps_real = 1.15 * (base + mv ** beta1 * eps_w ** ALPHA - mv) ** (1.0 / ALPHA) - 0.68
    weight = mv ** (beta2 / ALPHA)
    eps_inf = eps_real - weight * (EPS_S_WATER - EPS_INF_WATER)
    return eps_inf, eps_real - eps_inf, weight * sigma_f * (rho_s - rho_b) / (rho_s * mv)


def test_arrays_give_the_same_bits_as_python_floats_on_any_cpu():
    # numpy's float64 power is a SIMD routine on AVX-512 CPUs that differs in the last bit from
    # the C library's pow for some inputs (docs/robustness.md, "The same numbers on every CPU"):
    # the soils' values, and with them scene line lengths and truth times, moved between machines
    mv = np.linspace(0.001, 0.4, 2_000)
    for sand, clay, rho_b in [(0.5, 0.5, 2.0), (0.9, 0.05, 1.6), (0.1, 0.9, 1.9), (0.7022, 0.1047, 1.8)]:
        got = peplinski_at(sand, clay, rho_b, 2.66, mv)
        for k in (0, 17, 999, 1999):
            assert peplinski_at(sand, clay, rho_b, 2.66, float(mv[k]))[0] == got[0][k]
        want = [_peplinski_in_python_floats(sand, clay, rho_b, 2.66, float(m)) for m in mv]
        for part in range(3):
            np.testing.assert_array_equal(got[part], [w[part] for w in want])


def test_bins_are_midpoints():
    np.testing.assert_allclose(water_fraction_bins(0.0, 0.2, 4), [0.025, 0.075, 0.125, 0.175])
    np.testing.assert_allclose(water_fraction_bins(0.001, 0.25, 1), [0.1255])
    np.testing.assert_allclose(water_fraction_bins(0.1, 0.1, 3), [0.1, 0.1, 0.1])

    mats = peplinski_materials("loam", 0.3, 0.1, 2.0, 2.66, 0.001, 0.25, 5)
    assert [m.name for m in mats] == [f"loam_{k}" for k in range(5)]
    mids = 0.001 + (np.arange(5) + 0.5) * (0.249 / 5)
    eps_inf, delta, sigma = peplinski_at(0.3, 0.1, 2.0, 2.66, mids)
    for k, m in enumerate(mats):
        assert m.dispersive and len(m.poles) == 1
        assert m.eps_r == pytest.approx(eps_inf[k], rel=1e-12)
        assert m.sigma == pytest.approx(sigma[k], rel=1e-12)
        assert m.poles[0].delta_eps == pytest.approx(delta[k], rel=1e-12)
        assert m.poles[0].tau == TAU_WATER
    # driest first
    assert [m.eps_r for m in mats] == sorted(m.eps_r for m in mats)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(sand=-0.1), "sand"),
        (dict(sand=1.2, clay=0.0), "sand"),
        (dict(clay=1.5), "clay"),
        (dict(sand=0.7, clay=0.4), "sand + clay"),
        (dict(bulk_density=0.0), "bulk_density"),
        (dict(sand_density=-1.0), "sand_density"),
        (dict(bulk_density=2.7, sand_density=2.66), "bulk_density"),
        (dict(bulk_density=float("nan")), "bulk_density"),
        (dict(mv_lo=-0.01), "mv_lo"),
        (dict(mv_hi=0.0, mv_lo=0.0), "mv_hi"),
        (dict(mv_hi=1.0), "mv_hi"),
        (dict(mv_lo=0.3, mv_hi=0.2), "mv_lo"),
        (dict(n=0), "number of materials n"),
        (dict(n=2.5), "number of materials n"),
        (dict(name=""), "name"),
    ],
)
def test_bad_input_names_parameter(kwargs, word):
    args = dict(name="s", sand=0.3, clay=0.1, bulk_density=2.0, sand_density=2.66,
                mv_lo=0.001, mv_hi=0.25, n=4)
    args.update(kwargs)
    with pytest.raises(ModelError, match=word.replace("+", r"\+")):
        peplinski_materials(**args)


def test_peplinski_at_rejects_bad_water_fraction():
    for mv in (0.0, -0.1, 1.0, np.array([0.1, 0.0])):
        with pytest.raises(ModelError, match="mv"):
            peplinski_at(0.3, 0.1, 2.0, 2.66, mv)


@pytest.fixture
def gprmax_materials(monkeypatch):
    """gprMax's PeplinskiSoil.calculate_properties on a stand-in grid (the oracle)."""
    pytest.importorskip("gprMax")
    import gprMax.config as config
    from gprMax.materials import PeplinskiSoil

    model_cfg = types.SimpleNamespace(mode="2D TMz", ompthreads=1, materials={"maxpoles": 0},
                                      dispersive_averaging=False)
    sim_cfg = types.SimpleNamespace(get_model_config=lambda: model_cfg,
                                    dtypes={"float_or_double": np.float64})
    monkeypatch.setattr(config, "sim_config", sim_cfg)

    def build(sand, clay, rho_b, rho_s, lo, hi, n):
        grid = types.SimpleNamespace(materials=[])
        PeplinskiSoil("soil", sand, clay, rho_b, rho_s, (lo, hi)).calculate_properties(n, grid)
        return grid.materials

    return build


@pytest.mark.parametrize(
    "soil",
    [
        (0.5, 0.5, 2.0, 2.66, 0.001, 0.25, 5),
        (0.3, 0.1, 2.0, 2.66, 0.001, 0.25, 10),
        (0.9, 0.05, 1.6, 2.65, 0.05, 0.35, 3),
        (0.1, 0.9, 1.3, 2.7, 0.0, 0.4, 7),
        (0.2, 0.6, 1.5, 2.66, 0.12, 0.12, 2),
    ],
)
def test_matches_gprmax(gprmax_materials, soil):
    ref = gprmax_materials(*soil)
    ours = peplinski_materials("soil", *soil)
    assert len(ref) == len(ours) == soil[-1]
    for r, m in zip(ref, ours):
        assert m.eps_r == pytest.approx(float(r.er), rel=1e-6)
        assert m.sigma == pytest.approx(float(r.se), rel=1e-6)
        assert m.poles[0].delta_eps == pytest.approx(float(r.deltaer[0]), rel=1e-6)
        assert m.poles[0].tau == pytest.approx(float(r.tau[0]), rel=1e-6)
