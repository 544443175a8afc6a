"""The utilities world (issue #29 items 1-2; docs/design.md section 4, "The utilities world"):
its typed config and refusals, the sampler's distributions, pipes painted with sub-cell
averaging at every frequency (fills, thin walls, the cage), the cell rule, its datasets'
scene fields, and the paper world left exactly as it was."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import fields, replace

import numpy as np
import pytest

from pipelines.config import ConfigError, GenerateConfig, PipelineConfig, ScenesConfig, preset, resolve_config
from pipelines.config.world import concrete_wall
from pipelines.physics.grid import rasterise
from pipelines.physics.model import Material, MaterialMap
from pipelines.physics.subcell import cell_fractions
from pipelines.scenes import build_scene_model, sample_scenes, scene_grid
from pipelines.scenes.build import pipe_centre, spec_pipe
from pipelines.scenes.grid import rule_cell, soil_eps_max
from pipelines.scenes.spec import PAPER_FIELDS, UTILITY_FIELDS, SceneSpec, spec_fields
from pipelines.scenes.utility_pipes import pipe_paints
from pipelines.vocabulary import MATERIALS, UTILITY_FILLS

WORLD = ScenesConfig(materials="utilities")
#: The world's full bands; a window long enough for a 1.5 m crown in the driest soil.
FULL = replace(GenerateConfig(), scenes=WORLD, time_window=40e-9, scenes_per_material=30)
#: A small domain (short line, shallow crowns, narrow bands) to build models at 250 MHz-1 GHz.
SMALL = replace(GenerateConfig(), n_traces=6, trace_spacing=0.05, x_offset=(-0.02, 0.02), margin=0.1,
                scenes_per_material=3, frequencies=(250e6, 500e6, 1000e6), time_window=20e-9,
                scenes=replace(WORLD, depth=(0.3, 0.35), metal_diameter=(0.05, 0.2), shared_diameter=(0.30, 0.32)))


@pytest.fixture(scope="module")
def full():
    return sample_scenes(FULL)


def _spec(cfg: GenerateConfig, **kw) -> SceneSpec:
    """A wet-sand utilities scene of ``cfg`` changed by ``kw``."""
    base = dict(scene_id=0, seed=7, split="train", material="pvc", fill="air", diameter=0.1, depth=0.3,
                x_offset=0.0, medium="wet_sand", sand=0.5, clay=0.2, mv_lo=0.2, mv_hi=0.2, surface="smooth",
                line_length=0.25, wall=0.004, eps_wall=3.0, sigma_wall=0.0)
    base.update(kw)
    return SceneSpec(**base)


def _map(model) -> MaterialMap:
    """The pipe's averaged map (the last geometry object of a utilities scene)."""
    m = model.geometry[-1]
    assert isinstance(m, MaterialMap)
    return m


# --- the config ------------------------------------------------------------------------------

def test_the_paper_world_is_the_default_and_the_paper_presets():
    assert GenerateConfig().scenes.materials == "paper"
    for name in ("smoke", "paper", "pgpr"):
        assert preset(name).generate.scenes.materials == "paper"
    for name in ("quick", "standard"):
        assert preset(name).generate.scenes.materials == "utilities"
        assert resolve_config(name, sets=["scenes.materials=paper"]).generate.scenes.materials == "paper"
    cfg = resolve_config("quick", sets=["scenes.materials=utilities", "generate.scenes.depth=0.3,0.8"])
    assert cfg.generate.scenes.utilities and cfg.generate.scenes.depth == (0.3, 0.8)
    assert resolve_config("paper", sets=["scenes.materials=paper"]).generate.scenes.materials == "paper"


def test_a_scenes_toml_table_sets_the_world(tmp_path):
    path = tmp_path / "world.toml"
    path.write_text('[scenes]\nmaterials = "utilities"\npvc_eps = [2.9, 3.1]\n[generate]\nn_traces = 8\n')
    cfg = resolve_config("quick", [path])
    assert cfg.generate.scenes.utilities and cfg.generate.scenes.pvc_eps == (2.9, 3.1)
    assert cfg.generate.n_traces == 8


@pytest.mark.parametrize("kwargs, field, words", [
    (dict(pvc_wall_fraction=(0.1, 0.6)), "pvc_wall_fraction", "thicker than the radius"),
    (dict(shared_diameter=(0.05, 0.4)), "shared_diameter", "thicker than its radius"),
    (dict(pvc_eps=(0.5, 3.0)), "pvc_eps", "at least 1"),
    (dict(concrete_eps=(0.9, 8.0)), "concrete_eps", "at least 1"),
    (dict(shared_diameter=(0.45, 0.30)), "shared_diameter", "PVC and concrete share is empty"),
    (dict(depth=(1.5, 0.3)), "depth", "inverted"),
    (dict(concrete_sigma=(-0.01, 0.05)), "concrete_sigma", ">= 0"),
    (dict(partial_level=(0.0, 0.5)), "partial_level", "inside"),
    (dict(bar_diameter=0.05), "bar_diameter", "thinnest concrete wall"),
    (dict(cage_probability=1.5), "cage_probability", "probability"),
    (dict(materials="gprmax"), "materials", "paper, utilities"),
    (dict(fills=("air", "air")), "fills", "each once"),
    (dict(mv=(0.1, 1.2)), "mv", "max < 1"),
    (dict(metal_diameter=(0.0, 0.3)), "metal_diameter", "> 0"),
])
def test_bad_ranges_are_refused_naming_the_field(kwargs, field, words):
    with pytest.raises(ConfigError, match=rf"^scenes\.{field}: .*{words}"):
        ScenesConfig(**kwargs)


def test_set_names_the_world_field_once():
    with pytest.raises(ConfigError, match=r"^scenes\.pvc_eps: a relative permittivity must be at least 1"):
        resolve_config("quick", sets=["generate.scenes.pvc_eps=0.5,3"])
    with pytest.raises(ConfigError, match=r"^scenes\.pvc_wall_fraction: .*thicker than the radius"):
        resolve_config("quick", sets=["scenes.pvc_wall_fraction=0.1,0.6"])


def test_the_sampler_refuses_what_the_domain_cannot_hold_naming_the_world_field():
    with pytest.raises(ConfigError, match=r"^scenes\.fills: unknown name 'solid'"):
        sample_scenes(replace(FULL, scenes=replace(WORLD, fills=("air", "solid"))))
    with pytest.raises(ConfigError, match=r"^scenes\.depth: a pipe 1.5 m deep echoes"):
        sample_scenes(replace(FULL, time_window=15e-9))


# --- the sampler -----------------------------------------------------------------------------

def test_labels_and_fills_are_the_vocabulary_s(full):
    assert {s.material for s in full} == set(MATERIALS)
    assert {s.fill for s in full} == set(UTILITY_FILLS)
    for m in MATERIALS:
        counts = [sum(s.material == m and s.fill == f for s in full) for f in UTILITY_FILLS]
        assert counts == [10, 10, 10]  # balanced per material


def test_diameters_come_from_the_material_bands_with_one_shared_band(full):
    for m in MATERIALS:
        d = np.array([s.diameter for s in full if s.material == m])
        lo, hi = WORLD.metal_diameter if m == "metal" else WORLD.shared_diameter
        assert d.min() >= lo and d.max() <= hi
        # a Latin hypercube: one draw in each of the band's 30 strata
        assert np.array_equal(np.sort(np.floor((d - lo) / (hi - lo) * 30)), np.arange(30))
    pvc = sorted(s.diameter for s in full if s.material == "pvc")
    concrete = sorted(s.diameter for s in full if s.material == "concrete")
    assert max(abs(a - b) for a, b in zip(pvc, concrete)) < (WORLD.shared_diameter[1] - WORLD.shared_diameter[0]) / 30


def test_walls_losses_fills_and_cages_follow_the_world(full):
    for s in full:
        assert WORLD.depth[0] <= s.depth <= WORLD.depth[1]
        assert WORLD.sand[0] <= s.sand <= WORLD.sand[1] and WORLD.clay[0] <= s.clay <= min(WORLD.clay[1], 1 - s.sand)
        assert WORLD.mv[0] <= s.mv_lo <= s.mv_hi <= WORLD.mv[1]
        assert (WORLD.partial_level[0] <= s.fill_level <= WORLD.partial_level[1]) if s.fill == "partial" \
            else s.fill_level == 0.0
        if s.material == "metal":
            assert (s.wall, s.eps_wall, s.sigma_wall, s.cage_bars) == (0.0, 0.0, 0.0, 0)
        elif s.material == "pvc":
            assert WORLD.pvc_wall_fraction[0] <= s.wall / s.diameter <= WORLD.pvc_wall_fraction[1]
            assert WORLD.pvc_eps[0] <= s.eps_wall <= WORLD.pvc_eps[1] and s.sigma_wall == 0.0 and s.cage_bars == 0
        else:
            assert abs(s.wall / concrete_wall(s.diameter) - 1) <= WORLD.concrete_wall_spread + 1e-12
            assert WORLD.concrete_eps[0] <= s.eps_wall <= WORLD.concrete_eps[1]
            assert WORLD.concrete_sigma[0] <= s.sigma_wall <= WORLD.concrete_sigma[1]
            if s.cage_bars:
                assert s.cage_bars == max(4, round(math.pi * (s.diameter - s.wall) / WORLD.cage_spacing))
        spec_pipe(s, FULL)  # every drawn pipe is a valid pipe
    caged = [s.cage_bars > 0 for s in full if s.material == "concrete"]
    assert sum(caged) == 15  # cage_probability 0.5 of 30, exactly (a stratified draw)


def test_the_sampler_is_reproducible_from_the_seed(full):
    assert sample_scenes(FULL) == full
    other = sample_scenes(replace(FULL, seed=1))
    assert [s.diameter for s in other] != [s.diameter for s in full]
    assert [s.seed for s in other] != [s.seed for s in full]


# --- pipes at every frequency ----------------------------------------------------------------

@pytest.mark.parametrize("material, fill", [("pvc", "air"), ("pvc", "water"), ("concrete", "air"),
                                            ("concrete", "water")])
def test_a_labelled_fill_has_fill_cells_at_every_frequency(material, fill):
    spec = next(s for s in sample_scenes(SMALL) if s.material == material)
    spec = replace(spec, fill=fill, fill_level=0.0)
    name = "free_space" if fill == "air" else "water"
    rb = spec.diameter / 2 - spec.wall
    for f in SMALL.frequencies:
        model = build_scene_model(spec, SMALL, f)
        plan = scene_grid(spec, SMALL, f)
        cells = rasterise(model)
        cx, cy = pipe_centre(spec, SMALL, plan)
        xc = (np.arange(plan.shape[0]) + 0.5) * plan.dx
        yc = (np.arange(plan.shape[1]) + 0.5) * plan.dx
        inside = (xc[:, None] - cx) ** 2 + (yc[None, :] - cy) ** 2 <= rb ** 2
        is_fill = np.array([m.name == name for m in cells.materials])[cells.material]
        area = (is_fill & inside).sum() * plan.dx ** 2
        assert area >= 0.95 * math.pi * (rb - plan.dx) ** 2, f"{fill} in {material} at {f / 1e6:g} MHz"


def test_a_thin_pvc_wall_keeps_its_area_on_the_coarse_grid():
    """A 3 mm wall on cells of 7 mm (250 MHz): the permittivity the averaged map adds over the
    same pipe with a wall of air integrates to the wall's area within 3 % (docs/design.md
    section 4, "One geometry at every frequency")."""
    spec = _spec(SMALL, diameter=0.1, wall=0.003, eps_wall=3.0)
    f = min(SMALL.frequencies)
    dx = scene_grid(spec, SMALL, f).dx
    assert spec.wall < dx / 2

    def eps_of(s):
        model = build_scene_model(s, SMALL, f)
        m = _map(model)
        eps = np.array([model.material(n).eps_r for n in m.materials])[m.index]
        return np.where(m.index >= 0, eps, 0.0), model

    with_wall, model = eps_of(spec)
    without, _ = eps_of(replace(spec, eps_wall=1.0))
    area = (with_wall - without).sum() / (spec.eps_wall - 1.0) * dx * dx
    r = spec.diameter / 2
    assert area == pytest.approx(math.pi * (r ** 2 - (r - spec.wall) ** 2), rel=0.03)
    m = _map(model)
    assert m.materials.index("pvc_wall") not in m.index  # no cell is all wall: averaged, not staircased
    assert ((with_wall - without) > 0).sum() > 20  # the wall spread over the cells it cuts
    # and the same fractions hold at every frequency of the scene
    for f in SMALL.frequencies:
        d = scene_grid(spec, SMALL, f).dx
        i0, n = math.floor((0.5 - r) / d) - 2, math.ceil(2 * r / d) + 4
        mats, frac = cell_fractions(pipe_paints(spec_pipe(spec, SMALL), (0.5, 0.5), d), Material("ground", 9.0, 0.0),
                                    i0, i0, n, n, d, d)
        wall = frac[[k for k, m in enumerate(mats) if m.name == "pvc_wall"]].sum() * d * d
        assert wall == pytest.approx(math.pi * (r ** 2 - (r - spec.wall) ** 2), rel=0.03)


def test_a_caged_concrete_pipe_has_its_bars_as_pec_cells_at_every_frequency():
    wall = concrete_wall(0.3)
    bars = max(4, round(math.pi * (0.3 - wall) / 0.15))
    spec = _spec(SMALL, material="concrete", diameter=0.3, wall=wall, eps_wall=8.0, sigma_wall=0.03,
                 cage_bars=bars, line_length=0.35)
    assert spec.material == "concrete"  # labelled concrete, cage and all
    mid = 0.15 - wall / 2
    for f in SMALL.frequencies:
        model = build_scene_model(spec, SMALL, f)
        plan = scene_grid(spec, SMALL, f)
        cells = rasterise(model)
        is_pec = np.array([m.pec for m in cells.materials])[cells.material]
        cx, cy = pipe_centre(spec, SMALL, plan)
        ii, jj = np.nonzero(is_pec)
        x, y = (ii + 0.5) * plan.dx - cx, (jj + 0.5) * plan.dx - cy
        assert len(ii) >= bars
        assert np.all(np.abs(np.hypot(x, y) - mid) <= SMALL.scenes.bar_diameter / 2 + plan.dx)
        angles = np.arctan2(y, x)
        for k in range(bars):  # a PEC cell at every bar
            a = 2 * math.pi * k / bars
            assert np.min(np.abs(np.angle(np.exp(1j * (angles - a))))) * mid <= plan.dx + 0.006


def test_metal_is_a_solid_perfect_conductor():
    spec = _spec(SMALL, material="metal", diameter=0.1, wall=0.0, eps_wall=0.0, fill="water")
    model = build_scene_model(spec, SMALL, 250e6)
    assert "pec" in _map(model).materials and "water" not in _map(model).materials


# --- the cell rule ---------------------------------------------------------------------------

def test_the_cell_rule_is_15_cells_in_soil_and_walls_and_10_in_water():
    air = _spec(SMALL)
    for f in SMALL.frequencies:
        eps = soil_eps_max(air, SMALL)
        assert eps >= max(SMALL.scenes.pvc_eps[1], SMALL.scenes.concrete_eps[1])
        lam = 3e8 / (2.8 * f)
        assert scene_grid(air, SMALL, f).dx == rule_cell(f, eps, 15.0)
        assert lam / math.sqrt(eps) / 15.0 * 0.9 <= scene_grid(air, SMALL, f).dx <= lam / math.sqrt(eps) / 15.0
        water = scene_grid(replace(air, fill="water"), SMALL, f).dx
        assert water <= lam / math.sqrt(80.0) / 10.0 < scene_grid(air, SMALL, f).dx
        assert scene_grid(replace(air, fill="partial", fill_level=0.4), SMALL, f).dx == water
        # the cell never depends on the pipe's material
        for m, kw in (("metal", dict(wall=0.0, eps_wall=0.0)), ("concrete", dict(wall=0.03, eps_wall=9.0))):
            assert scene_grid(replace(air, material=m, **kw), SMALL, f).dx == scene_grid(air, SMALL, f).dx
    twelve = replace(SMALL, scenes=replace(SMALL.scenes, cells_per_wavelength=12.0, water_cells_per_wavelength=6.0))
    assert scene_grid(air, twelve, 250e6).dx > scene_grid(air, SMALL, 250e6).dx


# --- datasets --------------------------------------------------------------------------------

def test_a_utilities_dataset_stores_and_reads_back_its_scene_fields(tmp_path):
    from pipelines.generate.dataset import Dataset, with_dataset_config
    from pipelines.stages.generate import run_generate

    gcfg = replace(SMALL, frequencies=(200e6, 250e6, 300e6), n_traces=2, n_samples=64, scenes_per_material=1, margin=0.2,
                   media=("dry_sand",), surfaces=("smooth",), shard_size=4)
    summary = run_generate(PipelineConfig(generate=gcfg), tmp_path / "u", progress=False)
    assert summary.complete
    specs = {s.scene_id: s for s in sample_scenes(gcfg)}
    records = list(Dataset(tmp_path / "u").records())
    assert len(records) == 9
    for rec in records:
        assert set(rec.scene) == set(spec_fields("utilities"))
        assert SceneSpec(**rec.scene) == specs[rec.scene["scene_id"]]
    back = with_dataset_config(preset("smoke"), tmp_path / "u")
    assert back.generate.scenes == gcfg.scenes and back.generate.frequencies == gcfg.frequencies
    # a manifest written before the [scenes] table is read as the paper world's
    manifest = tmp_path / "u" / "scenes" / "manifest.json"
    data = json.loads(manifest.read_text())
    del data["config"]["generate"]["scenes"]
    manifest.write_text(json.dumps(data))
    assert with_dataset_config(replace(preset("smoke"), generate=gcfg), tmp_path / "u").generate.scenes.materials == "paper"


def test_the_paper_world_s_scenes_and_hashes_are_unchanged():
    """The paper world's specs are those of the commit before the utilities world (digests
    of the smoke and quick presets' scenes), its shards hold the same scene fields, and the
    ``scenes`` table stays out of its datasets' config hash."""
    from pipelines.stages.generate import config_hash, spec_arrays

    assert PAPER_FIELDS == ("scene_id", "seed", "split", "material", "fill", "diameter", "depth", "x_offset",
                            "medium", "sand", "clay", "mv_lo", "mv_hi", "surface", "line_length")
    assert spec_fields("paper") == PAPER_FIELDS and set(UTILITY_FIELDS) == {f.name for f in fields(SceneSpec)} - set(PAPER_FIELDS)
    pinned = {"smoke": "49c3eea434479cc16870ba467bdadacfa60792dcb80e17209f27d34679af8c3c",
              "quick": "c0d00f02819e33c7bb1a1a253cb9acd31b961fb9f70725b83b81664300cfe34d"}
    worlds = {"smoke": preset("smoke").generate, "quick": GenerateConfig()}  # quick's paper world: the defaults
    for name, digest in pinned.items():
        specs = sample_scenes(worlds[name])
        text = json.dumps([[getattr(s, f) for f in PAPER_FIELDS] for s in specs])
        assert hashlib.sha256(text.encode()).hexdigest() == digest, name
        assert all(getattr(s, f) == 0 for s in specs for f in UTILITY_FIELDS)
        assert set(spec_arrays(specs)) == set(PAPER_FIELDS)
    # the datasets' config hashes of the commit before the utilities world and the window rule
    # (c32136e): neither the scenes table nor the window fields enter them
    assert {n: config_hash(w) for n, w in worlds.items()} == {
        "smoke": "8c93de14946719b6c56e3f81457eb86460ee01b70e01134b4df9c22dd03bcbe4",
        "quick": "9a0be7f2d93d37deb08790ca588a555dc103f697fb3aaae6b5ce6dffa4408c6d"}
    utilities = replace(GenerateConfig(), scenes=WORLD)
    assert config_hash(utilities) != config_hash(GenerateConfig())


# --- the receiver's floor, the windows, the presets (issue #29 items 1 and 3) -----------------

def test_the_receiver_floor_has_its_level_band_and_seed():
    from pipelines.scenes.noise import BAND, with_receiver_noise

    dt, f = 0.1e-9, 500e6
    bscan = np.zeros((8, 600))
    bscan[:, 40] = 2.0  # a direct wave of peak 2 V/m
    noisy = with_receiver_noise(bscan, dt, f, -40.0, seed=11, frequency_index=1)
    noise = noisy - bscan
    rms = np.sqrt(np.mean(noise ** 2, axis=1))
    assert np.allclose(rms, 2.0 * 10 ** (-40 / 20), rtol=1e-9)  # every trace at -40 dB of the peak
    spec = np.abs(np.fft.rfft(noise, axis=1))
    freqs = np.fft.rfftfreq(600, dt)
    outside = (freqs < BAND[0] * f) | (freqs > BAND[1] * f)
    assert spec[:, outside].max() < 1e-12 * spec.max()  # limited to the antenna's band
    assert np.abs(np.corrcoef(noise)[np.triu_indices(8, 1)]).max() < 0.3  # independent per trace
    assert np.array_equal(noisy, with_receiver_noise(bscan, dt, f, -40.0, seed=11, frequency_index=1))
    assert not np.allclose(noisy, with_receiver_noise(bscan, dt, f, -40.0, seed=11, frequency_index=2))
    assert np.array_equal(with_receiver_noise(bscan, dt, f, None, seed=11, frequency_index=1), bscan)


def test_the_floor_is_the_utilities_world_s_and_refused_when_impossible():
    assert ScenesConfig(materials="utilities").floor_db == -100.0
    assert ScenesConfig(materials="paper").floor_db is None  # the paper's noise-free B-scans
    assert ScenesConfig(materials="utilities", receiver_noise=False).floor_db is None
    for bad in (0.0, 6.0, float("nan"), float("-inf")):
        with pytest.raises(ConfigError, match="scenes.noise_floor_db"):
            ScenesConfig(materials="utilities", noise_floor_db=bad)


def test_a_generated_utilities_b_scan_carries_its_floor(tmp_path):
    from pipelines.stages.generate import simulate_scene

    gcfg = replace(SMALL, frequencies=(200e6, 250e6, 300e6), n_traces=2, n_samples=64, scenes_per_material=1,
                   margin=0.2, media=("dry_sand",), surfaces=("smooth",))
    spec = sample_scenes(gcfg)[0]
    noisy = simulate_scene(spec, replace(gcfg, scenes=replace(gcfg.scenes, noise_floor_db=-60.0)))["traces"]
    clean = simulate_scene(spec, replace(gcfg, scenes=replace(gcfg.scenes, receiver_noise=False)))["traces"]
    for n, c in zip(noisy, clean):
        rms = np.sqrt(np.mean((n - c) ** 2, axis=1))
        assert np.allclose(rms, np.abs(c).max() * 1e-3, rtol=1e-6)  # -60 dB of the B-scan's direct-wave peak


def test_the_window_to_the_far_side_does_not_tell_the_material():
    from pipelines.scenes.window import simulated_window, utilities_inside_time

    cfg = replace(FULL, window_rule="pipe", time_window=200e-9)
    for fill in ("air", "water", "partial"):
        windows = {m: simulated_window(_spec(cfg, material=m, fill=fill, diameter=0.4, wall=w, eps_wall=e), cfg,
                                       500e6, 0.02, 0.004)
                   for m, w, e in (("metal", 0.0, 0.0), ("pvc", 0.02, 3.0), ("concrete", 0.05, 8.0))}
        assert len(set(windows.values())) == 1, fill
    # the bound: two of the thickest concrete walls at eps_r 10 and the bore as water
    wall = concrete_wall(0.4) * 1.1
    expect = (2 * wall * math.sqrt(10.0) + (0.4 - 2 * wall) * math.sqrt(80.0)) / 299_792_458.0
    spec = _spec(cfg, material="pvc", fill="partial", diameter=0.4)
    assert utilities_inside_time(spec, cfg) == pytest.approx(expect, rel=1e-12)
    air = utilities_inside_time(_spec(cfg, material="pvc", fill="air", diameter=0.4), cfg)
    assert air == pytest.approx((2 * wall * math.sqrt(10.0) + (0.4 - 2 * wall)) / 299_792_458.0, rel=1e-12)


def test_the_quick_and_standard_presets_plan_the_world_they_state():
    from pipelines.scenes.world import stored_ranges

    q, s = preset("quick").generate, preset("standard").generate
    assert q.frequencies == (250e6, 375e6, 500e6) and s.frequencies == (250e6, 500e6, 1000e6)
    assert q.window_rule == s.window_rule == "pipe" and q.scenes.floor_db == s.scenes.floor_db == -100.0
    for name in ("quick", "standard"):  # the world's classifier sees amplitude and the stored rows
        assert preset(name).classifier.channels == ("shape", "amplitude") and preset(name).classifier.crop_rows == "stored"
    assert preset("smoke").classifier.channels == ("shape",) and preset("paper").classifier.crop_rows == "resize"
    # the platform records traces closely enough that a 3 m line holds a full window of W traces
    for name in ("quick", "standard"):
        sv = preset(name).survey
        assert sv.trace_spacing > 0 and 3.0 / sv.trace_spacing >= sv.max_line_traces
    for cfg in (q, s):
        specs = sample_scenes(cfg)
        assert len(specs) == 3 * cfg.scenes_per_material
        assert {sp.fill for sp in specs} == set(UTILITY_FILLS)
        assert all(abs(sp.line_length - cfg.line_length) < 1e-12 for sp in specs)  # fixed spacing
        for sp in specs[::25]:
            plan = scene_grid(sp, cfg, cfg.frequencies[0])
            assert plan.window <= cfg.time_window
    assert stored_ranges({"depth": [0.1, 0.5], "diameter": [0.03, 0.3]}) == ((0.1, 0.5), (0.03, 0.3))
    from pipelines.config import config_dict
    assert stored_ranges(config_dict(q)) == ((0.3, 0.6), (0.1, 0.45))


def test_world_cost_prints_every_frequency_and_the_plans_total():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(root / "benchmarks" / "world_cost.py"), "smoke", "--set",
                          "generate.scenes_per_material=2"], capture_output=True, text=True, check=True, cwd=root).stdout
    cfg = resolve_config("smoke", sets=["generate.scenes_per_material=2"]).generate
    specs = sample_scenes(cfg)
    total = sum(scene_grid(s, cfg, f).cost for s in specs for f in cfg.frequencies)
    assert f"total {total:.3g} cell updates" in out and "6 scenes" in out
    assert all(f"| {f / 1e6:g} |" in out for f in cfg.frequencies)
