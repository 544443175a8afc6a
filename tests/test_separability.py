"""The separability section (issue #29 item 4; docs/design.md section 9): the probe's ceiling as
shipped data and its lookup, the cells of synthetic scene facts, accuracies and Wilson
intervals on a hand-made prediction set, and the section's table. The section rendered from a
smoke run is checked in tests/test_train_classifier.py and tests/test_evaluate.py (their
fixtures' runs)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from pipelines.evaluate.report import render_markdown
from pipelines.evaluate.separability import (cell_rows, contrast_bands, crop_facts, separability_blocks,
                                             separability_section, wilson)
from pipelines.probe import ceiling
from pipelines.probe.scene import soil_at

DOCS = Path(__file__).resolve().parents[1] / "docs" / "experiments.md"


# --- the ceiling ---------------------------------------------------------------------------------

def test_a_measured_cell_returns_the_docs_figure():
    c = ceiling.lookup("pvc vs concrete", 500e6, "all", "4+").ceiling  # the band table, -100 dB
    assert (c.accuracy, c.ci95, c.n, c.balanced, c.model, c.echoes) == (0.93, (0.89, 0.95), 269, 0.93, "1-D CNN",
                                                                        "visible echoes")
    assert ceiling.lookup("pvc vs concrete", 1000e6).ceiling.accuracy == 0.76  # overall, CNN beats logistic 0.60
    assert ceiling.lookup("pvc vs concrete", 500e6, "water", "2+").ceiling.accuracy == 0.89
    assert ceiling.lookup("pvc vs concrete", 500e6, noise_db=-80.0).ceiling.accuracy == 0.65  # logistic only
    assert ceiling.lookup("three-class", 250e6, noise_db=-60.0).ceiling.accuracy == 0.45
    water = ceiling.lookup("metal vs non-metal", 250e6, "water").ceiling  # the better model: logistic 0.96
    assert (water.accuracy, water.model) == (0.96, "logistic (features)")
    air = ceiling.lookup("metal vs non-metal", 1000e6, "partial")
    assert air.ceiling.accuracy == 0.93 and air.ceiling.fill == "air, partial" and "together" in air.note
    assert ceiling.lookup("pvc vs concrete", 501e6).measured  # within 1 % of 500 MHz


def test_an_unmeasured_cell_says_so():
    for args in (("pvc vs concrete", 200e6), ("three-class", 500e6, "water"), ("pvc vs concrete", 500e6, "solid"),
                 ("metal vs non-metal", 500e6, "all"), ("pvc vs concrete", 500e6, "all", "2+"),
                 ("three-class", 500e6, "all", "all", -40.0)):
        found = ceiling.lookup(*args)
        assert not found.measured and found.nearest is None and found.note.startswith("no ceiling measured"), args
    near = ceiling.lookup("pvc vs concrete", 400e6, nearest=True)  # the paper preset's 400 MHz: nearest 500
    assert near.ceiling is None and near.nearest.frequency_mhz == 500.0 and near.nearest.accuracy == 0.81
    assert "nearest measured: 500 MHz" in near.note and "no ceiling measured at 400 MHz" in near.note
    assert ceiling.lookup("pvc vs concrete", 1600e6, nearest=True).nearest.frequency_mhz == 1000.0
    with pytest.raises(ValueError):
        ceiling.lookup("steel vs brick", 500e6)


def test_every_shipped_figure_is_in_the_docs_probe_section():
    text = DOCS.read_text()
    probe = text[text.index("## 2026-12-22: the pipe-physics probe"):]
    probe = probe[:probe.index("\n## ", 10)]
    for c in ceiling.entries():
        assert f"{c.accuracy:.2f}" in probe, c
        if c.ci95:
            assert f"[{c.ci95[0]:.2f}-{c.ci95[1]:.2f}]" in probe, c
        if c.n is not None:
            assert re.search(rf"\({c.n}[;)]", probe), c
    assert all(c.frequency_mhz in ceiling.FREQUENCIES_MHZ and c.noise_db in (-60.0, -80.0, -100.0)
               for c in ceiling.entries())


# --- cells of scene facts ----------------------------------------------------------------------

def test_contrast_bands_of_synthetic_facts():
    soil = np.array([4.5, 5.0, 6.94, 7.0, 15.0, 10.0, 3.0])
    wall = np.array([4.0, 4.0, 4.94, 4.94, 3.0, np.nan, 6.0])
    assert contrast_bands(soil, wall).tolist() == ["0-1", "1-2", "2-4", "2-4", "4+", "", "2-4"]
    assert ceiling.band_of(0.0) == "0-1" and ceiling.band_of(4.0) == "4+" and ceiling.band_of(math.nan) is None


def test_crop_facts_join_the_scenes_walls_and_soils():
    row = dict(sand="0.5", clay="0.2", mv_lo="0.1", mv_hi="0.2")
    scenes = {0: dict(row, material="pvc", fill="air", eps_wall="3.1"),
              1: dict(row, material="concrete", fill="partial", eps_wall="8.0"),
              2: dict(row, material="metal", fill="water", eps_wall="0.0")}
    ids, f = np.array([0, 1, 2, 0]), np.array([250e6, 500e6, 500e6, 1000e6])
    util = crop_facts(ids, f, scenes, "utilities")
    paper = crop_facts(ids, f, scenes, "paper")
    np.testing.assert_array_equal(util["eps_wall"], [3.1, 8.0, np.nan, 3.1])
    np.testing.assert_array_equal(paper["eps_wall"], [4.0, 4.94, np.nan, 4.0])  # pipes.PIPE_MATERIALS
    assert util["fill"].tolist() == ["air", "partial", "water", "air"]
    expected = [soil_at(0.5, 0.2, 0.15, fk).eps_r for fk in f]  # the probe's soil, at the mv midpoint
    np.testing.assert_allclose(util["eps_soil"], expected)
    assert expected[0] > expected[3]  # Debye: the soil's eps_r falls with frequency


# --- accuracies on a hand-made prediction set ---------------------------------------------------

def _hand_made():
    """8 crops at 500 MHz: metal, metal, pvc x3, concrete x3 (classes metal, pvc, concrete)."""
    probs = np.array([
        [0.8, 0.1, 0.1],  # metal, right
        [0.2, 0.7, 0.1],  # metal, called pvc: wrong (also metal vs non-metal)
        [0.1, 0.6, 0.3],  # pvc, right
        [0.5, 0.3, 0.2],  # pvc, called metal: three-class wrong; pvc > concrete: PVC vs concrete right
        [0.1, 0.3, 0.6],  # pvc, called concrete: wrong
        [0.1, 0.2, 0.7],  # concrete, right
        [0.1, 0.2, 0.7],  # concrete, right
        [0.1, 0.6, 0.3],  # concrete, called pvc: wrong
    ])
    labels = np.array([0, 0, 1, 1, 1, 2, 2, 2])
    facts = {"frequency": np.full(8, 500e6),
             "fill": np.array(["air", "water", "air", "air", "water", "air", "water", "water"]),
             "eps_soil": np.array([9.0, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0, 8.0]),
             "eps_wall": np.array([np.nan, np.nan, 3.0, 3.0, 3.0, 8.0, 8.0, 6.5])}
    return probs, labels, facts


def test_wilson_interval_known_values():
    lo, hi = wilson(3, 4)
    assert lo == pytest.approx(0.3006, abs=1e-4) and hi == pytest.approx(0.9544, abs=1e-4)
    assert wilson(0, 0) is None and wilson(5, 5)[1] == 1.0


def test_cell_accuracies_and_intervals_on_a_hand_made_set():
    probs, labels, facts = _hand_made()
    rows = {(r["task"], r["fill"], r["band"]): r for r in cell_rows(probs, labels, facts)}
    three = rows[("three-class", "all", "all")]
    assert (three["n"], three["correct"]) == (8, 4) and three["ci95"] == pytest.approx(list(wilson(4, 8)))
    assert rows[("three-class", "air", "all")]["correct"] == 3 and rows[("three-class", "air", "all")]["n"] == 4
    mnm = rows[("metal vs non-metal", "all", "all")]
    assert (mnm["n"], mnm["correct"]) == (8, 6)  # crop 1 (metal called pvc), crop 3 (pvc called metal)
    assert mnm["balanced"] == pytest.approx((1 / 2 + 5 / 6) / 2)
    pc = rows[("pvc vs concrete", "all", "all")]
    assert (pc["n"], pc["correct"], pc["accuracy"]) == (6, 4, 4 / 6)
    # contrast bands (PVC vs concrete only): |9 - 3| = 6 -> 4+ (three PVC, 2 right); |9 - 8| = 1 -> 1-2
    # (two concrete, both right); |8 - 6.5| = 1.5 -> 1-2 (one concrete, wrong)
    assert (rows[("pvc vs concrete", "all", "4+")]["n"], rows[("pvc vs concrete", "all", "4+")]["correct"]) == (3, 2)
    assert (rows[("pvc vs concrete", "all", "1-2")]["n"], rows[("pvc vs concrete", "all", "1-2")]["correct"]) == (3, 2)
    assert ("pvc vs concrete", "all", "0-1") not in rows and ("pvc vs concrete", "all", "2-4") not in rows
    two = rows[("pvc vs concrete", "water", "2+")]  # the water-filled PVC crop 4, wrong
    assert (two["n"], two["correct"]) == (1, 0)
    assert ("metal vs non-metal", "all", "4+") not in rows  # no bands for the metal tasks


def test_the_section_compares_measured_cells_only():
    probs, labels, facts = _hand_made()
    section = separability_section({"detected": probs, "truth": probs[:, [0, 2, 1]]}, labels, facts,
                                   world="utilities", split="test")
    rows = {(r["task"], r["fill"], r["band"]): r for r in section["rows"]}
    r = rows[("pvc vs concrete", "all", "all")]
    assert r["ceiling"]["measured"] and r["ceiling"]["accuracy"] == 0.81
    assert r["difference"]["detected"] == pytest.approx(4 / 6 - 0.81)
    assert r["difference"]["truth"] == pytest.approx(r["cnn"]["truth"]["accuracy"] - 0.81)
    assert not rows[("metal vs non-metal", "all", "all")]["ceiling"]["measured"]
    assert rows[("metal vs non-metal", "all", "all")]["difference"] == {}
    assert rows[("metal vs non-metal", "water", "all")]["ceiling"]["accuracy"] == 0.94
    assert section["noise_db"] == -100.0 and "no receiver noise" in section["noise_note"]
    md = render_markdown(separability_blocks(section))
    assert "| pvc vs concrete | 500 | all | all | 6 | 0.67 [" in md and "0.81 [0.77-0.84] (1-D CNN) | -0.14 |" in md
    assert "no ceiling" in md and "benchmarks/pipe_physics.py separability" in md
    elsewhere = separability_section({"detected": probs}, labels, dict(facts, frequency=np.full(8, 400e6)))
    r = {(r["task"], r["fill"], r["band"]): r for r in elsewhere["rows"]}[("pvc vs concrete", "all", "all")]
    assert not r["ceiling"]["measured"] and r["ceiling"]["nearest"]["frequency_mhz"] == 500.0 and not r["difference"]
    assert "no ceiling (nearest measured, 500 MHz: 0.81)" in render_markdown(separability_blocks(elsewhere))


def test_a_paper_world_cell_has_no_ceiling_only_the_utilities_figure_for_reference():
    probs, labels, facts = _hand_made()
    section = separability_section({"detected": probs}, labels, facts, world="paper", split="test")
    r = {(r["task"], r["fill"], r["band"]): r for r in section["rows"]}[("pvc vs concrete", "all", "all")]
    assert not r["ceiling"]["measured"] and r["difference"] == {}
    assert r["ceiling"]["nearest"]["accuracy"] == 0.81  # the utilities probe's 500 MHz figure, for reference
    assert "no ceiling (paper world; the utilities probe's 500 MHz: 0.81)" in render_markdown(separability_blocks(section))
