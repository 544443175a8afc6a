"""Simulated lines recorded as other instruments would (pipelines.detector.instruments), the apex
cover metric (pipelines.detector.metrics.apex_coverage) and vendor-like export frames
(pipelines.detector.exports): hand-made traces whose hyperbola is known, no FDTD run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.detector.exports import random_layout, render_export
from pipelines.detector.instruments import INSTRUMENTS, Instrument, rebar_row_spec, record_line, slab_config
from pipelines.detector.metrics import apex_coverage
from pipelines.readers.radargram import find_radargram
from pipelines.scenes.walls import WallTruth, wall_truth

C = 3e8 / math.sqrt(6.0)  # a velocity (m/s)


def hyperbola_line(n_traces=81, spacing=0.01, n_samples=800, dt=10e-12, x0=0.4, depth=0.05, f=1.6e9):
    """Ricker hyperbolas t(x) = t_w + 2 sqrt(depth^2 + (x - x0)^2) / C over a line, and a direct wave
    at t_w (the wavelet's delay), sampled from the pulse's start."""
    t_w = math.sqrt(2.0) / f
    x = np.arange(n_traces)[:, None] * spacing
    t = np.arange(n_samples)[None, :] * dt

    def ricker(s):
        a = (math.pi * f * s) ** 2
        return (1 - 2 * a) * np.exp(-a)

    apex_t = t_w + 2 * depth / C
    tr = ricker(t - t_w) + 0.3 * ricker(t - (t_w + 2 * np.sqrt(depth ** 2 + (x - x0) ** 2) / C))
    return tr, apex_t, t_w


def test_recording_moves_the_apex_to_the_instruments_indices():
    tr, apex_t, _ = hyperbola_line()
    truth = [WallTruth(0, 0.4, apex_t, 0.3, 0.5, apex_t - 0.3e-9, apex_t + 1e-9)]
    ins = Instrument("test", 1.6e9, 6e-9, 300, 0.004, pretrigger=(0.5e-9, 0.5e-9), ringing=(0.0, 0.0),
                     gain_db=(0.0, 0.0), noise=(0.0, 0.0))
    rec = record_line(tr, 10e-12, 0.01, truth, ins, np.random.default_rng(0))
    assert rec.traces.dtype == np.int16 and np.abs(rec.traces).max() == 30_000
    assert rec.traces.shape == (201, 300) and rec.dt == pytest.approx(20e-12) and rec.trace_spacing == 0.004
    assert rec.time_zero == pytest.approx(25.0)  # 0.5 ns of pre-trigger at 20 ps
    (ax, at), = rec.apexes
    assert ax == pytest.approx(100.0) and at == pytest.approx((apex_t + 0.5e-9) / 20e-12)
    np.testing.assert_allclose(rec.boxes[0], [75, (apex_t + 0.2e-9) / 20e-12, 125, (apex_t + 1.5e-9) / 20e-12])
    # the echo's peak in the recorded apex trace lies at the apex sample (the direct wave removed)
    trace = rec.traces[100].astype(float) - rec.traces[0].astype(float)
    assert abs(int(np.argmax(trace)) - at) <= 1.0
    assert np.all(rec.traces[:, :20] == 0)  # before the pulse leaves: silence


def test_ringing_gain_and_noise_are_drawn_from_the_instruments_ranges():
    tr, apex_t, t_w = hyperbola_line()
    ins = Instrument("test", 1.6e9, 6e-9, 300, 0.004, ringing=(0.2, 0.2), gain_db=(20.0, 20.0), noise=(0.0, 0.0))
    quiet = Instrument("test", 1.6e9, 6e-9, 300, 0.004, ringing=(0.0, 0.0), gain_db=(0.0, 0.0), noise=(0.0, 0.0))
    a = record_line(tr, 10e-12, 0.01, [], ins, np.random.default_rng(3))
    b = record_line(tr, 10e-12, 0.01, [], quiet, np.random.default_rng(3))
    assert a.draws["gain_db"] == 20.0 and a.draws["ringing"] == 0.2 and b.draws["ringing"] == 0.0
    assert a.boxes.shape == (0, 4) and a.apexes.shape == (0, 2)
    # the ringing is the same in every trace: trace 0 and trace 200 differ only by the hyperbola
    late = slice(200, 300)
    assert np.std(a.traces[0, late].astype(float)) > 3 * np.std(b.traces[0, late].astype(float))
    with pytest.raises(ValueError, match="instrument"):
        Instrument("bad", 1e9, 6e-9, 8, 0.004)


def test_rebar_row_spec_holds_a_row_inside_the_line():
    spec = rebar_row_spec(2.6e9, np.random.default_rng(1))
    bars = spec.objects
    assert len(bars) == 14 and all(o.kind == "rebar" for o in bars)
    assert 0.02 <= bars[0].x <= 0.06 and 0.02 <= spec.line_length - bars[-1].x <= 0.06
    pitch = np.diff([o.x for o in bars])
    assert np.allclose(pitch, pitch[0]) and 0.1 <= pitch[0] <= 0.2
    cfg = slab_config(INSTRUMENTS[-1])
    assert cfg.frequency == 2.6e9 and cfg.n_samples == 4 * INSTRUMENTS[-1].n_samples
    truth = wall_truth(spec, cfg)
    assert len(truth) == 14 and all(t.x0 < t.x < t.x1 for t in truth[1:-1])
    assert truth[0].x0 == 0.0 and truth[-1].x1 == pytest.approx(spec.line_length)  # cut by the line's ends


def test_apex_coverage_on_known_boxes():
    boxes = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [50, 50, 60, 60]])
    apexes = np.array([[5, 5], [25, 12], [70, 5]])
    cov = apex_coverage(boxes, apexes)
    assert cov["found"].tolist() == [True, False, False] and cov["on"].tolist() == [True, False, False]
    assert cov["found_fraction"] == pytest.approx(1 / 3) and cov["on_fraction"] == pytest.approx(1 / 3)
    cov = apex_coverage(boxes, apexes, slack=2)
    assert cov["found"].tolist() == [True, True, False]
    empty = apex_coverage(np.zeros((0, 4)), apexes)
    assert empty["on_fraction"] is None and empty["found_fraction"] == 0.0


def test_random_export_frames_are_found_around_the_radargram():
    rng = np.random.default_rng(4)
    img = rng.integers(60, 200, size=(256, 500)).astype(np.uint8)
    for _ in range(12):
        layout = random_layout(rng)
        rgba, box = render_export(img, layout)
        assert rgba.shape == (256 + layout.top + layout.bottom, 500 + layout.left + layout.right, 4)
        assert np.all(rgba[..., 0] == rgba[..., 1]) and np.all(rgba[..., 3] == 255)
        assert np.abs(np.subtract(find_radargram(rgba[..., 0].copy()).box, box)).max() <= 2, layout


@pytest.mark.parametrize("pretrigger_ns", [0.2, 0.9, 3.0])
def test_a_records_direct_wave_is_brought_to_pgpr_row_and_boxes_map_back(pretrigger_ns):
    from pipelines.detector.geometry import bscan_image
    from pipelines.detector.layout import TRAINED_DIRECT_WAVE_ROW

    f, dt = 1.0e9, 25e-12  # a 1 GHz record: 8 ns x sqrt(1.6) = 10.1 ns fill the 256 rows
    tr, apex_t, t_w = hyperbola_line(n_traces=161, spacing=0.005, n_samples=900, dt=dt, x0=0.4, depth=0.08, f=f)
    shift = int(round(pretrigger_ns * 1e-9 / dt))
    rec = np.concatenate([np.zeros((tr.shape[0], shift)), tr], axis=1)[:, :900]
    img, m = bscan_image(rec, dt, 0.005, f, TRAINED_DIRECT_WAVE_ROW)
    level = np.abs(img.astype(float) - 128).mean(axis=1)  # the direct wave saturates a band of rows
    band = np.flatnonzero(level >= 0.9 * level.max())
    assert abs((band[0] + band[-1]) / 2 - TRAINED_DIRECT_WAVE_ROW) <= 1.5 and band[-1] - band[0] < 30, band
    direct = shift + t_w / dt  # the direct wave's sample in the file
    assert m.sample_offset == pytest.approx(direct - TRAINED_DIRECT_WAVE_ROW * m.samples_per_row, abs=1.0)
    assert m.n_samples == 900
    (back,) = m.to_file(np.array([[10.0, TRAINED_DIRECT_WAVE_ROW, 20.0, TRAINED_DIRECT_WAVE_ROW + 10]]))
    assert back[1] == pytest.approx(direct, abs=1.0)  # the row goes back to the direct wave's sample
    plain, m0 = bscan_image(rec, dt, 0.005, f)  # without alignment: the record from its first sample
    assert m0.sample_offset == 0.0


def test_instrument_lines_are_labelled_in_the_detectors_pixels_and_kept_without_pickle(tmp_path):
    from pipelines.detector.instruments import instrument_examples, load_examples, save_examples
    from pipelines.detector.train import ImageSource, MixedSource

    ins = Instrument("2.3 GHz test", 2.3e9, 5e-9, 200, 0.004, noise=(0.0, 0.0))
    (line,) = instrument_examples(1, seed=3, instruments=(ins,), n_bars=(2, 2))
    assert line.image.dtype == np.uint8 and line.image.shape[0] == 256 and line.device == "SIM"
    assert len(line.boxes) == 2 and np.all(line.classes == 0)
    b = line.boxes
    assert np.all((b[:, 0] >= 0) & (b[:, 2] <= line.image.shape[1]) & (b[:, 0] < b[:, 2]) & (b[:, 1] < b[:, 3]))
    # each box holds its bar's echo: the strongest column-contrast below the direct wave lies inside
    img = line.image.astype(float) - np.median(line.image, axis=1, keepdims=True)
    for x0, y0, x1, y1 in b:
        inside = np.abs(img[int(y0):int(y1), int(x0):int(x1)]).mean()
        outside = np.abs(img[int(y0):int(y1), :]).mean()
        assert inside > outside
    save_examples(tmp_path / "lines.npz", [line, line])
    back = load_examples(tmp_path / "lines.npz")
    assert len(back) == 2 and np.array_equal(back[1].image, line.image) and np.array_equal(back[0].boxes, line.boxes)
    # a mixed source draws from each source in proportion
    class Tag:
        def __init__(self, k):
            self.k = k

        def draw(self, rng):
            return self.k

    rng = np.random.default_rng(0)
    mix = MixedSource([Tag(0), Tag(1)], [0.75, 0.25])
    share = np.mean([mix.draw(rng) for _ in range(4000)])
    assert 0.22 < share < 0.28
    assert ImageSource(back).draw(rng)[0].shape[0] == 256
    with pytest.raises(ValueError, match="weight"):
        MixedSource([Tag(0)], [0.0])
