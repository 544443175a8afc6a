"""Batching: a B-scan run as one batch equals the same traces run one by one."""

import re
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pipelines.physics.examples import cylinder_bscan_2d
from pipelines.physics.model import Material
from pipelines.physics.simulate import simulate, simulate_many
from pipelines.physics.solver_native import native_available

ROOT = Path(__file__).resolve().parents[1]
BACKENDS = ["torch"] + (["native"] if native_available() else [])


def _single(model, n):
    m = replace(model, sources=[replace(model.sources[0], x=model.sources[0].x + n * model.src_step[0])],
                receivers=[replace(model.receivers[0], x=model.receivers[0].x + n * model.rx_step[0])],
                src_step=(0.0, 0.0), rx_step=(0.0, 0.0))
    return m


# 60 traces on the fast backend; the slower torch CPU backend checks 8 of them.
@pytest.mark.parametrize("backend,n", [(b, 60 if b == "native" else 8) for b in BACKENDS])
def test_batched_bscan_equals_single_runs(backend, n):
    model = cylinder_bscan_2d()
    batch = simulate(model, n_traces=n, backend=backend)
    assert batch.traces.shape == (n, 637)
    singles = np.stack([simulate(_single(model, k), backend=backend).traces[0] for k in range(n)])
    assert np.array_equal(batch.traces, singles)
    np.testing.assert_allclose(batch.src_positions[:, 0], 0.040 + 0.002 * np.arange(n))
    # the cylinder's echo moves with the antenna: late-time samples differ between traces
    late = batch.traces[:, 400:]
    assert np.abs(np.diff(late, axis=0)).max() > 1e-3 * np.abs(batch.traces).max()


@pytest.mark.skipif(not native_available(), reason="native kernel unavailable")
def test_native_and_torch_backends_agree():
    model = cylinder_bscan_2d()
    a = simulate(model, n_traces=5, backend="native").traces
    b = simulate(model, n_traces=5, backend="torch").traces
    assert np.abs(a - b).max() < 1e-5 * np.abs(b).max()


@pytest.mark.parametrize("backend", BACKENDS)
def test_models_of_equal_grid_share_a_batch(backend):
    m1 = cylinder_bscan_2d()
    m2 = cylinder_bscan_2d()
    m1.time_window = m2.time_window = 2e-9  # the cylinder echo arrives by then; keeps torch quick
    m2.materials["half_space"] = Material("half_space", 9.0, 0.002)
    together = simulate_many([m1, m2], n_traces=3, backend=backend)
    alone = [simulate(m, n_traces=3, backend=backend) for m in (m1, m2)]
    for t, a in zip(together, alone):
        np.testing.assert_array_equal(t.traces, a.traces)
    assert np.abs(together[0].traces - together[1].traces).max() > 0.1 * np.abs(together[0].traces).max()


def test_memory_budget_chunks_give_the_same_traces():
    model = cylinder_bscan_2d()
    whole = simulate(model, n_traces=7)
    chunked = simulate(model, n_traces=7, memory_budget=1)  # one trace per chunk
    np.testing.assert_array_equal(whole.traces, chunked.traces)




def test_trace_set_places_every_trace_and_names_the_first_to_leave_the_domain():
    """trace_set's cells against a per-trace recomputation, and the first trace whose source
    or receiver steps out of the grid named (the receiver, 4 cm ahead, leaves first)."""
    from pipelines.physics.cells import round_half_down
    from pipelines.physics.compiled import compile_model, trace_set
    from pipelines.physics.model import ModelError

    model = cylinder_bscan_2d()
    cm = compile_model(model)
    s, r = model.sources[0], model.receivers[0]

    def cell(x, y):
        return round_half_down(x / cm.dx), round_half_down(y / cm.dy)

    def inside(ij):
        return 0 < ij[0] < cm.nx and 0 < ij[1] < cm.ny

    def src_at(n):
        return s.x + n * model.src_step[0], s.y + n * model.src_step[1]

    def rx_at(n):
        return r.x + n * model.rx_step[0], r.y + n * model.rx_step[1]

    first_out = next(n for n in range(10_000) if not (inside(cell(*src_at(n))) and inside(cell(*rx_at(n)))))
    assert inside(cell(*src_at(first_out)))  # this model's receiver, ahead of the source, leaves first
    ts = trace_set([cm], first_out)
    assert len(ts.model_index) == first_out
    for n in (0, first_out // 2, first_out - 1):
        assert tuple(ts.src[n]) == cell(*src_at(n)) and tuple(ts.rx[n]) == cell(*rx_at(n))
    x, y = rx_at(first_out)
    with pytest.raises(ModelError, match=rf"^trace {first_out + 1}: receiver at \({x:g}, {y:g}\) m is outside"):
        trace_set([cm], first_out + 1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_run_leaves_the_callers_float_mode_alone(backend):
    """After a run the calling thread still tells 5e-324 from 0 (the native kernel flushes
    subnormals during its run only; a model check misread such a value after a simulation)."""
    m = cylinder_bscan_2d()
    m.time_window = 1e-9
    simulate(m, n_traces=2, backend=backend)
    tiny = float("5e-324")
    assert tiny > 0.0 and tiny * 2 > tiny


_ORDER_SCRIPT = textwrap.dedent("""
    import sys
    from dataclasses import replace
    import numpy as np
    from pipelines.physics.examples import cylinder_bscan_2d
    from pipelines.physics.simulate import simulate
    n = int(sys.argv[1])
    model = cylinder_bscan_2d()
    simulate(model, n_traces=2, backend="native")  # the OpenMP pool is created outside a torch run
    batch = simulate(model, n_traces=n, backend="torch").traces
    def single(k):
        src, rx = model.sources[0], model.receivers[0]
        return replace(model, sources=[replace(src, x=src.x + k * model.src_step[0])],
                       receivers=[replace(rx, x=rx.x + k * model.rx_step[0])],
                       src_step=(0.0, 0.0), rx_step=(0.0, 0.0))
    singles = np.stack([simulate(single(k), backend="torch").traces[0] for k in range(n)])
    print(np.abs(batch - singles).max() / np.abs(batch).max())
""")


@pytest.mark.skipif(not native_available(), reason="native kernel unavailable")
def test_torch_batch_equals_single_runs_after_a_native_run_in_the_same_process():
    """The torch backend's samples do not depend on what the process ran before. It used to
    flush subnormals on its calling thread only; after a native run had created the shared
    OpenMP pool, the pool's worker did not flush and an 8-trace batch differed from single runs
    by 1e-8 of the peak (docs/robustness.md, "The torch CPU backend's float mode")."""
    out = subprocess.run([sys.executable, "-c", _ORDER_SCRIPT, "8"], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert float(out.stdout.split()[-1]) == 0.0


@pytest.mark.skipif(not native_available(), reason="native kernel unavailable")
def test_light_cone_gives_the_whole_grid_s_samples_bit_for_bit():
    """A quick-preset scene (Peplinski soil with Debye poles, PML, a pipe): traces at both ends
    of the line and in its middle, where the source's cone meets the PML at different steps;
    the receiver's Ez, Hx and Hy are the same bits with and without the light cone, on one
    OpenMP thread and on the runtime's default."""
    from pipelines.config import GenerateConfig
    from pipelines.physics.compiled import compile_model, trace_set
    from pipelines.physics.simulate import _subset
    from pipelines.physics.solver_native import run_native, set_native_threads
    from pipelines.scenes import sample_scenes
    from pipelines.scenes.build import build_scene_models

    cfg = GenerateConfig()  # the paper world at the quick scale
    model = build_scene_models(sample_scenes(cfg)[2], cfg)[0]  # 250 MHz: 136 x 73 cells, 336 steps
    cm = compile_model(model, check_resolution=False)
    assert cm.coeffs.dispersive and cm.model.pml_cells > 0
    ts = _subset(trace_set([cm], cfg.n_traces), np.array([0, cfg.n_traces // 2, cfg.n_traces - 1]))
    whole = run_native([cm], ts, light_cone=False)
    cone = run_native([cm], ts, light_cone=True)
    try:
        set_native_threads(1)
        one_thread = run_native([cm], ts, light_cone=True)
    finally:
        set_native_threads(0)
    for name in ("Ez", "Hx", "Hy"):
        assert np.array_equal(whole[name], cone[name]) and np.array_equal(whole[name], one_thread[name])
    # the pipe's echo and the ground wave are there: not a trace of zeros
    assert np.abs(whole["Ez"]).max() > 1.0 and np.all(np.abs(whole["Ez"][:, -100:]).max(axis=1) > 0)
    with pytest.raises(ValueError, match="threads"):
        set_native_threads(-1)


@pytest.mark.skipif(not native_available(), reason="native kernel unavailable")
def test_single_pole_fused_update_equals_the_generic_pole_passes():
    """The kernel's one-pass update for a one-pole Debye soil against its general pole-major
    passes, reached by giving the same model a second pole of zero strength (its auxiliary
    field stays 0 and adds exactly 0): the receiver's samples are the same bits."""
    from pipelines.config import GenerateConfig
    from pipelines.physics.compiled import compile_model, trace_set
    from pipelines.physics.simulate import _subset
    from pipelines.physics.solver_native import run_native
    from pipelines.scenes import sample_scenes
    from pipelines.scenes.build import build_scene_models

    cfg = GenerateConfig()  # the paper world at the quick scale
    cm = compile_model(build_scene_models(sample_scenes(cfg)[2], cfg)[0], check_resolution=False)
    c = cm.coeffs
    assert c.dispersive and len(c.eqt) == 1
    f32 = np.float32
    two = replace(c, eqt=np.concatenate([c.eqt, f32([0.5])]), e0eqt2=np.concatenate([c.e0eqt2, f32([1e-12])]),
                  zt=np.concatenate([c.zt, np.zeros_like(c.zt)]))
    ts = _subset(trace_set([cm], cfg.n_traces), np.array([0, cfg.n_traces // 2]))
    one_pole = run_native([cm], ts)
    two_poles = run_native([replace(cm, coeffs=two)], ts)
    for name in ("Ez", "Hx", "Hy"):
        assert np.array_equal(one_pole[name], two_poles[name])
    assert np.abs(one_pole["Ez"]).max() > 1.0
    # the pole matters: without it the soil is another medium and the samples differ
    lossless = replace(c, eqt=c.eqt[:0], e0eqt2=c.e0eqt2[:0], zt=c.zt[:0])
    assert not np.array_equal(run_native([replace(cm, coeffs=lossless)], ts)["Ez"], one_pole["Ez"])
