"""RoI detection (pipelines/roi): preprocessing, Renyi entropy, multi-Otsu, detector, reward, metrics.

B-scans are (n_traces, n_samples): traces along axis 0, time along axis 1.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import entropy as scipy_entropy

from pipelines.roi import (
    PreprocessConfig,
    RoiDetectorConfig,
    agc,
    apex_hit,
    between_class_variance,
    box_iou,
    column_entropy,
    detect_roi,
    detect_rois,
    first_break,
    gain,
    low_run,
    low_runs,
    multi_otsu_thresholds,
    preprocess_bscan,
    remove_background,
    remove_dc,
    renyi_entropy,
    ricker,
    roi_reward,
    row_entropy,
    synthetic_hyperbola,
    time_zero,
)
from pipelines.roi.otsu import histogram

DT = 1e-10  # s; 10 GS/s
ALPHAS = [0.5, 1.0, 2.0, 3.0, math.inf]


def _steep_curvature(n_traces: int, n_samples: int, apex_sample: float, half_width: float) -> float:
    """k such that the hyperbola's limbs leave the record ``half_width`` traces from the apex."""
    return half_width**2 / ((n_samples - 1) ** 2 - apex_sample**2)


# ----------------------------------------------------------------------------- entropy


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("n", [2, 7, 64])
def test_renyi_uniform_is_log_n_and_one_hot_is_zero(alpha, n):
    assert renyi_entropy(np.full(n, 1.0 / n), alpha) == pytest.approx(math.log(n), abs=1e-12)
    one_hot = np.zeros(n)
    one_hot[n // 2] = 1.0
    assert renyi_entropy(one_hot, alpha) == pytest.approx(0.0, abs=1e-12)


def test_renyi_shannon_limit_and_order_monotone():
    p = np.random.default_rng(0).dirichlet(np.ones(20))
    shannon = float(scipy_entropy(p))
    assert renyi_entropy(p, 1.0) == pytest.approx(shannon, abs=1e-12)
    for eps in (1e-3, 1e-5):
        assert renyi_entropy(p, 1.0 + eps) == pytest.approx(shannon, abs=10 * eps)
        assert renyi_entropy(p, 1.0 - eps) == pytest.approx(shannon, abs=10 * eps)
    values = [renyi_entropy(p, a) for a in (0.25, 0.5, 1.0, 2.0, 3.0, 10.0, math.inf)]
    assert all(x >= y - 1e-12 for x, y in zip(values, values[1:]))  # non-increasing in alpha
    assert values[-1] == pytest.approx(-math.log(p.max()))
    # alpha = 2 is the collision entropy
    assert renyi_entropy(p, 2.0) == pytest.approx(-math.log(np.sum(p**2)))


def test_renyi_along_axis_and_bad_order():
    p = np.array([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(renyi_entropy(p, 2.0, axis=1), [math.log(2), 0.0], atol=1e-12)
    np.testing.assert_allclose(renyi_entropy(p.T, 2.0, axis=0), [math.log(2), 0.0], atol=1e-12)
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError):
            renyi_entropy(p, bad)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_row_and_column_entropy(alpha):
    n_tr, n_s = 8, 16
    img = np.zeros((n_tr, n_s))
    img[:, 2] = 3.0  # row 2 uniform across traces -> log n_tr
    img[5, 7] = -2.0  # row 7 one-hot -> 0; trace 5 has energy in two samples
    img[:, 9] = np.arange(1, n_tr + 1)  # a ramp
    e_row = row_entropy(img, alpha)
    assert e_row.shape == (n_s,)
    assert e_row[2] == pytest.approx(math.log(n_tr))
    assert e_row[7] == pytest.approx(0.0, abs=1e-12)
    # zero-energy rows carry no information: the maximum, log n_tr
    empty = [k for k in range(n_s) if k not in (2, 7, 9)]
    np.testing.assert_allclose(e_row[empty], math.log(n_tr))
    p = np.arange(1, n_tr + 1) ** 2 / np.sum(np.arange(1, n_tr + 1) ** 2)
    assert e_row[9] == pytest.approx(renyi_entropy(p, alpha))
    e_col = column_entropy(img, alpha)
    assert e_col.shape == (n_tr,)
    assert np.all(e_col <= math.log(n_s) + 1e-12) and np.all(e_col >= 0)
    # row entropy ignores any per-row scale (so a time-varying gain leaves E(tau) unchanged)
    np.testing.assert_allclose(row_entropy(img * np.linspace(0.1, 5, n_s)[None, :], alpha), e_row, atol=1e-12)
    # an all-zero image: every row and column at its maximum
    np.testing.assert_allclose(row_entropy(np.zeros((4, 6)), alpha), math.log(4))
    np.testing.assert_allclose(column_entropy(np.zeros((4, 6)), alpha), math.log(6))


# ----------------------------------------------------------------------------- Otsu


def _value_sets():
    rng = np.random.default_rng(42)
    yield np.concatenate([rng.normal(0, 1, 300), rng.normal(4, 0.5, 200), rng.normal(8, 1, 100)])
    yield np.concatenate([rng.normal(-2, 0.3, 50), rng.normal(0, 0.3, 500), rng.normal(3, 0.3, 50)])
    yield rng.exponential(1.0, 1000)
    yield rng.uniform(-1, 1, 700)
    yield rng.gamma(2.0, 2.0, 400) * 1e-3  # small magnitudes
    b, _ = synthetic_hyperbola(64, 256, 30, 80, 0.01, 3.0, 0.1, seed=3)
    yield row_entropy(preprocess_bscan(b, DT), 2.0)  # a real entropy curve
    yield column_entropy(preprocess_bscan(b, DT), 2.0)


@pytest.mark.parametrize("values", list(_value_sets()))
def test_multi_otsu_matches_scikit_image(values):
    threshold_multiotsu = pytest.importorskip("skimage.filters").threshold_multiotsu

    t = multi_otsu_thresholds(values, classes=3, bins=256)
    ref = threshold_multiotsu(values, classes=3, nbins=256)
    width = (values.max() - values.min()) / 256
    assert len(t) == 2 and t[0] < t[1]
    np.testing.assert_allclose(t, ref, atol=width * (1 + 1e-9))


@pytest.mark.parametrize("values", list(_value_sets())[:4])
def test_otsu_two_classes_matches_scikit_image(values):
    threshold_otsu = pytest.importorskip("skimage.filters").threshold_otsu

    (t,) = multi_otsu_thresholds(values, classes=2, bins=256)
    assert abs(t - threshold_otsu(values, nbins=256)) <= (values.max() - values.min()) / 256 * (1 + 1e-9)


@pytest.mark.parametrize("values", list(_value_sets()))
def test_multi_otsu_matches_brute_force(values):
    bins = 40
    p, edges = histogram(values, bins)
    centres = 0.5 * (edges[:-1] + edges[1:])
    best, best_pair = -1.0, None
    for i, j in itertools.combinations(range(bins - 1), 2):
        v = between_class_variance(p, centres, (i, j))
        if v > best + 1e-15:
            best, best_pair = v, (i, j)
    t1, t2 = multi_otsu_thresholds(values, classes=3, bins=bins)
    i, j = int(np.searchsorted(edges, t1)) - 1, int(np.searchsorted(edges, t2)) - 1
    assert between_class_variance(p, centres, (i, j)) == pytest.approx(best, rel=1e-12)
    assert (t1, t2) == (edges[best_pair[0] + 1], edges[best_pair[1] + 1])
    # the classes are exactly v < t1, t1 <= v < t2, v >= t2 (bins 0..i, i+1..j, j+1..)
    counts = np.histogram(values, bins=bins, range=(values.min(), values.max()))[0]
    assert np.sum(values < t1) == counts[: i + 1].sum()
    assert np.sum(values >= t2) == counts[j + 1 :].sum()


def test_compiled_otsu_gives_the_numpy_programme_s_splits_exactly():
    from pipelines.roi.otsu import _best_splits, _native_splits

    if _native_splits() is None:
        pytest.skip("no C compiler: the NumPy programme is the only one")
    rng = np.random.default_rng(5)
    sets = list(_value_sets()) + [rng.integers(0, 4, 50).astype(float),  # ties between splits
                                  np.round(rng.normal(size=300), 1), np.exp(3 * rng.normal(size=200))]
    checked = 0
    for values in sets:
        for bins in (6, 40, 256):
            p, edges = histogram(values, bins)
            centres = 0.5 * (edges[:-1] + edges[1:])
            for classes in (2, 3, 4):
                native = _best_splits(p, centres, classes)
                assert native == _best_splits(p, centres, classes, native=False)
                assert len(native) == classes - 1 and list(native) == sorted(set(native))
                checked += 1
    assert checked == len(sets) * 9


def test_otsu_of_a_curve_flat_to_round_off_gives_flat_thresholds():
    from pipelines.roi.otsu import multi_otsu_thresholds

    v = np.array([1e5, 1e5 * (1 + 1e-15), 1e5 * (1 + 3e-15)] * 10)  # too narrow for 256 float bins
    assert multi_otsu_thresholds(v) == (1e5, 1e5)


def test_otsu_degenerate_inputs():
    assert multi_otsu_thresholds(np.full(10, 2.5)) == (2.5, 2.5)
    with pytest.raises(ValueError):
        multi_otsu_thresholds(np.array([]))
    with pytest.raises(ValueError):
        multi_otsu_thresholds(np.array([1.0, np.nan, 2.0]))


# ----------------------------------------------------------------------------- preprocessing


def test_remove_dc_gives_zero_mean_traces():
    rng = np.random.default_rng(0)
    b = rng.normal(size=(10, 50)) + rng.uniform(-5, 5, size=(10, 1))
    out = remove_dc(b)
    np.testing.assert_allclose(out.mean(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(out - out[:, :1], b - b[:, :1], atol=1e-12)  # only offsets change
    assert out.shape == b.shape and not np.shares_memory(out, b)


def test_remove_background_removes_flat_layer_and_keeps_hyperbola():
    n_tr, n_s = 64, 200
    hyp, _ = synthetic_hyperbola(n_tr, n_s, 32, 100, _steep_curvature(n_tr, n_s, 100, 15), 3.0, 0.0, seed=0)
    layer = np.tile(3.0 * ricker(np.arange(n_s) - 40.0, 3.0), (n_tr, 1))  # same in every trace
    out = remove_background(hyp + layer)
    np.testing.assert_allclose(out, remove_background(hyp), atol=1e-12)  # the layer is gone
    assert np.max(np.abs(out[:, 25:55])) < 0.05 * np.max(np.abs(layer))
    assert out[32, 100] > 0.9 * hyp[32, 100]  # the apex survives
    np.testing.assert_allclose(out.mean(axis=0), 0.0, atol=1e-12)


def test_time_zero_aligns_shifted_wavelets():
    n_tr, n_s = 9, 120
    offsets = np.array([20, 22, 19, 25, 20, 21, 30, 18, 20])
    k = np.arange(n_s)
    b = np.stack([ricker(k - (o + 10), 2.0) for o in offsets])
    picks = first_break(b, 0.1)
    np.testing.assert_array_equal(picks - picks[0], offsets - offsets[0])
    out, shifts = time_zero(b, threshold=0.1, reference="median")
    np.testing.assert_array_equal(shifts, np.median(offsets) - offsets)
    np.testing.assert_allclose(out, np.tile(ricker(k - (np.median(offsets) + 10), 2.0), (n_tr, 1)), atol=1e-6)
    np.testing.assert_array_equal(first_break(out, 0.1), np.full(n_tr, np.median(picks)))
    out_min, shifts_min = time_zero(b, threshold=0.1, reference="min")
    assert np.all(shifts_min <= 0) and np.all(first_break(out_min, 0.1) == picks.min())
    # a mispick beyond max_shift and a shift within the tolerance are left alone; zero traces too
    _, s = time_zero(b, threshold=0.1, max_shift=5, tolerance=1)
    np.testing.assert_array_equal(s, [0, -2, 0, -5, 0, 0, 0, 2, 0])
    z = b.copy()
    z[4] = 0.0
    _, s = time_zero(z, threshold=0.1)
    assert s[4] == 0 and first_break(z)[4] == -1


def test_gains():
    n_s, a = 100, 2e8  # 1/s
    out = gain(np.ones((3, n_s)), DT, kind="exp", rate=a)
    np.testing.assert_allclose(out, np.tile(np.exp(a * np.arange(n_s) * DT), (3, 1)), rtol=1e-12)
    out = gain(np.ones((2, n_s)), DT, kind="power", power=2.0)
    np.testing.assert_allclose(out[0], (np.arange(n_s) / (n_s - 1)) ** 2, rtol=1e-12)
    out = gain(np.ones((2, n_s)), DT, kind="power", power=1.0, t_ref=DT)
    np.testing.assert_allclose(out[1], np.arange(n_s), rtol=1e-12)
    with pytest.raises(ValueError):
        gain(np.ones((2, 4)), DT, kind="log")


def test_agc_of_constant_sine_has_unit_rms():
    k = np.arange(2000)
    period = 25.0
    b = np.stack([amp * np.sin(2 * np.pi * k / period + ph) for amp, ph in [(0.01, 0.0), (1.0, 1.0), (300.0, 2.0)]])
    out = agc(b, window=100)  # 4 periods
    rms = np.sqrt(np.mean(out[:, 100:-100] ** 2, axis=1))
    np.testing.assert_allclose(rms, 1.0, rtol=0.02)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(agc(np.zeros((2, 50)), 10), 0.0)
    # eps guard: a silent stretch is not blown up
    q = np.concatenate([np.sin(2 * np.pi * k[:500] / period), np.zeros(500)])[None, :]
    assert np.all(np.isfinite(agc(q, 50))) and np.max(np.abs(agc(q, 50)[:, 600:])) == 0.0


def test_preprocess_composes_the_steps():
    rng = np.random.default_rng(1)
    b = rng.normal(size=(12, 80)) + 2.0
    off = PreprocessConfig(dc=False, time_zero=False, background=False, gain_kind="none", agc_window=0)
    np.testing.assert_array_equal(preprocess_bscan(b, DT, off), b)
    cfg = PreprocessConfig(gain_kind="exp", gain_rate=1e8, agc_window=0)
    expected = gain(remove_background(remove_dc(b)), DT, kind="exp", rate=1e8)
    np.testing.assert_allclose(preprocess_bscan(b, DT, cfg), expected, atol=1e-12)
    cfg = PreprocessConfig(time_zero=True, agc_window=11)
    expected = agc(remove_background(time_zero(remove_dc(b), 0.1, "median", 16, 1)[0]), 11)
    np.testing.assert_allclose(preprocess_bscan(b, DT, cfg), expected, atol=1e-12)


# ----------------------------------------------------------------------------- detector


def _cases():
    """(n_traces, n_samples, apex_trace, apex_sample, curvature, noise, seed)."""
    seed = 0
    for (n_tr, n_s), fx, ft, noise in itertools.product(
        [(64, 256), (128, 512)], [0.25, 0.5, 0.75], [0.15, 0.4], [0.05, 0.2]
    ):
        seed += 1
        at, asm = fx * n_tr, ft * n_s
        yield n_tr, n_s, at, asm, _steep_curvature(n_tr, n_s, asm, 0.3 * n_tr), noise, seed


@pytest.mark.parametrize("case", list(_cases()))
def test_synthetic_hyperbola_is_boxed_with_apex_inside(case):
    n_tr, n_s, at, asm, k, noise, seed = case
    # truth box: the traces where the wavelet's peak is at least twice the noise (its visible part)
    b, truth = synthetic_hyperbola(n_tr, n_s, at, asm, k, 3.0, noise, seed, box_floor=max(0.1, 2 * noise))
    assert apex_hit(truth, at, asm)
    r = detect_roi(b, DT)
    assert r.detected and r.reason == "ok"
    assert apex_hit(r.box, at, asm), (r.box, truth)
    assert box_iou(r.box, truth) > 0.1
    # bookkeeping of the result
    tr0, s0, tr1, s1 = r.box
    assert (tr0, tr1) == r.run_trace and (s0, s1) == r.run_time
    assert r.entropy_time.shape == (n_s,) and r.entropy_trace.shape == (n_tr,)
    assert r.thresholds_time[0] < r.thresholds_time[1] and r.threshold_time == r.thresholds_time[1]
    assert r.delta_time == pytest.approx(r.threshold_time - r.entropy_time.min())
    assert r.delta_trace == pytest.approx(r.threshold_trace - r.entropy_trace.min())
    assert np.all(r.entropy_trace[tr0:tr1] < r.threshold_trace)
    assert tr0 == 0 or r.entropy_trace[tr0 - 1] >= r.threshold_trace
    assert tr1 == n_tr or r.entropy_trace[tr1] >= r.threshold_trace
    assert roi_reward(r, b.shape) > 0.1


def test_direct_wave_is_removed_by_default_preprocessing():
    n_tr, n_s, at, asm = 64, 256, 40.0, 90.0
    k = _steep_curvature(n_tr, n_s, asm, 20)
    for seed in range(3):
        b, _ = synthetic_hyperbola(n_tr, n_s, at, asm, k, 3.0, 0.1, seed, direct_wave=10.0)
        assert apex_hit(detect_roi(b, DT).box, at, asm)
        # without background removal the direct wave, strong in every trace, hides the apex
        assert not apex_hit(detect_roi(b, DT, RoiDetectorConfig(preprocess=None)).box, at, asm)


def test_empty_and_featureless_bscans_give_no_roi():
    for b in (np.zeros((32, 128)), np.tile(ricker(np.arange(128) - 30.0, 3.0), (32, 1)) + 0.5):
        r = detect_roi(b, DT)
        assert r.box is None and r.reason == "no energy"
        assert roi_reward(r, b.shape, a=1.0, b=1.0) == 0.0
        np.testing.assert_allclose(r.entropy_time, math.log(32))
        assert detect_rois(b, DT) == []


def test_pure_noise_gives_a_spurious_box_with_a_small_reward():
    """The method as published always finds a run below the upper Otsu threshold: on white
    noise it returns a box around the deepest noise dip. Its entropy drops are small, so its
    reward is far below a hyperbola's, and a min_delta turns it into "no RoI"."""
    n_tr, n_s = 64, 256
    clear, _ = synthetic_hyperbola(n_tr, n_s, 30, 70, _steep_curvature(n_tr, n_s, 70, 20), 3.0, 0.1, 0)
    r_clear = roi_reward(detect_roi(clear, DT), clear.shape)
    strict = RoiDetectorConfig(min_delta=0.2)
    assert detect_roi(clear, DT, strict).detected
    boxes = 0
    for seed in range(10):
        noise = np.random.default_rng(seed).standard_normal((n_tr, n_s))
        r = detect_roi(noise, DT)
        boxes += r.detected
        assert max(r.delta_time, r.delta_trace) < 0.35
        assert roi_reward(r, noise.shape) < 0.25 * r_clear
        assert detect_roi(noise, DT, strict).box is None
    assert boxes >= 8  # spurious boxes are the rule, not the exception


def test_two_hyperbolas_give_two_boxes():
    n_tr, n_s = 128, 256
    k = 0.01
    for seed in range(3):
        b1, _ = synthetic_hyperbola(n_tr, n_s, 32, 60, k, 3.0, 0.1, seed)
        b2, _ = synthetic_hyperbola(n_tr, n_s, 96, 90, k, 3.0, 0.0, seed)
        rois = detect_rois(b1 + b2, DT)
        assert len(rois) == 2
        hits = sorted((apex_hit(r.box, 32, 60), apex_hit(r.box, 96, 90)) for r in rois)
        assert hits == [(False, True), (True, False)]
        assert box_iou(rois[0].box, rois[1].box) == 0.0
        assert rois[0].delta_trace >= rois[1].delta_trace
        for r in rois:
            assert r.entropy_time.shape == (n_s,) and r.entropy_trace.shape == (n_tr,)
            assert roi_reward(r) > 0.2


def test_detect_rois_base_case_agrees_with_detect_roi():
    n_tr, n_s = 64, 256
    b, _ = synthetic_hyperbola(n_tr, n_s, 20, 80, _steep_curvature(n_tr, n_s, 80, 15), 3.0, 0.05, 2)
    single = detect_roi(b, DT)
    rois = detect_rois(b, DT, max_rois=3)
    assert len(rois) == 1
    assert rois[0].run_trace == single.run_trace and rois[0].delta_trace == pytest.approx(single.delta_trace)
    assert apex_hit(rois[0].box, 20, 80)
    assert detect_rois(b, DT, max_rois=0) == []


def test_lower_threshold_gives_a_tighter_box():
    n_tr, n_s = 64, 256
    b, _ = synthetic_hyperbola(n_tr, n_s, 32, 80, _steep_curvature(n_tr, n_s, 80, 20), 3.0, 0.05, 4)
    up = detect_roi(b, DT)
    low = detect_roi(b, DT, RoiDetectorConfig(threshold="lower", min_samples=1, min_traces=1))
    assert low.threshold_time == low.thresholds_time[0]
    if low.box is not None:
        assert up.box[0] <= low.box[0] and low.box[2] <= up.box[2]
        assert up.box[1] <= low.box[1] and low.box[3] <= up.box[3]


def test_degenerate_runs_are_rejected():
    n_tr, n_s = 64, 256
    b, _ = synthetic_hyperbola(n_tr, n_s, 32, 80, _steep_curvature(n_tr, n_s, 80, 20), 3.0, 0.05, 4)
    r = detect_roi(b, DT, RoiDetectorConfig(min_traces=n_tr))
    assert r.box is None and r.reason.startswith("trace axis")
    r = detect_roi(b, DT, RoiDetectorConfig(min_samples=n_s))
    assert r.box is None and r.reason.startswith("time axis")
    with pytest.raises(ValueError):
        detect_roi(np.ones(10), DT)
    with pytest.raises(ValueError):
        detect_roi(np.full((4, 4), np.nan), DT)


def test_roi_reward_formula():
    n_tr, n_s = 64, 256
    b, _ = synthetic_hyperbola(n_tr, n_s, 32, 80, _steep_curvature(n_tr, n_s, 80, 20), 3.0, 0.05, 4)
    r = detect_roi(b, DT)
    tr0, s0, tr1, s1 = r.box
    area = (s1 - s0) / n_s * (tr1 - tr0) / n_tr
    assert 0 < area < 1
    assert roi_reward(r, (n_tr, n_s), a=2.0, b=3.0) == pytest.approx(2.0 * r.delta_time * r.delta_trace + 3.0 * area)
    assert roi_reward(r, (n_tr, n_s), a=0.0, b=1.0) == pytest.approx(area)
    assert roi_reward(replace(r, box=None), (n_tr, n_s), a=2.0, b=3.0) == 0.0


def test_runs():
    c = np.array([5, 1, 0, 2, 5, 5, 1, 5, 0.5])
    assert low_run(c, 3, 2) == (1, 4)
    assert low_run(c, 3, 0) == (0, 0)
    assert low_run(c, 3, 8) == (8, 9)
    assert low_runs(c, 3) == [(1, 4), (6, 7), (8, 9)]
    assert low_runs(np.ones(4), 0.5) == []


# ----------------------------------------------------------------------------- metrics, synthetic


def test_box_iou_of_known_boxes():
    a = (0, 0, 10, 10)
    assert box_iou(a, a) == 1.0
    assert box_iou(a, (10, 0, 20, 10)) == 0.0  # touching, exclusive ends
    assert box_iou(a, (5, 0, 15, 10)) == pytest.approx(50 / 150)
    assert box_iou(a, (2, 2, 4, 7)) == pytest.approx(10 / 100)
    assert box_iou(a, (20, 20, 30, 30)) == 0.0
    assert box_iou(a, None) == 0.0 and box_iou(None, None) == 0.0


def test_trivial_boxes():
    from pipelines.roi.metrics import centred_box, mean_box_size, whole_image_box

    whole = whole_image_box((32, 256))
    assert whole == (0, 0, 32, 256)
    truth = (4, 100, 12, 140)
    assert apex_hit(whole, 8.5, 120.0) and box_iou(whole, truth) == pytest.approx(8 * 40 / (32 * 256))
    assert mean_box_size([(0, 0, 10, 20), (4, 4, 10, 40)]) == (8.0, 28.0)
    assert centred_box((32, 256), 8.0, 28.0) == (12, 114, 20, 142)
    assert centred_box((32, 256), 100.0, 300.0) == whole  # clipped to the image
    with pytest.raises(ValueError):
        mean_box_size([])


def test_apex_hit():
    box = (10, 20, 30, 40)
    assert apex_hit(box, 10, 20) and apex_hit(box, 29.9, 39.5)
    assert not apex_hit(box, 30, 25) and not apex_hit(box, 15, 40) and not apex_hit(box, 9.9, 25)
    assert not apex_hit(None, 15, 25)


def test_synthetic_hyperbola_geometry():
    b, box = synthetic_hyperbola(50, 300, 20.0, 100.0, 0.05, 3.0, 0.0, seed=0, spreading=0.0)
    assert b.shape == (50, 300)
    assert int(np.argmax(b[20])) == 100  # the apex trace peaks at t0
    t30 = math.sqrt(100**2 + 10**2 / 0.05)
    assert int(np.argmax(b[30])) == round(t30)
    assert box[0] == 0 and box[2] == 50 and box[1] == 91  # every trace's arrival is in the record
    b2, _ = synthetic_hyperbola(50, 300, 20.0, 100.0, 0.05, 3.0, 0.5, seed=7)
    b3, _ = synthetic_hyperbola(50, 300, 20.0, 100.0, 0.05, 3.0, 0.5, seed=7)
    np.testing.assert_array_equal(b2, b3)


# ----------------------------------------------------------------------------- box refinement (ours)

from pipelines.roi.detector import direct_arrival, dominant_period, refine_box  # noqa: E402


def test_dominant_period_of_a_tone_and_direct_arrival_of_a_pulse():
    n = 256
    k = np.arange(n)
    tone = np.tile(np.sin(2 * np.pi * k / 32.0), (6, 1))  # 8 whole periods: one FFT bin
    assert dominant_period(tone) == pytest.approx(32.0, rel=1e-9)
    assert dominant_period(np.ones((4, n))) == math.inf  # DC only
    pulse = np.tile(ricker(k - 40.0, 3.0), (5, 1)) + 0.01  # the DC offset is removed first
    assert direct_arrival(pulse) == 40


def _burst_bscan(n_tr=20, n_s=256, start=120, stop=160, traces=range(5, 15), period=16.0):
    """prepared: a tone burst on ``traces`` between samples start and stop (exclusive)."""
    b = np.zeros((n_tr, n_s))
    k = np.arange(start, stop)
    for t in traces:
        b[t, start:stop] = np.sin(2 * np.pi * k / period)
    return b


def test_refine_box_known_answer():
    prepared = _burst_bscan()
    cfg = replace(RoiDetectorConfig(), refine="energy", refine_mute=1.25, refine_onset=0.3, refine_before=1.0,
                  refine_after=3.0, refine_lateral=0.0)
    # period 16 and direct arrival 20 given: the mute ends at 20 + 1.25 * 16 = 40
    box = refine_box(prepared, prepared, (8, 0, 12, 256), cfg, period=16.0, arrival=20)
    tr0, s0, tr1, s1 = box
    assert (tr0, tr1) == (8, 12)  # lateral 0: the entropy box's traces
    # the smoothed energy crosses 0.3 of its plateau ~2 samples before the burst's first sample
    onset = s0 + 16
    assert 116 <= onset <= 121
    assert s1 == onset + 48
    # lateral 0.5: the traces whose energy in the new window is at least half the strongest's
    tr0, _, tr1, _ = refine_box(prepared, prepared, (8, 0, 12, 256), replace(cfg, refine_lateral=0.5),
                                period=16.0, arrival=20)
    assert (tr0, tr1) == (5, 15)


def test_refine_box_mutes_the_direct_wave_and_keeps_the_box_without_energy():
    prepared = _burst_bscan()
    prepared[:, 25:45] += 5 * np.sin(2 * np.pi * np.arange(25, 45) / 16.0)  # strong, but before the mute end
    cfg = replace(RoiDetectorConfig(), refine="energy", refine_mute=2.0, refine_onset=0.3, refine_before=1.0,
                  refine_after=3.0)
    _, s0, _, _ = refine_box(prepared, prepared, (8, 0, 12, 256), cfg, period=16.0, arrival=20)  # mute 52
    assert 116 <= s0 + 16 <= 121
    empty = np.zeros((20, 256))
    assert refine_box(empty, empty, (3, 10, 9, 200), cfg, period=16.0, arrival=20) == (3, 10, 9, 200)


def test_detect_roi_with_refinement_tightens_the_time_extent_of_a_flat_hyperbola():
    """A 24-trace line over a deep pipe: the hyperbola is nearly flat and E(tau) barely dips."""
    n_tr, n_s, at, asm = 24, 256, 12.0, 150.0
    b, truth = synthetic_hyperbola(n_tr, n_s, at, asm, 0.01, 4.0, 0.02, 0, direct_wave=5.0, direct_sample=30.0)
    base = RoiDetectorConfig(preprocess=PreprocessConfig(gain_kind="power", gain_power=2.0))
    plain = detect_roi(b, DT, base)
    refined = detect_roi(b, DT, replace(base, refine="energy", refine_lateral=0.02))
    assert refined.detected and apex_hit(refined.box, at, asm)
    assert (refined.box[3] - refined.box[1]) < (plain.box[3] - plain.box[1])
    assert box_iou(refined.box, truth) > 0.6 > 0.2 > box_iou(plain.box, truth)
    # the entropy bookkeeping is the paper's either way
    assert refined.delta_time == plain.delta_time and refined.run_time == plain.run_time
    # detect_rois refines each candidate the same way (one hyperbola: its base case)
    many = detect_rois(b, DT, replace(base, refine="energy", refine_lateral=0.02))
    assert many and many[0].box[1:4:2] == refined.box[1:4:2]


def test_roi_reward_reads_the_papers_box_when_the_box_is_refined():
    n_tr, n_s = 24, 256
    b, _ = synthetic_hyperbola(n_tr, n_s, 12.0, 150.0, 0.01, 4.0, 0.02, 0, direct_wave=5.0, direct_sample=30.0)
    base = RoiDetectorConfig(preprocess=PreprocessConfig(gain_kind="power", gain_power=2.0))
    plain = detect_roi(b, DT, base)
    refined = detect_roi(b, DT, replace(base, refine="energy", refine_lateral=0.02))
    assert refined.box != plain.box
    assert roi_reward(refined, a=0.4, b=0.8) == pytest.approx(roi_reward(plain, a=0.4, b=0.8))
