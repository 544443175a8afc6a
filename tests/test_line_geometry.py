"""The quick preset's survey lines: Nyquist spacing per soil, whole hyperbolas inside the line,
truth boxes clipped to the record, and the engine's fused kernel equal to whole-grid passes."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pipelines.config import GenerateConfig, preset
from pipelines.physics.constants import C0
from pipelines.physics.solver_native import native_available
from pipelines.physics.simulate import simulate_many
from pipelines.scenes import SceneSpec, build_scene_model, ground_truth, sample_scenes
from pipelines.scenes.line import line_length_of, nyquist_spacing
from pipelines.scenes.media import medium_parts, real_permittivity
from pipelines.scenes.truth import travel_time
from pipelines.scenes.grid import scene_grid

QUICK = GenerateConfig()  # the paper world at the quick scale (Nyquist-spaced lines)


def _spec(medium="dry_sand", mv=0.05, **kw) -> SceneSpec:
    base = dict(scene_id=0, seed=5, split="train", material="metal", fill="solid", diameter=0.1, depth=0.3,
                x_offset=0.0, medium=medium, sand=0.5, clay=0.1, mv_lo=mv, mv_hi=mv, surface="smooth",
                line_length=1.0)
    base.update(kw)
    return SceneSpec(**base)


def test_nyquist_spacing_is_a_quarter_wavelength_in_the_soil_at_the_highest_frequency():
    s = _spec()
    f_hi = max(QUICK.frequencies)
    (soil,) = medium_parts(s, QUICK).materials.values()
    eps = real_permittivity(soil, f_hi)
    assert nyquist_spacing(s, QUICK) == pytest.approx(C0 / (4 * f_hi * math.sqrt(eps)), rel=1e-12)
    wet = _spec(mv=0.2)
    assert nyquist_spacing(wet, QUICK) < 0.8 * nyquist_spacing(s, QUICK)  # slower soil, finer sampling
    # the line is (n_traces - 1) spacings, capped at line_length
    assert line_length_of(wet, QUICK) == pytest.approx((QUICK.n_traces - 1) * nyquist_spacing(wet, QUICK))
    capped = replace(QUICK, line_length=0.5)
    assert line_length_of(s, capped) == 0.5
    fixed = replace(QUICK, trace_spacing=0.02)
    assert line_length_of(wet, fixed) == pytest.approx((QUICK.n_traces - 1) * 0.02)


def test_sampled_scenes_carry_their_line_and_it_fits_the_pipe():
    cfg = replace(QUICK, scenes_per_material=8)
    specs = sample_scenes(cfg)
    lengths = {s.scene_id: s.line_length for s in specs}
    assert all(0 < v <= cfg.line_length for v in lengths.values())
    for s in specs:
        assert s.line_length == pytest.approx(line_length_of(s, cfg))
        assert abs(s.x_offset) + s.diameter / 2 <= s.line_length / 2 + cfg.margin
        plan = scene_grid(s, cfg, cfg.frequencies[0])
        assert plan.soil_width == pytest.approx(s.line_length + 2 * cfg.margin)
    dry = [s.line_length for s in specs if s.medium == "dry_sand"]
    wet = [s.line_length for s in specs if s.medium == "wet_sand"]
    assert min(dry) > max(wet)  # fast soil, long line


def test_quick_truth_boxes_end_inside_the_line():
    """The issue's goal: at least 90 % of the in-window truth boxes hold both legs (geometry only)."""
    specs = sample_scenes(QUICK)[::10]
    inside = total = 0
    for s in specs:
        for f in QUICK.frequencies:
            t = ground_truth(s, QUICK, f)
            if t.in_window:
                total += 1
                inside += t.box_x[0] > -s.line_length / 2 + 1e-9 and t.box_x[1] < s.line_length / 2 - 1e-9
    assert total >= 60 and inside / total >= 0.9


def test_box_legs_end_where_the_echo_leaves_the_record():
    cfg = replace(QUICK, time_window=12e-9)
    s = _spec(depth=0.25, line_length=1.6)
    f = cfg.frequencies[0]
    t = ground_truth(s, cfg, f)
    assert t.in_window and t.apex_time + 2 / f > cfg.time_window  # 2 periods late is past the window
    plan = scene_grid(s, cfg, f)
    edge = float(travel_time(t.box_x[1], 0.0, t.depth_below_antenna, s.diameter / 2, t.velocity, f,
                             plan.tx_rx_offset))
    assert edge == pytest.approx(cfg.time_window, rel=1e-6)
    assert t.box_time[1] == pytest.approx(cfg.time_window)
    longer = ground_truth(s, replace(cfg, time_window=20e-9), f)
    assert longer.box_x[1] > t.box_x[1]


@pytest.mark.skipif(not native_available(), reason="native kernel unavailable")
def test_fused_native_kernel_equals_whole_grid_passes_on_a_dispersive_scene():
    """The row-fused native update (H, E with Debye parts B+A, PML per row) against the torch
    solver, which runs gprMax's whole-grid passes in order: one heterogeneous Debye soil."""
    cfg = replace(QUICK, frequencies=(250e6,), time_window=6e-9, n_traces=3)
    s = _spec(medium="heterogeneous", mv=0.05, mv_hi=0.2, depth=0.15, line_length=0.3)
    model = build_scene_model(s, cfg, 250e6)
    a = simulate_many([model], 3, backend="native", check_resolution=False)[0].traces
    b = simulate_many([model], 3, backend="torch", check_resolution=False)[0].traces
    peak = np.abs(b).max()
    assert peak > 0 and np.abs(a - b).max() <= 1e-5 * peak
