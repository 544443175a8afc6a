"""The paper preset's scene design (issue #34 item 3): each scene and frequency simulated only as
long, and its soil only as deep, as its pipe's echoes need (``generate.window_rule = "pipe"``,
pipelines.scenes.window); the smoke and quick presets unchanged."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pipelines.config import ConfigError, GenerateConfig, apply_overrides, preset
from pipelines.physics.constants import C0
from pipelines.physics.grid import rasterise
from pipelines.scenes import build_scene_model, ground_truth, sample_scenes, scene_grid
from pipelines.scenes.grid import ANTENNA_CELLS, soil_depth
from pipelines.scenes.media import medium_parts, static_permittivity
from pipelines.scenes.pipes import PIPE_MATERIALS
from pipelines.scenes.window import far_side_time, simulated_window

PAPER = preset("paper").generate
F = 900e6


@pytest.fixture(scope="module")
def paper_scenes():
    specs = sample_scenes(PAPER)
    return specs[::len(specs) // 24]


def _soil_index(spec, cfg) -> float:
    parts = medium_parts(spec, cfg)
    return math.sqrt(static_permittivity(parts.materials[parts.soil[0]]))


def _homogeneous(paper_scenes, fill: str):
    spec = next(s for s in paper_scenes if s.medium == "dry_sand")
    return replace(spec, surface="smooth", fill=fill, depth=0.8, diameter=0.3, x_offset=0.0)


def test_the_window_covers_the_deepest_pipe_s_far_side_two_way_plus_the_margin(paper_scenes):
    # known answer: the preset's deepest pipe (top 0.8 m, 0.3 m wide) in a dry, homogeneous sand
    for fill in ("solid", "air", "water"):
        spec = _homogeneous(paper_scenes, fill)
        n_soil = _soil_index(spec, PAPER)
        for f in PAPER.frequencies:
            plan = scene_grid(spec, PAPER, f)
            wall = 0.1 * spec.diameter
            bore = spec.diameter - 2 * wall
            inside = {"solid": spec.diameter * math.sqrt(4.94),
                      "air": 2 * wall * math.sqrt(4.94) + bore,
                      "water": 2 * wall * math.sqrt(4.94) + bore * math.sqrt(80.0)}[fill]
            one_way = ANTENNA_CELLS * plan.dx / C0 + (0.8 * n_soil + max(0.3 * n_soil, inside)) / C0
            want = math.sqrt(2) / f + 2 * one_way + 4 / f
            assert plan.window == pytest.approx(min(want, 25e-9), rel=1e-12)
            assert plan.iterations == math.ceil(plan.window / plan.dt) + 1
    # the window is the label's blind spot: the same for metal, PVC and concrete
    spec = _homogeneous(paper_scenes, "water")
    assert len({scene_grid(replace(spec, material=m), PAPER, F).window for m in PIPE_MATERIALS}) == 1


def test_each_frequency_gets_its_own_window_and_soil_no_deeper_than_the_fixed_rule(paper_scenes):
    fixed = replace(PAPER, window_rule="fixed")
    shorter = 0
    for spec in paper_scenes:
        windows = []
        for f in PAPER.frequencies:
            plan, old = scene_grid(spec, PAPER, f), scene_grid(spec, fixed, f)
            assert plan.window <= PAPER.time_window and old.window == PAPER.time_window
            assert plan.grid_depth <= plan.soil_depth == old.soil_depth == old.grid_depth
            assert (plan.dx, plan.shape[0], plan.x_centre) == (old.dx, old.shape[0], old.x_centre)
            assert plan.cost <= old.cost
            windows.append(plan.window)
        shorter += windows[-1] < PAPER.time_window
        assert windows == sorted(windows, reverse=True)  # a longer wavelet at lower frequency
    assert shorter >= len(paper_scenes) // 2


def test_the_hyperbola_s_apex_and_box_fit_in_the_exact_part_of_the_window(paper_scenes):
    for spec in paper_scenes[::2]:
        for f in PAPER.frequencies:
            plan = scene_grid(spec, PAPER, f)
            t = ground_truth(spec, PAPER, f)
            if plan.window < PAPER.time_window:
                assert t.in_window and t.apex_time < plan.window
                assert t.box_time[1] <= plan.window - PAPER.window_taper_periods / f
            lo, hi = t.box_index[:2]
            assert 0 <= lo <= t.apex_trace <= hi <= PAPER.n_traces - 1


def test_a_shallower_grid_keeps_the_fixed_grid_s_materials_row_for_row(paper_scenes):
    fixed = replace(PAPER, window_rule="fixed")
    spec = next(s for s in paper_scenes if s.medium == "heterogeneous")
    for surface in ("rough", "grass"):
        s = replace(spec, surface=surface, depth=0.12, diameter=0.05)
        new, old = (rasterise(build_scene_model(s, c, F)) for c in (PAPER, fixed))
        cut = old.material.shape[1] - new.material.shape[1]
        assert cut > 0 and new.material.shape[0] == old.material.shape[0]
        assert [new.materials[k].name for k in np.unique(new.material)] == \
            [old.materials[k].name for k in np.unique(old.material[:, cut:])]
        names = np.array([m.name for m in new.materials])
        old_names = np.array([m.name for m in old.materials])
        assert np.array_equal(names[new.material][:, 10:], old_names[old.material][:, cut + 10:])


def _small(**changes):
    return replace(PAPER, scenes_per_material=1, frequencies=(F,), n_traces=6, line_length=0.3,
                   trace_spacing=0.3 / 5, x_offset=(-0.05, 0.05), **changes)


@pytest.mark.parametrize("medium, surface, fill, mv", [("dry_sand", "smooth", "water", 0.02),
                                                       ("wet_sand", "grass", "solid", 0.2)])
def test_the_stored_record_is_the_fixed_rule_s_up_to_the_taper_and_zero_after(medium, surface, fill, mv):
    from pipelines.stages.generate import simulate_scene

    cfg = _small()
    spec = replace(sample_scenes(cfg)[1], medium=medium, surface=surface, fill=fill, mv_lo=mv, mv_hi=mv,
                   depth=0.15, diameter=0.1)
    plan = scene_grid(spec, cfg, F)
    assert plan.window < cfg.time_window and plan.grid_depth < plan.soil_depth
    new = simulate_scene(spec, cfg)
    old = simulate_scene(spec, replace(cfg, window_rule="fixed"))
    assert new["window_native"] == [plan.window] and sum(new["cell_updates"]) < sum(old["cell_updates"]) / 2
    a, b = old["traces"][0], new["traces"][0]
    dts = cfg.time_window / cfg.n_samples
    exact = int((plan.window - cfg.window_taper_periods / F) / dts)
    after = int(math.ceil(plan.window / dts)) + 1
    peak = float(np.abs(a).max())
    assert np.abs(a[:, :exact] - b[:, :exact]).max() <= 2.0 ** -11 * peak  # float16's step at the peak
    assert not b[:, after:].any()
    assert np.all(np.abs(b[:, exact:after]) <= np.abs(a[:, exact:after]) + 2.0 ** -11 * peak)


@pytest.mark.parametrize("field, value, words", [
    ("window_rule", "longest", "generate.window_rule must be one of fixed, pipe"),
    ("window_periods", "-1", "generate.window_periods must be a finite number"),
    ("window_periods", "nan", "generate.window_periods"),
    ("window_taper_periods", "inf", "generate.window_taper_periods: expected a finite number"),
    ("window_taper_periods", "5", "generate.window_taper_periods (5) must not exceed generate.window_periods"),
])
def test_bad_window_values_are_refused_naming_the_field(field, value, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        apply_overrides(preset("paper"), {f"generate.{field}": value})


def test_the_dataclass_itself_refuses_them():
    from pipelines.config import GenerateConfig

    for field, value in (("window_taper_periods", math.inf), ("window_periods", math.nan), ("window_rule", "")):
        with pytest.raises(ValueError, match=f"generate.{field}"):
            GenerateConfig(**{field: value})


def test_a_window_too_short_for_the_truth_box_is_refused_by_the_sampler():
    cfg = replace(PAPER, window_periods=3.5, window_taper_periods=1.0)
    with pytest.raises(ConfigError, match="generate.window_periods: 3.5 periods minus the 1"):
        sample_scenes(cfg)
    sample_scenes(replace(cfg, window_rule="fixed", scenes_per_material=1))  # fixed: the fields do nothing


def test_smoke_and_quick_keep_their_grids_windows_and_dataset_hashes():
    from pipelines.stages.generate import _faded, config_hash

    # the hashes their datasets had before the window fields existed (commit c32136e)
    assert config_hash(preset("smoke").generate) == "8c93de14946719b6c56e3f81457eb86460ee01b70e01134b4df9c22dd03bcbe4"
    # the quick preset's paper world before the utilities world: the dataclass defaults
    assert config_hash(GenerateConfig()) == "9a0be7f2d93d37deb08790ca588a555dc103f697fb3aaae6b5ce6dffa4408c6d"
    for cfg in (preset("smoke").generate, GenerateConfig()):
        assert cfg.window_rule == "fixed"
        for spec in sample_scenes(cfg)[::7]:
            for f in cfg.frequencies:
                plan = scene_grid(spec, cfg, f)
                assert plan.window == cfg.time_window and plan.grid_depth == plan.soil_depth == soil_depth(spec, cfg)
                assert build_scene_model(spec, cfg, f, plan).time_window == cfg.time_window
                assert simulated_window(spec, cfg, f, ANTENNA_CELLS * plan.dx, plan.dx) == cfg.time_window
    x = np.arange(12, dtype=np.float32).reshape(2, 6)
    assert _faded(x, 1e-9, 3e-9, F, preset("smoke").generate) is x
    # a paper window that reaches the stored record's end is not faded either
    assert _faded(x, 1e-9, PAPER.time_window, F, PAPER) is x
    assert far_side_time(sample_scenes(preset("smoke").generate)[0], preset("smoke").generate, 0.01, 0.005) > 0
