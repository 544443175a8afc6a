"""Scenes: the sampler's balance, strata, splits and validation; models, grids and truth."""

import collections
import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from pipelines.config import ConfigError, GenerateConfig, PRESETS
from pipelines.physics.constants import C0
from pipelines.physics.grid import rasterise
from pipelines.physics.model import Cylinder
from pipelines.scenes import (SceneSpec, build_scene_model, build_scene_models, ground_truth,
                              sample_scenes, sample_times, scene_grid, trace_positions)
from pipelines.scenes.grid import tidy_cell
from pipelines.scenes.media import medium_parts, static_permittivity
from pipelines.scenes.sampler import scene_seed
from pipelines.scenes.surfaces import surface_level

CFG = GenerateConfig()


@pytest.fixture(scope="module")
def scenes():
    return sample_scenes(CFG)


def _spread(counter, keys):
    values = [counter[k] for k in keys]
    return max(values) - min(values)


def test_sampler_counts_are_balanced_per_material(scenes):
    spm = CFG.scenes_per_material
    assert len(scenes) == 3 * spm == 300
    assert [s.scene_id for s in scenes] == list(range(300))
    by_material = collections.Counter(s.material for s in scenes)
    assert by_material == {"metal": 100, "pvc": 100, "concrete": 100}
    for material in CFG.materials:
        mine = [s for s in scenes if s.material == material]
        assert collections.Counter(s.medium for s in mine) == dict.fromkeys(CFG.media, 25)
        assert collections.Counter(s.surface for s in mine) == dict.fromkeys(CFG.surfaces, 25)
        fills = collections.Counter(s.fill for s in mine)
        assert sorted(fills.values()) == [33, 33, 34]
        combos = collections.Counter((s.medium, s.surface, s.fill) for s in mine)
        assert len(combos) == 48  # every combination appears ...
        assert set(combos.values()) <= {2, 3}  # ... floor or ceil of 100 / 48 times


def test_sampler_balance_with_a_remainder_smaller_than_the_levels():
    cfg = replace(CFG, scenes_per_material=7)
    for material in CFG.materials:
        mine = [s for s in sample_scenes(cfg) if s.material == material]
        for factor, levels in (("medium", CFG.media), ("surface", CFG.surfaces), ("fill", CFG.fills)):
            assert _spread(collections.Counter(getattr(s, factor) for s in mine), levels) <= 1


def test_continuous_factors_are_latin_hypercube_strata(scenes):
    spm = CFG.scenes_per_material
    for material in CFG.materials:
        mine = [s for s in scenes if s.material == material]
        for name in ("diameter", "depth", "x_offset", "sand"):
            lo, hi = getattr(CFG, name)
            values = np.array([getattr(s, name) for s in mine])
            assert values.min() >= lo and values.max() <= hi
            strata = np.floor((values - lo) / (hi - lo) * spm).astype(int)
            assert sorted(strata) == list(range(spm)), name  # one scene per stratum
        clay = np.array([s.clay for s in mine])
        sand = np.array([s.sand for s in mine])
        assert clay.min() >= CFG.clay[0] and clay.max() <= CFG.clay[1]
        assert np.all(sand + clay <= 1.0 + 1e-12)


def test_water_fraction_bands_per_medium(scenes):
    lo, hi = CFG.mv
    span = hi - lo
    for s in scenes:
        assert lo <= s.mv_lo <= s.mv_hi <= hi
        if s.medium == "dry_sand":
            assert s.mv_lo == s.mv_hi <= lo + 0.25 * span + 1e-12
        elif s.medium == "wet_sand":
            assert s.mv_lo == s.mv_hi >= lo + 0.6 * span - 1e-12
        elif s.medium == "heterogeneous":
            assert s.mv_hi - s.mv_lo == pytest.approx(0.5 * span)


def test_sampler_is_deterministic_and_seeded(scenes):
    again = sample_scenes(CFG)
    assert again == scenes
    other = sample_scenes(replace(CFG, seed=1))
    assert other != scenes
    assert [s.seed for s in scenes] == [scene_seed(CFG.seed, s.scene_id) for s in scenes]
    assert len({s.seed for s in scenes}) == len(scenes)
    expected = int(np.random.SeedSequence([0, 17]).generate_state(1)[0])
    assert scenes[17].seed == expected


def test_splits_are_disjoint_and_in_proportion(scenes):
    ids = collections.defaultdict(set)
    for s in scenes:
        ids[s.split].add(s.scene_id)
    assert set(ids) == {"train", "val", "test"}
    assert not (ids["train"] & ids["val"]) and not (ids["train"] & ids["test"]) and not (ids["val"] & ids["test"])
    assert sum(len(v) for v in ids.values()) == len(scenes)
    for material in CFG.materials:
        counts = collections.Counter(s.split for s in scenes if s.material == material)
        assert counts == {"train": 70, "val": 15, "test": 15}
        for medium in CFG.media:  # stratified: each medium's 25 scenes split ~ 70/15/15
            c = collections.Counter(s.split for s in scenes if s.material == material and s.medium == medium)
            assert abs(c["train"] - 17.5) <= 1.5 and c["val"] >= 3 and c["test"] >= 3


@pytest.mark.parametrize("override, field", [
    ({"diameter": (0.3, 0.1)}, "diameter"),
    ({"diameter": (0.0, 0.1)}, "diameter"),
    ({"depth": (0.5, 0.1)}, "depth"),
    ({"depth": (0.1, 3.0)}, "depth"),  # deeper than the time window could ever show
    ({"x_offset": (-0.6, 0.6)}, "x_offset"),  # beyond the domain
    ({"sand": (0.9, 0.1)}, "sand"),
    ({"clay": (0.2, 0.1)}, "clay"),
    ({"mv": (0.3, 0.1)}, "mv"),
    ({"media": ("dry_sand", "mud")}, "media"),
    ({"surfaces": ("smooth", "snow")}, "surfaces"),
    ({"materials": ("metal", "wood")}, "materials"),
    ({"fills": ("solid", "oil")}, "fills"),
    ({"split": (0.5, 0.2, 0.2)}, "split"),
])
def test_every_validation_error_names_its_field(override, field):
    with pytest.raises(ConfigError, match=rf"generate\.{field}\b"):
        sample_scenes(replace(CFG, **override))


def test_counts_are_checked_where_declared():
    with pytest.raises(ValueError, match=r"generate\.scenes_per_material must be at least 1 \(got 0\)"):
        replace(CFG, scenes_per_material=0)


def test_presets_are_valid():
    for p in PRESETS.values():
        scenes = sample_scenes(p.generate)
        assert len(scenes) == len(p.generate.materials) * p.generate.scenes_per_material


def _spec(medium="dry_sand", surface="smooth", material="metal", fill="solid", **kw):
    mv = (0.06, 0.18) if medium == "heterogeneous" else (0.1, 0.1)
    base = dict(scene_id=0, seed=1234, split="train", material=material, fill=fill, diameter=0.12,
                depth=0.25, x_offset=0.07, medium=medium, sand=0.3, clay=0.1, mv_lo=mv[0],
                mv_hi=mv[1], surface=surface, line_length=0.8)
    base.update(kw)
    return SceneSpec(**base)


@pytest.mark.parametrize("medium", CFG.media)
def test_models_build_for_every_surface_fill_and_material(medium):
    f = 3e8
    for surface, fill, material in itertools.product(CFG.surfaces, CFG.fills, CFG.materials):
        s = _spec(medium, surface, material, fill)
        m = build_scene_model(s, CFG, f)
        cells = rasterise(m)
        names = {cells.materials[k].name for k in np.unique(cells.material)}
        pipe = {"metal": "pec", "pvc": "pvc", "concrete": "concrete"}[material]
        assert pipe in names
        assert ("water" in names) == (surface == "water" or fill == "water")
        assert ("grass" in names) == (surface == "grass")
        if medium == "pavement":
            assert {"asphalt", "base_course", "soil_0"} <= names
        if medium == "heterogeneous":
            assert len([n for n in names if n.startswith("soil_")]) >= CFG.n_soil_materials - 1
        # the pipe is where the spec says
        cyl = [g for g in m.geometry if isinstance(g, Cylinder)]
        assert cyl[0].radius == pytest.approx(s.diameter / 2)
        plan = scene_grid(s, CFG, f)
        assert cyl[0].cx - plan.x_centre == pytest.approx(s.x_offset)
        top = plan.ground_y + surface_level(s, CFG) - s.depth
        assert cyl[0].cy + cyl[0].radius == pytest.approx(top)
        if fill != "solid":
            wall = cyl[0].radius - cyl[1].radius
            assert wall == pytest.approx(max(0.1 * s.diameter, plan.dx))


def test_build_scene_models_gives_one_model_per_frequency():
    models = build_scene_models(_spec(), CFG)
    assert [m.waveforms["ricker"].frequency for m in models] == list(CFG.frequencies)
    cells = [m.cell[0] for m in models]
    assert cells == sorted(cells, reverse=True)  # higher frequency, finer grid


def test_survey_line_geometry():
    s = _spec()
    plan = scene_grid(s, CFG, 5e8)
    m = build_scene_model(s, CFG, 5e8)
    x = trace_positions(s, CFG)
    assert len(x) == CFG.n_traces and x[0] == -s.line_length / 2 and x[-1] == s.line_length / 2
    src, rx = m.sources[0], m.receivers[0]
    assert rx.x - src.x == pytest.approx(plan.tx_rx_offset)
    assert abs(plan.tx_rx_offset - 0.04) <= plan.dx / 2
    assert (src.x + rx.x) / 2 - plan.x_centre == pytest.approx(x[0], abs=1e-3 * plan.dx)
    assert m.src_step == m.rx_step == (pytest.approx(s.line_length / (CFG.n_traces - 1)), 0.0)
    assert src.y == rx.y == pytest.approx(plan.ground_y + 2 * plan.dx)
    # every trace's source and receiver snap exactly the offset's cells apart
    k = np.arange(CFG.n_traces)
    si = np.floor((src.x + k * m.src_step[0]) / plan.dx + 0.5)
    ri = np.floor((rx.x + k * m.rx_step[0]) / plan.dx + 0.5)
    assert np.all(ri - si == round(plan.tx_rx_offset / plan.dx))


def test_the_domain_contains_every_pipe_with_margin(scenes):
    for s in scenes[::3]:
        for f in CFG.frequencies:
            plan = scene_grid(s, CFG, f)
            m = build_scene_model(s, CFG, f, plan)
            c = [g for g in m.geometry if isinstance(g, Cylinder)][0]
            pml = plan.pml_cells * plan.dx
            assert c.cx - c.radius >= pml and c.cx + c.radius <= plan.domain[0] - pml
            assert c.cy - c.radius >= pml + CFG.margin - 1e-9  # soil below the pipe
            assert c.cy + c.radius <= plan.ground_y - 0.09  # under the surface
            assert plan.antenna_y < plan.domain[1] - pml - 2 * plan.dx
            assert plan.shape == m.shape


def test_the_grid_resolves_the_soil_at_every_frequency(scenes):
    for s in scenes[::5]:
        parts = medium_parts(s, CFG)
        eps = max(static_permittivity(parts.materials[n]) for n in parts.soil)
        for f in CFG.frequencies:
            plan = scene_grid(s, CFG, f)
            lam = C0 / (2.8 * f * math.sqrt(eps))
            assert lam / plan.dx >= CFG.cells_per_wavelength
            assert plan.cells_per_wavelength >= CFG.cells_per_wavelength
            assert plan.cells_per_wavelength < CFG.cells_per_wavelength * 1.11  # tidy, not wasteful
            assert plan.cost == plan.n_traces * plan.n_cells * plan.iterations
            assert plan.n_cells == plan.shape[0] * plan.shape[1]


def test_grid_is_tidy_and_time_window_shared():
    assert tidy_cell(2.65e-3) == pytest.approx(2.6e-3)
    assert tidy_cell(0.0123) == pytest.approx(0.012)
    s = _spec("wet_sand", mv_lo=0.2, mv_hi=0.2)
    plans = [scene_grid(s, CFG, f) for f in CFG.frequencies]
    for p in plans:
        assert p.iterations * p.dt >= CFG.time_window
        assert (p.iterations - 2) * p.dt < CFG.time_window
        assert p.soil_depth == plans[0].soil_depth and p.ref_cell == plans[-1].dx


def test_ground_truth_geometry_in_a_homogeneous_soil():
    s = _spec("dry_sand", mv_lo=0.05, mv_hi=0.05)
    f = 5e8
    g = ground_truth(s, CFG, f)
    plan = scene_grid(s, CFG, f)
    eps = medium_parts(s, CFG).materials["soil_0"]
    from pipelines.scenes.media import real_permittivity
    v_soil = C0 / math.sqrt(real_permittivity(eps, f))
    gap = 2 * plan.dx
    tau = gap / C0 + s.depth / v_soil
    assert g.depth_below_antenna == pytest.approx(gap + s.depth)
    off = plan.tx_rx_offset / 2
    v = g.velocity
    expect = math.sqrt(2) / f + 2 * (math.sqrt(off**2 + (gap + s.depth + 0.06) ** 2) - 0.06) / v
    assert g.depth_below_antenna / v == pytest.approx(tau, rel=1e-9)
    assert g.apex_time == pytest.approx(expect, rel=1e-9)
    assert g.apex_x == s.x_offset
    pitch = s.line_length / (CFG.n_traces - 1)
    assert g.apex_trace == pytest.approx((s.x_offset + 0.4) / pitch)
    assert g.apex_sample == pytest.approx(g.apex_time / (CFG.time_window / CFG.n_samples))
    assert sample_times(CFG)[1] == pytest.approx(g.sample_period)
    # box: starts a period before the apex, ends a period after the edges' arrival
    t0, t1 = g.box_time
    assert t0 == pytest.approx(g.apex_time - 1 / f)
    x0, x1 = g.box_x
    assert -0.4 <= x0 < g.apex_x < x1 <= 0.4
    i0, i1, k0, k1 = g.box_index
    assert i0 <= g.apex_trace <= i1 and k0 <= g.apex_sample <= k1
    assert k1 <= CFG.n_samples - 1 and i1 <= CFG.n_traces - 1
    assert g.in_window


def test_ground_truth_box_edges_are_two_periods_late():
    s = _spec("wet_sand", mv_lo=0.2, mv_hi=0.2, depth=0.15, x_offset=0.0, diameter=0.05)
    f = 8e8
    g = ground_truth(s, CFG, f)
    from pipelines.scenes.truth import travel_time
    plan = scene_grid(s, CFG, f)
    args = (0.0, g.depth_below_antenna, 0.025, g.velocity, f, plan.tx_rx_offset)
    x0, x1 = g.box_x
    assert -0.4 < x0 and x1 < 0.4  # a shallow pipe in slow soil: steep hyperbola
    assert float(travel_time(x1, *args)) - g.apex_time == pytest.approx(2 / f, rel=1e-6)
    assert g.box_time[1] == pytest.approx(float(travel_time(x1, *args)) + 1 / f)


def test_ground_truth_sees_a_slower_column_over_water_and_pavement():
    dry = ground_truth(_spec("dry_sand", x_offset=0.0, mv_lo=0.02, mv_hi=0.02), CFG, 5e8)
    pave = ground_truth(_spec("pavement", x_offset=0.0, mv_lo=0.02, mv_hi=0.02), CFG, 5e8)
    assert pave.velocity < 0.9 * dry.velocity  # asphalt and base course are slower than dry soil
    from pipelines.scenes.surfaces import water_troughs
    probe = _spec("dry_sand", "water", mv_lo=0.02, mv_hi=0.02)
    trough = max(water_troughs(probe, CFG), key=lambda t: t.width)
    under = replace(probe, x_offset=trough.x)
    wet = ground_truth(under, CFG, 5e8)
    plain = ground_truth(replace(under, surface="smooth"), CFG, 5e8)
    assert wet.apex_time > plain.apex_time + 0.05e-9  # a few cm of water (eps 80) on top


def test_deep_pipe_in_wet_soil_is_flagged_out_of_window():
    s = _spec("wet_sand", mv_lo=0.25, mv_hi=0.25, sand=0.9, clay=0.05, depth=0.5)
    g = ground_truth(s, CFG, CFG.frequencies[0])
    assert not g.in_window and g.box_index[3] == CFG.n_samples - 1


_SCENES_DIGEST_SCRIPT = """
import hashlib, json
from dataclasses import asdict
from pipelines.config import GenerateConfig
from pipelines.config.presets import preset
from pipelines.scenes import ground_truth, sample_scenes
h = hashlib.sha256()
for g in (GenerateConfig(), preset("smoke").generate, preset("quick").generate, preset("pgpr").generate):
    specs = sample_scenes(g)
    h.update(json.dumps([asdict(s) for s in specs]).encode())
    for s in specs[::25]:
        for f in g.frequencies:
            h.update(json.dumps(asdict(ground_truth(s, g, f)), default=str).encode())
print(h.hexdigest())
"""


def _avx512_dispatch_targets() -> list[str]:
    """numpy's runtime SIMD targets of the AVX-512 family that this CPU can run."""
    try:
        from numpy._core import _multiarray_umath as mu
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as mu
    return [t for t in mu.__cpu_dispatch__ if (t == "X86_V4" or t.startswith("AVX512")) and mu.__cpu_features__.get(t)]


def test_scenes_and_truth_are_the_same_bits_with_and_without_numpy_s_avx512_routines():
    """Every preset's scene specs and ground truth do not depend on the CPU's SIMD width.
    numpy dispatches some float64 routines (power, exp, log) to AVX-512 code that differs in the
    last bit from the C library's; the Peplinski powers took that path and moved scene line
    lengths and truth times between machines (docs/robustness.md, "The same numbers on every
    CPU"). With those targets switched off, numpy computes what it computes on an AVX2 CPU."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    targets = _avx512_dispatch_targets()
    if not targets:
        pytest.skip("this CPU runs no AVX-512 numpy routines: both runs would take the same code")
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    digests = []
    for disabled in ("", " ".join(targets)):
        run_env = {**env, "NPY_DISABLE_CPU_FEATURES": disabled} if disabled else env
        out = subprocess.run([sys.executable, "-c", _SCENES_DIGEST_SCRIPT], capture_output=True, text=True,
                             cwd=root, env=run_env, check=True)
        digests.append(out.stdout.split()[-1])
    assert digests[0] == digests[1]
