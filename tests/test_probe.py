"""The pipe-physics probe: sub-cell walls, probe scenes against geometry, echo measures,
the separability machinery on cases with a known answer, and the benchmark on a tiny case."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipelines.physics.constants import C0
from pipelines.physics.model import Material, ModelError, PEC
from pipelines.physics.subcell import Paint, averaged_map, cell_fractions, disc
from pipelines.probe import separability
from pipelines.probe.echo import (aligned_change, delay_by_correlation, echo_difference,
                                  onset_time, relative_change, wall_echo_delay)
from pipelines.probe.run import run_apex
from pipelines.probe.scene import (GridRule, Pipe, Soil, cell_size, layout, pipe_paints,
                                   soil_at, two_way_times, wall_delay, time_window)

ROOT = Path(__file__).resolve().parents[1]
WALL = Material("wall", 8.0, 0.02)
SOIL = Material("soil", 4.0, 0.001)


def test_disc_fractions_hold_its_area():
    dx = 0.01
    mats, frac = cell_fractions([Paint(disc(0.2, 0.2, 0.073), WALL)], SOIL, 0, 0, 40, 40, dx, dx, n_sub=16)
    area = frac[mats.index(WALL)].sum() * dx * dx
    assert area == pytest.approx(math.pi * 0.073 ** 2, rel=5e-3)
    assert np.allclose(frac.sum(axis=0), 1.0)


def test_wall_thinner_than_a_cell_is_averaged_not_lost():
    dx, r, w = 0.01, 0.1, 0.003  # a 3 mm wall on 10 mm cells
    paints = [Paint(disc(0.2, 0.2, r), WALL), Paint(disc(0.2, 0.2, r - w), SOIL)]
    mats, frac = cell_fractions(paints, SOIL, 0, 0, 40, 40, dx, dx, n_sub=32)
    wall_area = frac[mats.index(WALL)].sum() * dx * dx
    assert wall_area == pytest.approx(math.pi * (r ** 2 - (r - w) ** 2), rel=0.03)
    mmap, new = averaged_map(paints, SOIL, (0, 0, 40, 40), dx, dx, n_sub=32)
    eps = np.array([new[n].eps_r if n in new else SOIL.eps_r for n in mmap.materials])[mmap.index]
    cut = eps > SOIL.eps_r + 1e-9
    # every cut cell lies between soil and wall, and the excess permittivity integrates to the wall's
    assert cut.sum() > 40 and eps.max() < WALL.eps_r
    excess = ((eps - SOIL.eps_r) / (WALL.eps_r - SOIL.eps_r)).sum() * dx * dx
    assert excess == pytest.approx(wall_area, rel=0.01)


def test_pec_cells_follow_the_half_cover_rule():
    dx = 0.01
    mmap, _ = averaged_map([Paint(disc(0.1, 0.1, 0.05), PEC)], SOIL, (0, 0, 20, 20), dx, dx)
    is_pec = np.array([n == "pec" for n in mmap.materials])[mmap.index]
    xc = (np.arange(20) + 0.5) * dx
    centre_inside = (xc[:, None] - 0.1) ** 2 + (xc[None, :] - 0.1) ** 2 <= 0.05 ** 2
    assert abs(int(is_pec.sum()) - int(centre_inside.sum())) <= 4  # same disc, up to tangent cells


@pytest.mark.parametrize("fill", ["air", "water"])
def test_a_labelled_fill_has_fill_cells_at_every_frequency(fill):
    pipe = Pipe("pvc", 0.1, 0.004, 3.0, 0.0, fill)
    soil = Soil(20.0, 0.01)  # wet soil: the coarsest cells relative to a thin wall
    for f in (250e6, 500e6, 1000e6):
        dx = cell_size(f, soil, [pipe], GridRule(10.0))
        lay = layout(0.3, pipe.outer_diameter, dx, 10e-9)
        n = math.ceil(pipe.outer_diameter / dx) + 4
        i0, j0 = int(lay.centre[0] / dx) - n // 2, int(lay.centre[1] / dx) - n // 2
        mats, frac = cell_fractions(pipe_paints(pipe, lay.centre), Material("soil", 20.0, 0.01),
                                    i0, j0, n, n, dx, dx)
        inner = [k for k, m in enumerate(mats) if m.name == ("free_space" if fill == "air" else "water")]
        assert frac[inner].sum() * dx * dx == pytest.approx(math.pi * (0.05 - 0.004) ** 2, rel=0.03)
        assert (frac[inner].sum(axis=0) > 0.5).any(), f"no {fill} cell at {f / 1e6:g} MHz"


@pytest.mark.parametrize("kwargs, field", [
    (dict(material="pvc", outer_diameter=0.2, wall=0.11, eps_wall=3.0), "wall"),
    (dict(material="pvc", outer_diameter=0.2, wall=0.01, eps_wall=0.5), "eps_wall"),
    (dict(material="concrete", outer_diameter=-0.2, wall=0.01, eps_wall=8.0), "outer_diameter"),
    (dict(material="clay", outer_diameter=0.2), "material"),
    (dict(material="pvc", outer_diameter=0.2, wall=0.01, eps_wall=3.0, fill="partial", fill_level=1.5), "fill_level"),
])
def test_bad_pipes_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(ModelError, match=field):
        Pipe(**kwargs)


def test_bad_soil_and_rule_are_refused():
    with pytest.raises(ModelError, match="eps_r"):
        Soil(0.5, 0.0)
    with pytest.raises(ModelError, match="refine"):
        GridRule(refine=0)


def test_peplinski_soil_at_a_frequency_is_its_debye_value():
    from pipelines.physics.peplinski import TAU_WATER, peplinski_at

    eps_inf, delta, sigma = peplinski_at(0.5, 0.5, 2.0, 2.66, 0.21265)
    s = soil_at(0.5, 0.5, 0.21265, 1e9)
    wt = 2 * math.pi * 1e9 * TAU_WATER
    assert s.eps_r == pytest.approx(eps_inf + delta / (1 + wt * wt))
    assert s.sigma > sigma  # the relaxation adds loss at 1 GHz
    assert soil_at(0.5, 0.5, 0.21265, 2e9).sigma > s.sigma


def test_echo_difference_is_shape_only():
    t = np.linspace(-1, 1, 400)
    a = np.exp(-40 * t ** 2) * np.cos(20 * t)
    assert echo_difference(a, 3.0 * np.roll(a, 37)) == pytest.approx(0.0, abs=1e-9)
    assert 0.3 < echo_difference(a, -a) < 2.0  # a reversal counts, though a shift re-aligns lobes
    assert 0.05 < echo_difference(a, np.exp(-40 * t ** 2) * np.sin(20 * t)) < 1.5


def test_delay_and_alignment_measure_known_shifts():
    dt = 1e-11
    t = np.arange(2000) * dt
    pulse = lambda t0: np.exp(-((t - t0) / 1e-10) ** 2)  # noqa: E731
    # the template's peak lies 1 ns into it, the signal's at 6.37 ns: a lag of 5.37 ns
    assert delay_by_correlation(pulse(6.37e-9), pulse(5e-9)[400:600], dt) == pytest.approx(5.37e-9, abs=2e-12)
    change, lag = aligned_change(pulse(5.03e-9), pulse(5e-9), dt)
    assert lag == pytest.approx(3e-11, abs=2e-12)
    assert change < 0.01 < relative_change(pulse(5.03e-9), pulse(5e-9))


def test_steel_echo_moves_with_depth_at_the_soil_velocity():
    soil = Soil(4.0, 0.001)
    steel = Pipe("metal", 0.2)
    runs = [run_apex([steel], soil, d, 1e9) for d in (0.2, 0.3)]
    onsets = [onset_time(r.echoes[0], r.dt) for r in runs]
    expected = 2 * 0.1 * math.sqrt(4.0) / C0
    assert onsets[1] - onsets[0] == pytest.approx(expected, rel=0.03)


def test_wall_echo_delay_matches_the_analytic_two_way_time():
    soil = Soil(4.0, 0.001)
    wall = 0.06
    hollow = Pipe("concrete", 0.2, wall, 8.0, 0.01, "air")
    solid = Pipe("concrete", 0.2, 0.1 * (1 - 1e-9), 8.0, 0.01, "air")
    run = run_apex([hollow, solid], soil, 0.2, 1e9)
    measured = wall_echo_delay(run.echoes[0], run.echoes[1], run.dt)
    assert measured == pytest.approx(wall_delay(wall, 8.0), rel=0.05)
    assert wall_delay(wall, 8.0) == pytest.approx(2 * wall * math.sqrt(8.0) / C0)


def test_window_reaches_a_water_bore_far_side():
    soil = Soil(9.0, 0.0)
    pipe = Pipe("pvc", 0.4, 0.016, 3.0, 0.0, "water")
    times = two_way_times(pipe, soil, 0.5)
    assert times["far_side"] - times["bore_top"] == pytest.approx(2 * 0.368 * math.sqrt(80) / C0)
    assert time_window([pipe], soil, 0.5, 5e8) > times["far_side"]
    assert time_window([pipe], soil, 0.5, 5e8, far_side=False) < times["far_side"]


def test_separability_finds_a_planted_difference_and_not_an_absent_one():
    rng = np.random.default_rng(0)
    n, dt, f = 120, 1.0 / (8 * 5e8), 5e8
    t = np.arange(256) * dt
    base = lambda s: s * np.exp(-((t - 20e-9) * f * 2) ** 2) * np.cos(2 * np.pi * f * (t - 20e-9))  # noqa: E731
    y = np.arange(n) % 2
    groups = np.arange(n) // 2
    polar = np.stack([base(1 if c else -1) * 1e-2 for c in y])
    same = np.stack([base(1) * 1e-2 * rng.uniform(0.5, 2) for _ in y])
    for echoes, lo, hi in ((polar, 0.95, 1.0), (same, 0.0, 0.7)):
        noisy = echoes + 1e-5 * rng.standard_normal(echoes.shape)
        X = np.stack([separability.physical_features(e, dt, f, 9.0) for e in noisy])
        acc = (separability.logistic_oof(X, y, groups, seed=0) == y).mean()
        assert lo <= acc <= hi


def test_wilson_interval():
    lo, hi = separability.wilson(85, 100)
    assert (round(lo, 3), round(hi, 3)) == (0.767, 0.907)


def test_pipe_physics_benchmark_on_a_tiny_case(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, str(ROOT / "benchmarks" / "pipe_physics.py"), *a,  # noqa: E731
                                     "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    sim = run("simulate", "--triplets", "15", "--frequencies", "150", "--depth-max", "0.5")
    assert sim.returncode == 0, sim.stderr
    data = np.load(tmp_path / "triplets-150.npz")
    assert data["echoes"].shape[:2] == (15, 3) and np.all(data["depth"] <= 0.5)
    sep = run("separability", "--frequencies", "150", "--no-cnn")
    assert sep.returncode == 0, sep.stderr
    rows = json.loads((tmp_path / "separability.json").read_text())
    tasks = {r["task"] for r in rows}
    assert "pvc vs concrete" in tasks and all(0 <= r["accuracy"] <= 1 for r in rows if r["n"])


def test_a_rebar_cage_keeps_its_bars_at_every_frequency():
    pipe = Pipe("concrete", 0.4, 0.05, 8.0, 0.03, "air", cage_bars=8, bar_diameter=0.012)
    soil = Soil(9.0, 0.01)
    for f in (250e6, 1000e6):
        dx = cell_size(f, soil, [pipe], GridRule(10.0))
        lay = layout(0.5, pipe.outer_diameter, dx, 10e-9)
        n = math.ceil(0.44 / dx)
        i0, j0 = int((lay.centre[0] - 0.22) / dx), int((lay.centre[1] - 0.22) / dx)
        mmap, _ = averaged_map(pipe_paints(pipe, lay.centre, dx), Material("soil", 9.0, 0.01),
                               (i0, j0, n, n), dx, dx)
        pec = np.array([m == "pec" for m in mmap.materials])[mmap.index]
        from scipy.ndimage import label
        assert label(pec)[1] == 8, f"{f / 1e6:g} MHz"  # eight separate bars, none lost
    with pytest.raises(ModelError, match="cage_bars"):
        Pipe("pvc", 0.4, 0.02, 3.0, cage_bars=4)


def test_cost_projection_scales_as_the_cost_model_says():
    from dataclasses import replace

    from pipelines.probe.cost import WorldPlan, nyquist_samples, scene_costs

    plan = WorldPlan("t", 10, (250e6, 500e6), n_traces=4, line_length=0.5, depth=(0.3, 0.4),
                     diameter=(0.1, 0.2))
    base = scene_costs(plan, draws=6)
    assert np.allclose(scene_costs(replace(plan, n_traces=8), draws=6), 2 * base)
    common = scene_costs(replace(plan, common_grid=True), draws=6)
    assert np.allclose(common[:, 1], base[:, 1]) and np.all(common[:, 0] > 4 * base[:, 0])
    assert np.all(base[:, 1] > 4 * base[:, 0])  # ~f^3: twice the frequency, about 8x
    assert nyquist_samples(10e-9, 1e9) == 56
