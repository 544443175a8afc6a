"""Tests of the fractal fields and surfaces (pipelines.physics.fractal)."""

from __future__ import annotations

import types

import numpy as np
import pytest

from pipelines.physics.fractal import bin_field, fractal_field, fractal_surface, rough_surface_heights
from pipelines.physics.model import ModelError


def radial_power_slope(field: np.ndarray, kmin: int, kmax: int) -> float:
    """Log-log slope of the annulus-averaged power spectrum of a square field."""
    n = field.shape[0]
    power = np.abs(np.fft.fft2(field)) ** 2
    k = np.fft.fftfreq(n) * n
    kr = np.hypot(*np.meshgrid(k, k, indexing="ij"))
    rings = np.arange(kmin, kmax)
    mean_power = np.array([power[(kr >= a) & (kr < a + 1)].mean() for a in rings])
    return float(np.polyfit(np.log(rings + 0.5), np.log(mean_power), 1)[0])


def test_shape_dtype_and_determinism():
    a = fractal_field((48, 32), 1.5, (1.0, 1.0), 42)
    b = fractal_field((48, 32), 1.5, (1.0, 1.0), 42)
    c = fractal_field((48, 32), 1.5, (1.0, 1.0), 43)
    assert a.shape == (48, 32) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert abs(a.mean()) < 1e-12 * np.abs(a).max()  # DC removed
    # different fields -> different material maps
    assert np.count_nonzero(bin_field(a, 5) != bin_field(c, 5)) > 0.3 * a.size


@pytest.mark.parametrize("dimension", [1.0, 1.5, 2.0])
def test_power_spectrum_slope_is_minus_two_d(dimension):
    field = fractal_field((256, 256), dimension, (1.0, 1.0), 7, weight_z=0.0)
    assert radial_power_slope(field, 4, 100) == pytest.approx(-2.0 * dimension, abs=0.1)
    # the default out-of-plane weight only bends the lowest frequencies
    field = fractal_field((256, 256), dimension, (1.0, 1.0), 7)
    assert radial_power_slope(field, 4, 100) == pytest.approx(-2.0 * dimension, abs=0.1)


def test_weighting_stretches_the_field():
    # A larger x weighting damps x frequencies: the field varies more slowly along x.
    f = fractal_field((128, 128), 1.5, (4.0, 1.0), 3)
    gx = np.mean(np.diff(f, axis=0) ** 2)
    gy = np.mean(np.diff(f, axis=1) ** 2)
    assert gx < 0.5 * gy


def test_bin_field_gprmax_rule():
    # n edges from min to max; a value joins the first edge at or above it.
    values = np.r_[0.0, (np.arange(900) + 0.5) / 900]  # no value near an edge k * max / 9
    idx = bin_field(values, 10)
    assert idx.dtype == np.int64
    counts = np.bincount(idx, minlength=10)
    assert counts.tolist() == [1] + [100] * 9
    assert idx[0] == 0 and idx[-1] == 9
    # fractal field: all in range, minimum alone in bin 0, every bin used
    f = fractal_field((64, 64), 1.2, (1.0, 1.0), 5)
    idx = bin_field(f, 6)
    assert idx.min() == 0 and idx.max() == 5
    assert np.count_nonzero(idx == 0) == np.count_nonzero(f == f.min()) == 1
    assert np.all(np.bincount(idx.ravel(), minlength=6)[1:] > 0)


def test_bin_field_equal_rule_and_edge_cases():
    values = np.linspace(0.0, 1.0, 1000)
    counts = np.bincount(bin_field(values, 10, rule="equal"), minlength=10)
    assert counts.tolist() == [100] * 10
    assert np.all(bin_field(np.full((3, 4), 2.5), 5) == 0)
    assert np.all(bin_field(np.full((3, 4), 2.5), 5, rule="equal") == 0)
    assert np.all(bin_field(values, 1) == 0)
    with pytest.raises(ModelError, match="bins"):
        bin_field(values, 0)
    with pytest.raises(ModelError, match="rule"):
        bin_field(values, 3, rule="quantile")


def test_fractal_surface_normalisation():
    p = fractal_surface(200, 1.5, 1.0, 11)
    assert p.shape == (200,) and p.dtype == np.float64
    assert p.max() - p.min() == pytest.approx(1.0, rel=1e-12)
    assert abs(p.mean()) < 1e-12
    np.testing.assert_array_equal(p, fractal_surface(200, 1.5, 1.0, 11))
    assert not np.allclose(p, fractal_surface(200, 1.5, 1.0, 12))


def test_surface_spectrum_slope():
    p = fractal_surface(4096, 1.5, 1.0, 2)
    power = np.abs(np.fft.fft(p)) ** 2
    k = np.arange(16, 1024)
    assert np.polyfit(np.log(k), np.log(power[k]), 1)[0] == pytest.approx(-3.0, abs=0.15)


def test_rough_surface_stays_within_limits():
    h = rough_surface_heights(150, 1.8, 1.0, (0.40, 0.46), 9)
    assert h.shape == (150,)
    assert np.all(h >= 0.40 - 1e-12) and np.all(h <= 0.46 + 1e-12)
    assert h.min() == pytest.approx(0.40, abs=1e-12) and h.max() == pytest.approx(0.46, abs=1e-12)
    flat = rough_surface_heights(150, 1.8, 1.0, (3.0, 3.0), 9)
    np.testing.assert_array_equal(flat, 3.0)
    with pytest.raises(ModelError, match="limit"):
        rough_surface_heights(150, 1.8, 1.0, (0.5, 0.4), 9)


@pytest.mark.parametrize(
    "call",
    [
        lambda: fractal_field((0, 10), 1.5, (1, 1), 1),
        lambda: fractal_field((10, 10), -1.0, (1, 1), 1),
        lambda: fractal_field((10, 10), 1.5, (-1, 1), 1),
        lambda: fractal_surface(1, 1.5, 1.0, 1),
        lambda: fractal_surface(10, 1.5, -2.0, 1),
    ],
)
def test_bad_input(call):
    with pytest.raises(ModelError):
        call()


@pytest.fixture
def gprmax_fractals(monkeypatch):
    """gprMax's FractalVolume / FractalSurface on a stand-in 2-D TMz configuration."""
    pytest.importorskip("gprMax")
    import gprMax.config as config
    from gprMax.fractals.fractal_surface import FractalSurface
    from gprMax.fractals.fractal_volume import FractalVolume

    model_cfg = types.SimpleNamespace(mode="2D TMz", ompthreads=1, materials={"maxpoles": 0},
                                      dispersive_averaging=False)
    dtypes = {"float_or_double": np.float32}  # gprMax's default (single) precision
    monkeypatch.setattr(config, "sim_config",
                        types.SimpleNamespace(get_model_config=lambda: model_cfg, dtypes=dtypes))
    return types.SimpleNamespace(volume=FractalVolume, surface=FractalSurface, dtypes=dtypes)


@pytest.mark.parametrize(
    "nx, ny, dim, weights, nbins, seed",
    [
        (40, 30, 1.5, (1.0, 1.0, 1.0), 4, 7),
        (41, 27, 2.3, (1.5, 0.5, 1.0), 10, 3),
        (64, 64, 1.0, (1.0, 1.0, 0.3), 5, 11),
        (100, 35, 0.7, (2.0, 1.0, 1.0), 8, 0),
    ],
)
def test_box_matches_gprmax(gprmax_fractals, nx, ny, dim, weights, nbins, seed):
    volume = gprmax_fractals.volume(0, nx, 0, ny, 0, 1, dim, seed)
    volume.nbins = nbins
    volume.weighting = np.array(weights, dtype=np.float64)
    volume.generate_fractal_volume()
    ref = volume.fractalvolume[:, :, 0].astype(np.int64)
    field = fractal_field((nx, ny), dim, weights[:2], seed, weight_z=weights[2])
    np.testing.assert_array_equal(bin_field(field.astype(np.float32), nbins), ref)


@pytest.mark.parametrize(
    "n, dim, weights, limits, seed",
    [(50, 1.5, (1.0, 1.0), (10, 20), 3), (73, 2.1, (0.5, 1.0), (0, 7), 9)],
)
def test_surface_matches_gprmax(gprmax_fractals, n, dim, weights, limits, seed):
    gprmax_fractals.dtypes["float_or_double"] = np.float64
    surface = gprmax_fractals.surface(0, n, 5, 5, 0, 1, dim, seed)  # a y-normal face, 2-D
    surface.weighting = np.array(weights, dtype=np.float64)
    surface.fractalrange = limits
    surface.generate_fractal_surface()
    ours = rough_surface_heights(n, dim, weights[0], limits, seed, weight_out_of_plane=weights[1])
    np.testing.assert_allclose(ours, surface.fractalsurface[:, 0], rtol=0, atol=1e-9)
