"""The engine's resource estimate and the refusal of models too big for the machine (issue #15)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pipelines.config import ConfigError
from pipelines.physics import resources
from pipelines.physics.model import ModelError
from pipelines.physics.model_io import read_model
from pipelines.physics.simulate import preflight, simulate

ROOT = Path(__file__).resolve().parents[1]
ACGPR = shutil.which("acgpr")

HUGE = """\
## 100 m x 100 m at 1 mm: 1e10 cells (issue #15)
#title: a 1e10-cell model
#domain: 100 100 0.001
#dx_dy_dz: 0.001 0.001 0.001
#time_window: 3e-9
#material: 6 0 1 0 half_space
#waveform: ricker 1 1.5e9 my_ricker
#hertzian_dipole: z 50 90 0 my_ricker
#rx: 50.04 90 0
#box: 0 0 0 100 80 0.001 half_space
#cylinder: 50 50 0 50 50 0.001 0.010 pec
"""


PROBE = """
def probe_model(nx, ny, poles=0, iterations=40, d=0.002):
    \"\"\"A box half-space (Debye when poles) and a PEC pipe on nx x ny cells, 1 source, 1 receiver.\"\"\"
    from pipelines.physics.model import Box, Cylinder, DebyePole, Material, Model, Receiver, Source, Waveform

    mats = {"soil": Material("soil", 6.0, 0.001, tuple(DebyePole(2.0, 1e-10 * (k + 1)) for k in range(poles)))}
    dt = 1.0 / (299792458.0 * (2.0 / d**2) ** 0.5)
    return Model((nx * d, ny * d), (d, d), (iterations - 1.5) * dt, "probe", mats,
                 {"w": Waveform("ricker", 1.0, 1e9, "w")}, [Source(0.1, ny * d * 0.8, "w")],
                 [Receiver(0.14, ny * d * 0.8)],
                 [Box(0, 0, nx * d, ny * d * 0.7, "soil"), Cylinder(nx * d / 2, ny * d / 3, 0.05, "pec")],
                 (d, 0.0), (d, 0.0))
"""
exec(PROBE)  # defines probe_model here; the RSS children run the same source


# --------------------------------------------------------------------------- sizes and limits


def test_parse_memory_size():
    assert resources.parse_memory_size("4G") == 4 << 30
    assert resources.parse_memory_size("512M") == 512 << 20
    assert resources.parse_memory_size("1.5GiB") == 3 << 29
    assert resources.parse_memory_size("800k") == 800 << 10
    assert resources.parse_memory_size("1000000") == 1000000
    assert resources.parse_memory_size(" 2 tb ") == 2 << 40
    for bad in ("", "4X", "-1G", "0", "nan", "inf", "1e30G", "G"):
        with pytest.raises(ValueError, match="memory size"):
            resources.parse_memory_size(bad)


def test_memory_limit_and_available_memory():
    avail = resources.available_memory()
    assert avail is None or avail > 0
    limit, how = resources.memory_limit(None)
    if avail is not None:
        assert limit == int(avail * resources.DEFAULT_MEMORY_FRACTION) and "available" in how
    assert resources.memory_limit(123) == (123, "the memory limit given (--max-memory)")
    assert resources.format_bytes(1536) == "1.5 KiB" and resources.format_bytes(37 << 30) == "37 GiB"


def test_estimate_counts_cells_poles_traces_and_grows_with_them():
    m = probe_model(200, 150)
    e1 = resources.estimate_resources(m, 1)
    assert (e1.cells, e1.iterations, e1.n_traces) == (200 * 150, 40, 1)
    assert e1.cell_updates == 200 * 150 * 40
    e4 = resources.estimate_resources(m, 4)
    assert e4.batch_bytes > e1.batch_bytes and e4.cell_updates == 4 * e1.cell_updates
    ed = resources.estimate_resources(probe_model(200, 150, poles=2), 1)
    assert ed.compile_bytes > e1.compile_bytes and ed.fields_bytes > e1.fields_bytes
    assert resources.grid_size(probe_model(200, 150, poles=2)).poles == 2
    big = resources.estimate_resources(probe_model(2000, 1500), 1)
    assert 90 < big.compile_bytes / e1.compile_bytes < 110
    # torch keeps every trace of a chunk in flight; native only its threads' traces (the lanes
    # kernel: a group of 8 or 16 traces per thread, lanes_for), one per thread below 4 traces a model
    t = resources.estimate_resources(m, 64, backend="torch")
    n = resources.estimate_resources(m, 64, backend="native", threads=2)
    from pipelines.physics.native import lanes_for

    assert t.fields_bytes > n.fields_bytes and n.in_flight == 2 * lanes_for([0] * 64, 2) and t.in_flight == 64
    assert resources.estimate_resources(m, 3, backend="native", threads=2).in_flight == 2
    # a compiled model is not rasterised again
    from pipelines.physics.compiled import compile_model

    assert resources.estimate_resources(compile_model(m, False), 1).compile_bytes == 0
    # several models: counted in all
    two = resources.estimate_resources([m, m], 3)
    assert two.n_models == 2 and two.n_traces == 6 and two.cells == 2 * e1.cells


def test_estimate_refuses_absurd_sizes_without_overflow():
    m = probe_model(10, 10)
    for bad in (dataclasses.replace(m, cell=(5e-324, 0.002)), dataclasses.replace(m, domain=(float("inf"), 1.0)),
                dataclasses.replace(m, time_window=1e308), dataclasses.replace(m, time_window=float("nan")),
                dataclasses.replace(m, pml_cells=-1)):
        with pytest.raises(ModelError):
            resources.estimate_resources(bad, 1)
    with pytest.raises(ModelError, match="at least 1"):
        preflight([m], 0)
    with pytest.raises(ModelError, match="trace 1000: source at"):
        preflight([probe_model(100, 100)], 1000, max_memory=1 << 40)


def test_the_1e10_cell_model_is_refused_in_well_under_a_second(tmp_path):
    p = tmp_path / "huge.in"
    p.write_text(HUGE)
    start = time.perf_counter()
    m = read_model(p)
    with pytest.raises(ModelError) as info:
        simulate(m, max_memory=16 << 30)
    seconds = time.perf_counter() - start
    msg = str(info.value)
    assert seconds < 0.5, seconds
    assert "\n" not in msg
    assert msg.startswith("model 'a 1e10-cell model' is too big for this machine: 10,000,000,000 cells x "
                          "1,273 iterations x 1 trace(s)")
    for words in ("needs ~", "rasterising", "fields", "materials", "PML", "batch of 1 trace(s)",
                  "may use 16 GiB (the memory limit given (--max-memory))"):
        assert words in msg, words


def test_a_model_that_fits_runs_and_a_tight_limit_refuses_it():
    m = probe_model(100, 80, iterations=20)
    est = resources.estimate_resources(m, 2)
    assert simulate(m, 2, max_memory=est.bytes + 1, check_resolution=False).traces.shape == (2, 20)
    with pytest.raises(ModelError, match=r"too big for this machine.*may use 1 MiB"):
        simulate(m, 2, max_memory=1 << 20, check_resolution=False)


@pytest.mark.skipif(ACGPR is None, reason="acgpr is not installed (pip install -e .)")
def test_cli_simulate_refuses_the_1e10_cell_model_in_one_line(tmp_path):
    p = tmp_path / "huge.in"
    p.write_text(HUGE)
    r = subprocess.run([ACGPR, "simulate", str(p), "--max-memory", "4G", "--out", str(tmp_path / "o.npz")],
                       capture_output=True, text=True, timeout=120)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: {p}: model 'a 1e10-cell model' is too big for this machine: ")
    assert "may use 4 GiB (the memory limit given (--max-memory))" in lines[0]
    assert not (tmp_path / "o.npz").exists()
    r = subprocess.run([ACGPR, "simulate", str(p), "--max-memory", "lots"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "--max-memory" in r.stderr and "Traceback" not in r.stderr


def test_generate_refuses_a_config_whose_largest_scene_does_not_fit():
    from pipelines.config import preset
    from pipelines.stages.generate import check_scene_memory
    from pipelines.scenes import sample_scenes

    cfg = preset("smoke").generate
    specs = list(sample_scenes(cfg))
    assert check_scene_memory(specs, cfg, 2, "cpu", None) is None
    assert check_scene_memory(specs, cfg, 2, "cpu", 8 << 30) == 4 << 30
    with pytest.raises(ConfigError) as info:
        check_scene_memory(specs, cfg, 2, "cpu", 8 << 20)
    msg = str(info.value)
    assert msg.startswith("generate: scene ") and "the largest sampled" in msg and "in each of 2 process(es)" in msg
    assert "may use 8 MiB" in msg and "\n" not in msg


@pytest.mark.skipif(ACGPR is None, reason="acgpr is not installed (pip install -e .)")
def test_cli_generate_refuses_before_simulating(tmp_path):
    r = subprocess.run([ACGPR, "generate", "--preset", "smoke", "--run", "tiny", "--data-dir", str(tmp_path),
                        "--max-memory", "8M", "--no-progress"], capture_output=True, text=True, timeout=300)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert r.returncode == 2 and len(lines) == 1 and "too big for this machine" in lines[0], r.stderr
    assert not list((tmp_path / "tiny" / "scenes").glob("shard-*.npz"))


# --------------------------------------------------------------------------- estimate against measured RSS


CHILD = textwrap.dedent("""\
    import json, resource
    from pipelines.physics import resources
    from pipelines.physics.simulate import simulate
    {probe}
    def status(key):  # VmRSS (now) or VmHWM (peak) of this process, bytes
        with open("/proc/self/status") as fh:
            return next(int(line.split()[1]) * 1024 for line in fh if line.startswith(key + ":"))
    nx, ny, poles, n = {args}
    m = probe_model(nx, ny, poles)
    base = status("VmRSS")  # the interpreter with the engine's modules imported and the model built
    est = resources.estimate_resources(m, n, "native")
    simulate(m, n, backend="native", check_resolution=False, light_cone=False)  # every field page touched
    # the peak RSS of this process image: ru_maxrss would also count the parent's RSS at the
    # (v)fork before exec (Linux keeps the old image's high-water mark across exec)
    peak = status("VmHWM")
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({{"estimate": est.bytes, "measured": peak - base, "base": base, "cells": est.cells,
                      "ru_maxrss": maxrss}}))
""")

RSS_MODELS = [
    pytest.param(1000, 800, 0, 4, id="small-0.8Mcells"),
    pytest.param(1600, 1400, 1, 8, id="medium-2.2Mcells-debye"),
    pytest.param(3400, 3300, 0, 4, id="large-11Mcells", marks=pytest.mark.slow),
]


def measure_rss(nx: int, ny: int, poles: int, n: int) -> dict:
    """Estimate and measured peak RSS (bytes: VmHWM above the VmRSS of the same interpreter
    after its imports and the model) of one run, in a fresh interpreter."""
    code = CHILD.format(probe=PROBE, args=(nx, ny, poles, n))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                       env={**__import__("os").environ, "OMP_NUM_THREADS": "2"})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("nx, ny, poles, n", RSS_MODELS)
def test_estimate_is_within_20_percent_of_the_measured_peak_rss(nx, ny, poles, n):
    got = measure_rss(nx, ny, poles, n)
    ratio = got["estimate"] / got["measured"]
    print(f"{nx} x {ny} cells, {poles} pole(s), {n} traces: estimate {resources.format_bytes(got['estimate'])}, "
          f"measured {resources.format_bytes(got['measured'])} (ratio {ratio:.3f})")
    assert 0.8 <= ratio <= 1.2, got
