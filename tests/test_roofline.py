"""The roofline (pipelines/physics/roofline.py, kernel_profile.py; docs/roofline.md): the
kernel's flop and byte counts against hand counts, the bound formula on known inputs, lanes
never adding bytes, the micro-benchmark on tiny sizes, and the roofline line of ``acgpr bench``.
No timing is asserted."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from cli import run_cli
from pipelines.physics import roofline as rl
from pipelines.physics.kernel_profile import VARIANTS, kinds_of_grid, profile_model


def machine(l1=200.0, l2=100.0, l3=50.0, dram=20.0, peak=100.0) -> rl.MachineRoofline:
    """Made-up ceilings on one thread (GB/s, GFLOP/s)."""
    bw = {"L1": {1: l1}, "L2": {1: l2}, "L3": {1: l3}, "DRAM": {1: dram}}
    return rl.MachineRoofline(rl.CacheSizes(), (1,), {k: 1 for k in bw}, bw, {1: 2 * peak}, {1: peak})


def test_a_plain_node_by_hand():
    # H: hx -= dby (ez[j+1] - ez[j]), hy += dbx (ezn - ez): 3 + 3 flops;
    # E: ca ez + (cb idx)(hy - hyp) - (cb idy)(hx - hx[j-1]): 5 mul + 4 add/sub
    c = rl.node_cost(0)
    assert c.flops == 15
    assert c.field_bytes == 24 and c.coeff_bytes == 8 and c.stream_bytes() == 32  # Ez, Hx, Hy r+w; ca, cb
    assert c.l1_bytes == 64  # 13 loads + 3 stores of 4 bytes
    assert c.intensity() == pytest.approx(15 / 32)
    assert c.stream_bytes(8) == 25 and c.intensity(8) == pytest.approx(15 / 25)
    assert c.intensity(1, k=4) == pytest.approx(4 * 15 / 32)


def test_debye_poles_by_hand():
    one = rl.node_cost(1)  # + tb = t - z e (2), phi = 0 + ep tb (2), t = eq tb + z e (3), - cb phi (2)
    assert (one.flops, one.stream_bytes(), one.l1_bytes) == (24, 44, 76)  # + tz r+w, zt
    for p in (2, 3, 4):
        c = rl.node_cost(p)
        assert c.flops == 17 + 7 * p and c.stream_bytes() == 32 + 12 * p and c.coeff_bytes == 8 + 4 * p
    extra = rl.node_cost(3).combine(rl.node_cost(2), -1)
    assert (extra.flops, extra.field_bytes, extra.coeff_bytes, extra.l1_bytes) == (7, 8, 4, 24)
    with pytest.raises(ValueError):
        rl.node_cost(-1)


def test_pml_nodes_by_hand():
    for slab in ("x", "y"):
        c = rl.pml_cost(slab)
        assert c.flops == 20 and c.stream_bytes() == 16 and c.stream_bytes(8) == 16  # psi r+w, E and H
    assert rl.pml_cost("y").l1_bytes > rl.pml_cost("x").l1_bytes  # the per-column coefficient loads
    assert rl.pml_nodes(120, 105, 10) == (2 * 10 * 105, 2 * 10 * 120)
    mix = rl.pml_mix(120, 105, 10)
    assert mix.flops == pytest.approx(20) and rl.pml_mix(120, 105, 0).flops == 0
    g = rl.grid_cost(120, 105, 0, 10)
    assert g.flops == pytest.approx(15 + 20 * (2100 + 2400) / (120 * 105))
    assert rl.grid_cost(50, 40, 2, 0).flops == rl.node_cost(2).flops
    with pytest.raises(ValueError):
        rl.pml_cost("z")


def test_working_set_and_level_by_hand():
    ws = rl.working_set(120, 105)
    assert ws.trace == 4 * 121 * 106 * 3 and ws.model == 4 * 121 * 106 * 2
    assert rl.working_set(120, 105, 1, 10).trace == 4 * (121 * 106 * 4 + 2 * 10 * 225 * 2)
    caches = rl.CacheSizes(32 << 10, 512 << 10, 32 << 20)
    assert rl.resident_level(rl.working_set(20, 20), caches, 2) == "L1"
    assert rl.resident_level(ws, caches, 2) == "L2"
    assert rl.resident_level(ws, caches, 2, lanes=8) == "L3"
    assert rl.resident_level(rl.working_set(2000, 1500), caches, 2) == "DRAM"


def test_the_bound_formula_on_known_inputs():
    c = rl.bound_gcells(flops=10, stream_bytes=20, l1_bytes=40, peak_gflops=100, level_gbs=50, l1_gbs=200)
    assert c == {"compute": 10, "memory": 2.5, "inner": math.inf, "l1": 5}
    c4 = rl.bound_gcells(10, 20, 40, 100, 50, 200, inner_gbs=100, k=4)
    assert (c4["memory"], c4["inner"]) == (10, 5)
    m = machine()
    b = rl.roofline_bound(rl.node_cost(0), m, "L3", 1)  # 50 GB/s / 32 B; 200 / 64; 100 / 15
    assert b.gcells == pytest.approx(50 / 32) and b.limiter == "L3 bandwidth"
    assert b.compute == pytest.approx(100 / 15) and b.l1 == pytest.approx(200 / 64)
    assert rl.roofline_bound(rl.node_cost(0), m, "L1", 1).limiter == "L1 traffic"
    blocked = rl.roofline_bound(rl.node_cost(0), m, "DRAM", 1, k=4)  # DRAM x 4 = 80 GB/s > L3 50
    assert blocked.gcells == pytest.approx(50 / 32) and blocked.limiter == "L3 bandwidth"
    slow = rl.roofline_bound(rl.node_cost(0), machine(peak=3.0), "L2", 1)
    assert slow.limiter == "FP32 peak" and slow.gcells == pytest.approx(3 / 15)
    assert rl.fraction_of_roofline(0.5 * 50 / 32, rl.node_cost(0), m, "L3", 1) == pytest.approx(0.5)


def test_more_lanes_never_add_bytes():
    kinds = [rl.node_cost(p) for p in range(4)] + [rl.pml_cost("x"), rl.pml_cost("y"),
                                                   rl.grid_cost(400, 300, 1, 10)]
    for c in kinds:
        for lanes in range(1, 16):
            assert c.stream_bytes(lanes + 1) <= c.stream_bytes(lanes)
            assert c.l1_traffic(lanes + 1) <= c.l1_traffic(lanes)
            assert c.intensity(lanes + 1) >= c.intensity(lanes)


def test_best_of_takes_each_ceiling_s_best():
    a, b = machine(l1=100, dram=30), machine(l1=150, dram=10, peak=50)
    m = rl.best_of([a, b])
    assert m.bandwidth("L1", 1) == 150 and m.bandwidth("DRAM", 1) == 30 and m.peak(1) == 100


def test_ceilings_round_trip_and_the_cache_keeps_the_best(tmp_path, monkeypatch):
    from pipelines.physics import bench

    m = machine(l1=123.5, dram=7.0)
    assert rl.machine_from_dict(rl.machine_to_dict(m)) == m
    monkeypatch.setenv("ACGPR_CACHE", str(tmp_path))
    runs = iter([machine(l1=100, l2=80), machine(l1=50, l2=90)])
    monkeypatch.setattr(bench, "measure_machine", lambda **kw: next(runs))
    assert bench.machine_ceilings(1).bandwidth("L1", 1) == 100
    second = bench.machine_ceilings(1)
    assert (second.bandwidth("L1", 1), second.bandwidth("L2", 1)) == (100, 90)


def test_the_profile_table_from_given_timings():
    m = machine()
    per_step = {"base": 1e-3, "pml": 1.5e-3, "debye1": 2e-3}  # seconds per step, 2 traces
    rows = {r.kind: r for r in kinds_of_grid(100, 80, per_step, 2, m, 1)}
    assert set(rows) == {"plain node", "PML node (E + H)", "Debye node, 1 pole", "first pole alone"}
    assert rows["plain node"].gcells == pytest.approx(2 * 8000 / 1e-3 / 1e9)
    assert rows["PML node (E + H)"].updates_per_step == 2 * (2 * 10 * 80 + 2 * 10 * 100)
    assert rows["first pole alone"].seconds_per_step == pytest.approx(1e-3)
    for r in rows.values():
        assert r.fraction == pytest.approx(r.gcells / r.bound.gcells)
        assert r.ns_per_update == pytest.approx(1 / r.gcells)
    better = rows["plain node"].rebound(machine(l1=400, l2=200))
    assert better.fraction < rows["plain node"].fraction
    assert VARIANTS["pml"] == (0, 10)


def test_the_profile_model_at_120_by_105_is_gprmax_s_cylinder():
    from pipelines.physics.compiled import compile_model
    from pipelines.physics.examples import cylinder_bscan_2d

    base, m = cylinder_bscan_2d(), profile_model(120, 105, 0, 10)
    assert replace(m, title=base.title, time_window=base.time_window) == base
    assert compile_model(m).iterations == compile_model(base).iterations == 637
    assert profile_model(400, 300, 3).materials["half_space"].eps_r == 3.0  # eps_static stays 6


def test_the_micro_benchmark_runs_on_tiny_sizes():
    from pipelines.physics.native.roofline_loader import load_roofline

    if load_roofline() is None:
        pytest.skip("no C compiler")
    m = rl.measure_machine(threads=(1, 2), quick=True, repeats=1,
                           working_sets={"L1": 4 << 10, "L2": 64 << 10, "L3": 1 << 20, "DRAM": 4 << 20})
    values = [m.bandwidth(lv, t) for lv in rl.LEVELS for t in (1, 2)] + [m.peak(t, f) for t in (1, 2) for f in (0, 1)]
    assert all(math.isfinite(v) and v > 0 for v in values)
    assert rl.detect_caches().l1 > 0


def test_acgpr_bench_prints_the_roofline_line():
    r = run_cli("bench", "--traces", "4", "--repeat", "1", "--no-torch-cpu")
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("roofline:"))
    assert "% of its" in line and "Gcells/s bound" in line and "docs/roofline.md" in line
