"""The trace-lanes kernel (native/fdtd2d_lanes.c) against the one-trace-per-task kernel
(native/fdtd2d.c): the same receiver bits for every trace, whatever the grouping, the time
blocking, the light cone, the Debye poles or the PML; and the rules that pick a kernel."""

from dataclasses import replace

import numpy as np
import pytest

from pipelines.physics.solver_native import native_available

pytestmark = pytest.mark.skipif(not native_available(), reason="native kernel unavailable")


def _quick_scene(index: int = 2):
    from pipelines.config import GenerateConfig
    from pipelines.physics.compiled import compile_model
    from pipelines.scenes import sample_scenes
    from pipelines.scenes.build import build_scene_models

    cfg = GenerateConfig()  # the paper world at the quick scale
    model = build_scene_models(sample_scenes(cfg)[index], cfg)[0]  # 250 MHz: 136 x 73 cells, 336 steps
    return compile_model(model, check_resolution=False)


def _bench_model():
    from pipelines.physics.compiled import compile_model
    from pipelines.physics.examples import cylinder_bscan_2d

    return compile_model(cylinder_bscan_2d())


def _two_poles(cm):
    """``cm`` with a second Debye pole of its own relaxation and strength in every soil node
    (half the first pole's zt): another medium, through the kernels' several-pole passes."""
    c, f32 = cm.coeffs, np.float32
    two = replace(c, eqt=np.concatenate([c.eqt, f32([0.9])]), e0eqt2=np.concatenate([c.e0eqt2, 0.5 * c.e0eqt2]),
                  zt=np.concatenate([c.zt, 0.5 * c.zt]))
    return replace(cm, coeffs=two)


def _no_pml():
    from pipelines.physics.compiled import compile_model
    from pipelines.physics.examples import cylinder_bscan_2d

    m = cylinder_bscan_2d()
    m.pml_cells = 0
    return compile_model(m)


def _same(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in ("Ez", "Hx", "Hy"))


@pytest.mark.parametrize("case,n,cone,block,lanes", [
    ("bench", 13, False, 1, 8),   # no Debye pole, 10-cell PML on a small grid; groups of 6 and 7
    ("bench", 13, True, 5, 8),    # the light cone, five steps per sweep (637 steps: a short last one)
    ("bench", 16, True, 2, 8),    # two full groups of 8
    ("no-pml", 10, True, 4, 8),   # no PML at all: the spans without slabs
    ("quick", 11, False, 16, 8),  # one Debye pole (the fused pass), 16 steps per sweep
    ("quick", 11, True, 5, 8),    # 336 steps in sweeps of 5: a short last one
    ("quick", 9, True, 3, 4),     # the kernel built for 4 lanes: groups of 3 + 3 + 3
    ("two-pole", 9, True, 4, 8),  # two poles of their own take the generic passes
    ("bench", 29, True, 4, 16),   # 16 lanes (one 512-bit vector with AVX-512): groups of 14 and 15
    ("quick", 16, False, 4, 16),  # a full group of 16 with the Debye pole's fused pass
])
def test_lanes_give_the_trace_kernel_s_bits(case, n, cone, block, lanes):
    from pipelines.physics.compiled import trace_set
    from pipelines.physics.solver_native import run_native

    cm = {"bench": _bench_model, "no-pml": _no_pml}.get(case, _quick_scene)()
    cm = _two_poles(cm) if case == "two-pole" else cm
    ts = trace_set([cm], n)
    ref = run_native([cm], ts, light_cone=False, kernel="trace")
    got = run_native([cm], ts, light_cone=cone, kernel="lanes", time_block=block, lanes=lanes)
    assert _same(got, ref)
    # every trace carries its own echo: neighbouring lanes are not copies of one another
    assert np.abs(ref["Ez"]).max() > 0.1
    assert np.abs(np.diff(ref["Ez"], axis=0)).max() > 1e-4 * np.abs(ref["Ez"]).max()
    if case == "quick":  # the air above the soil: the rows' pole-free columns take the spans without the pole
        zt = cm.coeffs.zt[0]
        last_pole = np.array([np.flatnonzero(row).max() for row in zt[1:-1]])
        assert zt.shape[1] - 1 - last_pole.max() > cm.model.pml_cells + 1  # the top slab and interior columns
    if case == "two-pole":  # the second pole is a medium of its own, not an exact no-op
        assert not np.array_equal(ref["Ez"], run_native([_quick_scene()], ts, kernel="trace")["Ez"])


@pytest.mark.parametrize("case,n,cone,block,lanes,threads", [
    ("bench", 8, False, 2, 8, 2),    # one group whose sweeps two threads share, one step each
    ("bench", 8, True, 5, 8, 2),     # the light cone; 637 steps in sweeps of 5 (a short last one)
    ("quick", 11, True, 16, 16, 2),  # the Debye pole's fused pass at 16 lanes, 16 steps a sweep
    ("quick", 7, False, 3, 8, 3),    # a crew of three, one step each
    ("two-pole", 6, True, 4, 8, 2),  # the generic passes of two poles
    ("no-pml", 12, True, 16, 8, 4),  # two groups of 6, a crew of two on each
    ("bench", 5, True, 4, 8, 3),     # 637 steps in sweeps of 4: the last has one, two members only pass it on
    ("quick", 16, True, 64, 16, 2),  # the crews' default: 64 steps a sweep (336 steps: a short last one)
    ("bench", 16, False, 0, 16, 2),  # the block the library picks for a crew
])
def test_threads_sharing_a_group_s_sweeps_give_the_same_bits(case, n, cone, block, lanes, threads):
    """Fewer groups than threads: the members of each group's crew split every sweep's steps
    and hand rows on (native/fdtd2d_lanes.c, docs/roofline.md section 5c); each receiver's bits
    are the one-trace kernel's, whatever the crew, the time block or more threads than cores."""
    from pipelines.physics.compiled import trace_set
    from pipelines.physics.native import crew_size, lane_groups
    from pipelines.physics.solver_native import run_native

    cm = {"bench": _bench_model, "no-pml": _no_pml}.get(case, _quick_scene)()
    cm = _two_poles(cm) if case == "two-pole" else cm
    ts = trace_set([cm], n)
    assert crew_size(len(lane_groups(ts.model_index, lanes)) - 1, threads, block or 64) >= 2
    ref = run_native([cm], ts, light_cone=False, kernel="trace")
    got = run_native([cm], ts, light_cone=cone, kernel="lanes", time_block=block, lanes=lanes, threads=threads)
    assert _same(got, ref)
    assert np.abs(np.diff(ref["Ez"], axis=0)).max() > 1e-4 * np.abs(ref["Ez"]).max()


def test_lanes_keep_models_apart_and_fill_part_groups():
    """Two models of one grid batched together (3 and 1 traces: a group of one trace runs with
    seven idle lanes), on one thread and on the default: each trace's bits as alone."""
    from pipelines.physics.compiled import TraceSet, trace_set
    from pipelines.physics.model import Material
    from pipelines.physics.simulate import compile_model
    from pipelines.physics.examples import cylinder_bscan_2d
    from pipelines.physics.solver_native import run_native, set_native_threads

    m2 = cylinder_bscan_2d()
    m2.materials["half_space"] = Material("half_space", 9.0, 0.002)
    models = [_bench_model(), compile_model(m2)]
    both = trace_set(models, 3)
    keep = np.array([0, 1, 2, 3])  # three traces of the first model, one of the second
    ts = TraceSet(*(getattr(both, f)[keep] for f in ("model_index", "src", "rx", "src_values", "src_pos", "rx_pos")))
    ref = run_native(models, ts, kernel="trace")
    try:
        set_native_threads(1)
        one = run_native(models, ts, kernel="lanes", time_block=2)
    finally:
        set_native_threads(0)
    assert _same(one, ref) and _same(run_native(models, ts, kernel="lanes"), ref)
    assert np.abs(ref["Ez"][3] - ref["Ez"][0]).max() > 0.1 * np.abs(ref["Ez"][0]).max()


@pytest.mark.parametrize("index,lanes,starts", [
    ([0] * 8, 8, [0, 8]),
    ([0] * 12, 8, [0, 6, 12]),         # even groups, not 8 + 4
    ([0] * 17, 8, [0, 5, 11, 17]),
    ([0, 0, 0, 1, 1], 8, [0, 3, 5]),   # never two models in one group
    ([2] * 3 + [0] * 9, 4, [0, 3, 6, 9, 12]),
])
def test_lane_groups(index, lanes, starts):
    from pipelines.physics.solver_native import lane_groups

    assert lane_groups(np.array(index), lanes).tolist() == starts


def test_kernel_and_time_block_rules(monkeypatch):
    import pipelines.physics.solver_native as sn

    def traces(counts):
        index = np.repeat(np.arange(len(counts)), counts)
        return sn.TraceSet(index, *(np.zeros((len(index), 2)) for _ in range(5)))

    assert sn.choose_kernel(traces([3])) == "trace" and sn.choose_kernel(traces([4])) == "lanes"
    assert sn.choose_kernel(traces([3, 3])) == "trace" and sn.choose_kernel(traces([60, 2])) == "lanes"
    assert sn.last_level_cache() >= 1 << 20
    monkeypatch.setattr(sn, "last_level_cache", lambda: 32 << 20)
    # 121 x 106 nodes, 3 arrays of 8 lanes: 1.2 MB a group, cached; 659 x 529 nodes with a
    # pole: 44.6 MB a group, streamed
    assert sn.time_block_for(120, 105, 0, 2) == sn.TIME_BLOCK_CACHED
    assert sn.time_block_for(658, 528, 1, 1) == sn.TIME_BLOCK_STREAMED
    assert sn.time_block_for(120, 105, 0, 1, crew=2) == sn.TIME_BLOCK_CREW == 64  # the kernel's most


@pytest.mark.parametrize("groups,threads,steps,crew", [(1, 1, 64, 1), (1, 2, 64, 2), (2, 2, 64, 1), (1, 3, 64, 3),
                                                       (2, 4, 64, 2), (2, 5, 64, 2), (3, 4, 64, 1), (3, 2, 64, 1),
                                                       (0, 2, 64, 2), (1, 4, 2, 2), (1, 8, 3, 3), (1, 3, 1, 1),
                                                       (1, 100, 99, 64)])
def test_crew_rule(groups, threads, steps, crew):
    """Threads share a group's sweeps only where each group gets at least two, and a crew has
    no more members than a sweep has steps (at most 64)."""
    from pipelines.physics.native import crew_size

    assert crew_size(groups, threads, steps) == crew


def test_lane_width_rule(monkeypatch):
    """16 lanes where the build has 512-bit vectors and the groups, three quarters full on
    average, give every thread one or are shared by crews of threads; 8 otherwise, and always 8
    where the build has 256-bit vectors."""
    import pipelines.physics.native as native
    import pipelines.physics.solver_native as sn

    def index(*counts):
        return np.repeat(np.arange(len(counts)), counts)

    monkeypatch.setattr(native, "wide_lanes", lambda: 16)
    assert sn.lanes_for(index(64), 2) == 16 and sn.lanes_for(index(60), 2) == 16  # 4 groups of 16 / 15
    assert sn.lanes_for(index(16), 2) == 16      # one group of 16, its sweeps shared by both threads
    assert sn.lanes_for(index(16), 1) == 16
    assert sn.lanes_for(index(16, 16), 3) == 8   # 2 groups of 16 leave a thread idle, 4 of 8 do not
    assert sn.lanes_for(index(10), 2) == 8       # 10 of 16 lanes busy
    assert sn.lanes_for(index(16, 16, 16), 2) == 16  # the generate stage's 3 frequencies
    assert sn.lanes_for(index(8, 8), 2) == 8     # two groups of 8 in 16 lanes: half idle
    assert sn.lanes_for(index(13, 13), 2) == 16  # 26 of 32 lanes busy
    monkeypatch.setattr(native, "wide_lanes", lambda: 8)
    assert sn.lanes_for(index(64), 2) == 8


def test_lane_plan_counts_the_crews(monkeypatch):
    """The plan run_native follows and acgpr bench's roofline places: one group for two
    threads is a crew of two at 64 steps a sweep with both threads busy; two groups one a
    thread at the cache rule's block; a given block caps the crew (one member a step)."""
    import pipelines.physics.native as native
    import pipelines.physics.solver_native as sn

    monkeypatch.setattr(native, "wide_lanes", lambda: 8)
    monkeypatch.setattr(sn, "last_level_cache", lambda: 32 << 20)
    one = sn.lane_plan(np.zeros(8, dtype=int), 120, 105, 0, 2)
    assert (one.lanes, one.groups, one.crew, one.time_block, one.busy_threads) == (8, 1, 2, 64, 2)
    assert one.starts.tolist() == [0, 8]
    two = sn.lane_plan(np.zeros(16, dtype=int), 120, 105, 0, 2)
    assert (two.groups, two.crew, two.time_block, two.busy_threads) == (2, 1, sn.TIME_BLOCK_CACHED, 2)
    capped = sn.lane_plan(np.zeros(8, dtype=int), 120, 105, 0, 4, time_block=2)
    assert (capped.crew, capped.time_block, capped.busy_threads) == (2, 2, 2)
    lone = sn.lane_plan(np.zeros(8, dtype=int), 120, 105, 0, 1)
    assert (lone.crew, lone.busy_threads, lone.time_block) == (1, 1, sn.TIME_BLOCK_CACHED)


def test_bad_kernel_settings_are_refused():
    from pipelines.physics.compiled import trace_set
    from pipelines.physics.solver_native import run_native

    cm = _bench_model()
    ts = trace_set([cm], 2)
    with pytest.raises(ValueError, match="kernel must be one of"):
        run_native([cm], ts, kernel="simd")
    with pytest.raises(ValueError, match="time_block"):
        run_native([cm], ts, kernel="lanes", time_block=65)
    with pytest.raises(ValueError, match="lanes must be one of"):
        run_native([cm], ts, kernel="lanes", lanes=3)
    with pytest.raises(ValueError, match="threads must be >= 0"):
        run_native([cm], ts, threads=-1)


def test_kernel_ab_script_compares_a_revision_with_the_working_tree():
    """benchmarks/kernel_ab.py against HEAD: both kernels built and timed on the benchmark model,
    the samples the same bits (the working tree's kernel is HEAD's or keeps its bits); a
    revision git does not know gets one error naming it."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    if subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    script = [sys.executable, str(root / "benchmarks" / "kernel_ab.py")]
    out = subprocess.run([*script, "--against", "HEAD", "--rounds", "1"], capture_output=True, text=True, cwd=root)
    assert out.returncode == 0, out.stderr
    assert "cylinder_Bscan_2D, 60 traces" in out.stdout and "cylinder_Bscan_2D, 64 traces" in out.stdout
    assert "samples the same bits in every model: True" in out.stdout
    bad = subprocess.run([*script, "--against", "no-such-rev"], capture_output=True, text=True, cwd=root)
    assert bad.returncode != 0 and "no-such-rev" in bad.stderr and "Traceback" not in bad.stderr


def test_lane_widths_script_times_8_and_16_lanes_to_the_same_bits():
    """benchmarks/lane_widths.py on the benchmark model and one quick scene (one round): both
    widths timed, every model's samples the same bits; a bad count gets one error line."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    script = [sys.executable, str(root / "benchmarks" / "lane_widths.py")]
    out = subprocess.run([*script, "--quick-scenes", "1", "--rounds", "1"], capture_output=True, text=True,
                         cwd=root)
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if line.startswith(("cylinder", "quick scene"))]
    assert len(rows) == 4 and all(line.endswith("True") for line in rows), out.stdout
    bad = subprocess.run([*script, "--rounds", "0"], capture_output=True, text=True, cwd=root)
    assert bad.returncode != 0 and "--rounds" in bad.stderr and "Traceback" not in bad.stderr


def test_crews_script_times_both_ways_to_the_same_bits():
    """benchmarks/crews.py on one quick scene (one round): each frequency timed three ways, the
    samples the same bits; a bad count gets one error line."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    script = [sys.executable, str(root / "benchmarks" / "crews.py")]
    out = subprocess.run([*script, "--scenes", "1", "--rounds", "1"], capture_output=True, text=True, cwd=root)
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if line.strip().startswith("scene ")]
    assert len(rows) == 3 and all(line.rstrip().endswith("x") for line in rows), out.stdout
    assert "samples identical all three ways: True" in out.stdout
    bad = subprocess.run([*script, "--threads", "1"], capture_output=True, text=True, cwd=root)
    assert bad.returncode != 0 and "--threads" in bad.stderr and "Traceback" not in bad.stderr
