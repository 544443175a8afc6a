"""The probe's three studies: canonical echoes, grid convergence, random matched scenes.

* :func:`canonical_rows`: each pipe of :func:`canonical_pipes` in each soil of
  :data:`CANONICAL_SOILS` at each frequency: echo differences, amplitude ratios, the wall's
  measured and analytic delay, cost.
* :func:`convergence_rows`: scenes at candidate grid rules against a finer reference: the
  echo's relative change (raw, and with the dispersion delay taken out), early and whole window.
* :func:`draw_triplets` / :func:`simulate_triplets`: random scenes, each a matched triplet (a
  steel, a PVC and a concrete pipe of one outer diameter, depth, soil and fill, drawn from one
  shared band), for the separability ceiling (:mod:`pipelines.probe.separability`).

Distributions and their sources: docs/experiments.md ("the pipe-physics probe"). Lengths in
metres, times in seconds, frequencies in Hz.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from pipelines.probe.echo import (aligned_change, echo_difference, echo_peak_ratio, on_axis,
                                  relative_change, wall_echo_delay)
from pipelines.probe.run import run_apex
from pipelines.scenes.utility_pipes import cage_bars as utility_cage_bars
from pipelines.vocabulary import UTILITY_FILLS
from pipelines.probe.scene import (CONCRETE_EPS, CONCRETE_SIGMA, PVC_EPS, PVC_WALL_FRACTION,
                                   GridRule, Pipe, Soil, concrete_wall, layout, soil_at, time_window,
                                   two_way_times, wall_delay)

#: Canonical soils: Peplinski (sand, clay, water fraction); eps_r ~4.5, ~8.9 and ~15.5.
CANONICAL_SOILS: dict[str, tuple[float, float, float]] = {
    "dry": (0.5, 0.2, 0.02), "moist": (0.5, 0.2, 0.10), "wet": (0.5, 0.2, 0.20)}
CANONICAL_DIAMETER = 0.40
CANONICAL_DEPTH = 0.5
CANONICAL_PVC = (3.0, 0.045)  # eps_r, wall / outer diameter
CANONICAL_CONCRETE = (8.0, 0.03)  # eps_r, S/m
#: Shared outer-diameter band of the random scenes (m) and the crown depth band (m).
DIAMETER_BAND = (0.30, 0.45)
DEPTH_BAND = (0.3, 1.5)
SAND_BAND = (0.2, 0.9)
CLAY_BAND = (0.02, 0.5)
MV_BAND = (0.02, 0.25)
PARTIAL_LEVEL = (0.2, 0.8)


def canonical_pipes(diameter: float = CANONICAL_DIAMETER) -> dict[str, Pipe]:
    """Steel, PVC and concrete with air, water and half fills, an air-filled concrete pipe with
    a rebar cage (12 mm bars at mid-wall, :data:`CAGE_SPACING` apart), and solid PVC and
    concrete discs of the same outer diameter (the references of the wall-delay measure)."""
    eps_p, frac = CANONICAL_PVC
    eps_c, sig_c = CANONICAL_CONCRETE
    wp, wc = frac * diameter, concrete_wall(diameter)
    out = {"steel": Pipe("metal", diameter)}
    for fill, level in (("air", 0.0), ("water", 0.0), ("partial", 0.5)):
        out[f"pvc_{fill}"] = Pipe("pvc", diameter, wp, eps_p, 0.0, fill, level)
        out[f"concrete_{fill}"] = Pipe("concrete", diameter, wc, eps_c, sig_c, fill, level)
    out["concrete_cage_air"] = Pipe("concrete", diameter, wc, eps_c, sig_c, "air",
                                    cage_bars=cage_bars(diameter - wc))
    solid = diameter / 2 * (1 - 1e-9)
    out["pvc_solid"] = Pipe("pvc", diameter, solid, eps_p, 0.0)
    out["concrete_solid"] = Pipe("concrete", diameter, solid, eps_c, sig_c)
    return out


#: The echo pairs the canonical table compares (1 - peak normalised cross-correlation).
CANONICAL_PAIRS = (("pvc_air", "concrete_air"), ("pvc_water", "concrete_water"),
                   ("pvc_partial", "concrete_partial"), ("pvc_water", "steel"),
                   ("concrete_water", "steel"), ("pvc_air", "steel"),
                   ("concrete_cage_air", "concrete_air"), ("concrete_cage_air", "steel"))
#: Circumferential spacing of a cage's longitudinal bars (m).
CAGE_SPACING = 0.15


def cage_bars(mid_diameter: float) -> int:
    """Longitudinal bars round a wall of mean diameter ``mid_diameter`` (m) at ``CAGE_SPACING``."""
    return utility_cage_bars(mid_diameter, CAGE_SPACING)


def canonical_rows(frequencies: list[float], rule: GridRule = GridRule(),
                   depths: tuple[float, ...] = (CANONICAL_DEPTH,), diameter: float = CANONICAL_DIAMETER,
                   soils: dict[str, Soil | tuple[float, float, float]] | None = None,
                   progress=print) -> list[dict]:
    """One row per soil x depth x frequency: differences of :data:`CANONICAL_PAIRS`, each
    pipe's peak ratio to the direct wave, the walls' delays (measured, analytic; ns), the cost
    of the run and of a 32-trace B-scan over a 2 m line on the same grid (cell updates).
    ``soils``: by name, Peplinski (sand, clay, mv) or a fixed :class:`Soil` (default
    :data:`CANONICAL_SOILS`)."""
    pipes = canonical_pipes(diameter)
    names = list(pipes)
    rows = []
    cases = itertools.product((CANONICAL_SOILS if soils is None else soils).items(), depths, frequencies)
    for (soil_name, spec), depth, f in cases:
        soil = spec if isinstance(spec, Soil) else soil_at(*spec, f)
        run = run_apex([pipes[n] for n in names], soil, depth, f, rule)
        bscan = layout(depth, diameter, run.lay.dx, run.lay.time_window, line_length=2.0)
        e = dict(zip(names, run.echoes))
        row = {"soil": soil_name, "eps_soil": round(soil.eps_r, 2), "sigma_soil": round(soil.sigma, 4),
               "depth_m": depth, "frequency_mhz": f / 1e6, "dx_mm": run.lay.dx * 1e3,
               "cells": run.lay.cells, "iterations": run.lay.iterations,
               "seconds": round(run.seconds, 2), "cell_updates": run.cost,
               "bscan_cell_updates": float(f"{bscan.cost * 32:.3g}")}
        for a, b in CANONICAL_PAIRS:
            row[f"diff {a}~{b}"] = round(echo_difference(e[a], e[b]), 3)
        for n in names:
            if not n.endswith("solid"):
                row[f"amp {n}"] = round(echo_peak_ratio(e[n], run.background), 4)
        for mat in ("pvc", "concrete"):
            p = pipes[f"{mat}_air"]
            row[f"wall {mat} measured ns"] = round(
                wall_echo_delay(e[f"{mat}_air"], e[f"{mat}_solid"], run.dt) * 1e9, 3)
            row[f"wall {mat} analytic ns"] = round(wall_delay(p.wall, p.eps_wall) * 1e9, 3)
        rows.append(row)
        if progress is not None:
            progress(f"  canonical: {soil_name} soil, {depth:g} m, {f / 1e6:g} MHz ({run.seconds:.1f} s)")
    return rows


#: Grid rules compared by the convergence study, by name.
CONVERGENCE_RULES: dict[str, GridRule] = {
    "soil10": GridRule(10.0), "soil15": GridRule(15.0), "soil20": GridRule(20.0),
    "soil10_water5": GridRule(10.0, 5.0), "soil10_water8": GridRule(10.0, 8.0),
    "soil12_water6": GridRule(12.0, 6.0),
    "soil15_water10": GridRule(15.0, 10.0), "soil10_staircase": GridRule(10.0, representation="staircase"),
}


def convergence_rows(scenes: dict[str, Pipe], frequencies: list[float], soil_name: str = "moist",
                     rules: dict[str, GridRule] | None = None, reference: GridRule = GridRule(15.0, 10.0, 2),
                     depth: float = CANONICAL_DEPTH, progress=print) -> list[dict]:
    """For each scene and frequency: each rule's echo against the ``reference`` rule's, as the
    relative change raw and aligned (dispersion delay removed; the delay in ps), over the
    whole window and over the early window (to the bore's top + 3 periods after the Ricker's
    delay; the early change uses the whole window's delay); and each rule's
    own change against itself refined twice (the issue's test). Also the cost of each.
    ``progress``: called with a line after each scene and frequency (None: silent)."""
    rules = CONVERGENCE_RULES if rules is None else rules
    sand, clay, mv = CANONICAL_SOILS[soil_name]
    rows = []
    for name, pipe in scenes.items():
        for f in frequencies:
            soil = soil_at(sand, clay, mv, f)
            T = time_window([pipe], soil, depth, f)
            ref = run_apex([pipe], soil, depth, f, reference, window=T)
            t = np.arange(0.0, T, ref.dt)
            early = t < two_way_times(pipe, soil, depth)["bore_top"] + (math.sqrt(2) + 3.0) / f
            ref_echo = on_axis(ref.echoes[0], ref.dt, t)
            for rule_name, rule in rules.items():
                if rule.representation == "staircase" and 0 < pipe.water_level < 1:
                    continue
                run = run_apex([pipe], soil, depth, f, rule, window=T)
                half = run_apex([pipe], soil, depth, f, GridRule(rule.cells_per_wavelength,
                                rule.water_cells_per_wavelength, 2, rule.representation), window=T)
                e = on_axis(run.echoes[0], run.dt, t)
                h = on_axis(half.echoes[0], half.dt, t)
                aligned, lag = aligned_change(e, ref_echo, ref.dt)
                shifted = np.interp(t + lag, t, e, left=0.0, right=0.0)
                aligned_early = relative_change(shifted[early], ref_echo[early])
                rows.append({
                    "scene": name, "frequency_mhz": f / 1e6, "rule": rule_name, "dx_mm": run.lay.dx * 1e3,
                    "vs_ref_raw": round(relative_change(e, ref_echo), 3),
                    "vs_ref_aligned": round(aligned, 3), "vs_ref_aligned_early": round(aligned_early, 3),
                    "delay_ps": round(lag * 1e12, 1),
                    "vs_half_aligned": round(aligned_change(e, h, ref.dt)[0], 3),
                    "cell_updates": run.cost, "seconds": round(run.seconds, 2)})
            if progress is not None:
                progress(f"  convergence: {name} at {f / 1e6:g} MHz done ({len(rows)} rows)")
    return rows


@dataclass(frozen=True)
class Triplet:
    """A random matched scene: one soil (Peplinski sand, clay, water fraction), crown depth (m),
    outer diameter (m) and fill (level: water's share of the bore) for a steel, a PVC
    (eps_pvc, wall_pvc m) and a concrete pipe (eps_concrete, sigma_concrete S/m, wall m)."""

    index: int
    sand: float
    clay: float
    mv: float
    depth: float
    diameter: float
    fill: str
    level: float
    eps_pvc: float
    wall_pvc: float
    eps_concrete: float
    sigma_concrete: float
    wall_concrete: float

    def pipes(self) -> list[Pipe]:
        """Steel, PVC, concrete, in that order (the class order of the studies)."""
        return [Pipe("metal", self.diameter),
                Pipe("pvc", self.diameter, self.wall_pvc, self.eps_pvc, 0.0, self.fill, self.level),
                Pipe("concrete", self.diameter, self.wall_concrete, self.eps_concrete,
                     self.sigma_concrete, self.fill, self.level)]


def draw_triplets(n: int, seed: int, depth: tuple[float, float] = DEPTH_BAND) -> list[Triplet]:
    """``n`` random triplets (the bands above, crown depths in ``depth``; fills air / water /
    partial in turn)."""
    rng = np.random.default_rng(seed)
    out = []
    fills = UTILITY_FILLS
    for k in range(n):
        while True:
            sand, clay = rng.uniform(*SAND_BAND), rng.uniform(*CLAY_BAND)
            if sand + clay <= 1.0:
                break
        d = rng.uniform(*DIAMETER_BAND)
        fill = fills[k % 3]
        out.append(Triplet(
            k, sand, clay, rng.uniform(*MV_BAND), rng.uniform(*depth), d, fill,
            rng.uniform(*PARTIAL_LEVEL) if fill == "partial" else 0.0,
            rng.uniform(*PVC_EPS), rng.uniform(*PVC_WALL_FRACTION) * d,
            rng.uniform(*CONCRETE_EPS), rng.uniform(*CONCRETE_SIGMA),
            concrete_wall(d) * rng.uniform(0.9, 1.1)))
    return out


#: Stored echo sampling: samples per Ricker period, and periods kept from the window's start.
SAMPLES_PER_PERIOD = 8


@dataclass
class TripletEchoes:
    """Echoes of many triplets at one frequency, on a per-frequency time axis.

    echoes: float32 (n_triplets, 3, n_samples), V/m relative to the direct wave's peak (each
    scene's echo divided by its background's peak); dt (s); eps_soil, sigma_soil (n,);
    seconds and cell_updates of each triplet's run (n,)."""

    frequency: float
    echoes: np.ndarray
    dt: float
    eps_soil: np.ndarray
    sigma_soil: np.ndarray
    seconds: np.ndarray
    cell_updates: np.ndarray


def simulate_triplets(triplets: list[Triplet], frequency: float, rule: GridRule,
                      window: float, far_side: bool = True, progress=None) -> TripletEchoes:
    """Simulate every triplet at ``frequency`` and store its echoes on one axis of ``window``
    (s) at ``SAMPLES_PER_PERIOD`` samples per period. Each triplet runs for its own window
    (to its bore's far side, or top when ``far_side`` is False, :func:`time_window`; at most
    ``window``) and is zero beyond it; the FDTD output is averaged over one output sample
    before it is decimated."""
    dt_out = 1.0 / (frequency * SAMPLES_PER_PERIOD)
    t = np.arange(0.0, window, dt_out)
    echoes = np.zeros((len(triplets), 3, len(t)), dtype=np.float32)
    eps, sig = np.zeros(len(triplets)), np.zeros(len(triplets))
    secs, cost = np.zeros(len(triplets)), np.zeros(len(triplets))
    for k, tr in enumerate(triplets):
        soil = soil_at(tr.sand, tr.clay, tr.mv, frequency)
        pipes = tr.pipes()
        own = min(window, time_window(pipes, soil, tr.depth, frequency, far_side))
        start = time.perf_counter()
        run = run_apex(pipes, soil, tr.depth, frequency, rule, window=own)
        secs[k] = time.perf_counter() - start
        cost[k] = run.cost
        ref = float(np.max(np.abs(run.background)))
        width = max(1, int(round(dt_out / run.dt)))
        kernel = np.ones(width) / width
        for c in range(3):
            smooth = np.convolve(run.echoes[c], kernel, mode="same")
            echoes[k, c] = on_axis(smooth, run.dt, t) / ref
        eps[k], sig[k] = soil.eps_r, soil.sigma
        if progress is not None:
            progress(k + 1, len(triplets))
    return TripletEchoes(frequency, echoes, dt_out, eps, sig, secs, cost)


def triplet_table(triplets: list[Triplet]) -> dict[str, np.ndarray]:
    """The triplets' parameters as columns (float arrays; fill as its index in air, water, partial)."""
    cols: dict[str, list] = {}
    for tr in triplets:
        for k, v in asdict(tr).items():
            cols.setdefault(k, []).append(UTILITY_FILLS.index(v) if k == "fill" else v)
    return {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}


def study_window(frequency: float, far_side: bool, depth_max: float = DEPTH_BAND[1]) -> float:
    """The common window (s) of the random study at ``frequency``: the deepest, most
    permittive band corner (depth 1.5 m, eps_r 25, 0.45 m pipe) to the bore's top, plus the
    water bore's far side when ``far_side``; with the tail of :func:`time_window`."""
    worst = Pipe("concrete", DIAMETER_BAND[1], concrete_wall(DIAMETER_BAND[1]) * 1.1, CONCRETE_EPS[1],
                 0.0, "water" if far_side else "air")
    return time_window([worst], Soil(25.0, 0.0), depth_max, frequency, far_side)


#: Scene groups of the convergence summary.
CONVERGENCE_GROUPS = {"steel, air-filled": ("steel", "pvc_air", "concrete_air"),
                      "water-filled": ("pvc_water", "concrete_water"), "half-filled": ("concrete_partial",)}


def convergence_summary(rows: list[dict]) -> list[dict]:
    """Per rule, scene group and frequency: the largest aligned change (early / whole window),
    the largest raw change, and the mean cell updates of one run."""
    out = []
    keys = sorted({(r["rule"], r["frequency_mhz"]) for r in rows}, key=lambda k: (k[0], k[1]))
    for rule, f in keys:
        for group, scenes in CONVERGENCE_GROUPS.items():
            sel = [r for r in rows if r["rule"] == rule and r["frequency_mhz"] == f and r["scene"] in scenes]
            if not sel:
                continue
            out.append({"rule": rule, "frequency_mhz": f, "scenes": group,
                        "aligned early": max(r["vs_ref_aligned_early"] for r in sel),
                        "aligned whole": max(r["vs_ref_aligned"] for r in sel),
                        "raw whole": max(r["vs_ref_raw"] for r in sel),
                        "delay ps": max(abs(r["delay_ps"]) for r in sel),
                        "cell updates": float(f"{np.mean([r['cell_updates'] for r in sel]):.3g}")})
    return out
