"""`acgpr simulate` and `acgpr bench` through the real console entry point."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ACGPR = shutil.which("acgpr")
ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(ACGPR is None, reason="acgpr is not installed (pip install -e .)")


def run(*args, cwd=None):
    return subprocess.run([ACGPR, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_simulate_writes_a_bscan_npz(tmp_path):
    out = tmp_path / "b.npz"
    p = run("simulate", ROOT / "examples" / "cylinder_Bscan_2D.in", "-n", 4, "--out", out)
    assert p.returncode == 0, p.stderr
    with np.load(out, allow_pickle=False) as d:
        assert d["traces"].shape == (4, 637) and d["traces"].dtype == np.float32
        assert d["src_positions"].shape == (4, 2)
        np.testing.assert_allclose(d["rx_positions"][:, 0], 0.080 + 0.002 * np.arange(4))
        assert float(d["dt"]) == pytest.approx(4.717308673499368e-12)
        assert "metal cylinder" in str(d["title"])
        ref = np.load(ROOT / "tests" / "data" / "cylinder_Ascan_2D.npz")["Ez"]
        assert np.abs(d["traces"]).max() == pytest.approx(np.abs(ref).max(), rel=0.5)  # same model family


BAD = {
    "malformed": ("#domain: 0.1 0.1 0.002\n#dx_dy_dz: 0.002 0.002 0.002\n#time_window: 3e-9\n#box: 0 0 0 1\n",
                  ["4", "#box: 0 0 0 1"]),
    "outside": ("#domain: 0.1 0.1 0.002\n#dx_dy_dz: 0.002 0.002 0.002\n#time_window: 3e-9\n"
                "#waveform: ricker 1 1e9 w\n#hertzian_dipole: z 0.5 0.05 0 w\n#rx: 0.06 0.05 0\n",
                ["5", "outside"]),
    "short_window": ("#domain: 0.1 0.1 0.002\n#dx_dy_dz: 0.002 0.002 0.002\n#time_window: 1e-15\n",
                     ["time window", "one time step"]),
    "unknown_material": ("#domain: 0.1 0.1 0.002\n#dx_dy_dz: 0.002 0.002 0.002\n#time_window: 3e-9\n"
                         "#box: 0 0 0 0.1 0.05 0.002 clay\n", ["clay", "4"]),
    "python": ("#domain: 0.1 0.1 0.002\n#python:\nprint('hi')\n#end_python:\n", ["#python", "never executes"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_model_files_give_one_clear_error(tmp_path, case):
    text, needles = BAD[case]
    model = tmp_path / "bad.in"
    model.write_text(text)
    p = run("simulate", model, "--out", tmp_path / "o.npz")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    for needle in needles:
        assert needle in lines[0]
    assert not (tmp_path / "o.npz").exists()


def test_missing_model_file_is_named(tmp_path):
    p = run("simulate", tmp_path / "nope.in")
    assert p.returncode == 2 and "nope.in" in p.stderr and "Traceback" not in p.stderr


def test_coarse_grid_warns_with_cells_per_wavelength(tmp_path):
    model = tmp_path / "coarse.in"
    model.write_text("#domain: 0.4 0.4 0.01\n#dx_dy_dz: 0.01 0.01 0.01\n#time_window: 2e-9\n"
                     "#material: 9 0 1 0 wet\n#box: 0 0 0 0.4 0.2 0.01 wet\n"
                     "#waveform: ricker 1 1.5e9 w\n#hertzian_dipole: z 0.2 0.22 0 w\n#rx: 0.22 0.22 0\n")
    p = run("simulate", model, "--out", tmp_path / "c.npz")
    assert p.returncode == 0, p.stderr
    assert "warning:" in p.stderr and "cells per wavelength" in p.stderr and "Traceback" not in p.stderr


def test_bench_prints_mcells_per_second():
    p = run("bench", "--traces", 4, "--repeat", 1, "--no-torch-cpu")
    assert p.returncode == 0, p.stderr
    rows = [ln.split() for ln in p.stdout.splitlines() if ln.startswith("cpu")]
    # both native kernels, each with its light cone and over the whole grid
    assert [(r[2], r[3]) for r in rows] == [("lanes", "light"), ("lanes", "whole"), ("trace", "light"), ("trace", "whole")]
    for row in rows:
        assert row[1] == "native" and np.isfinite(float(row[-1])) and float(row[-1]) > 0  # Mcells/s
    ratios = [ln for ln in p.stdout.splitlines() if ln.startswith("lanes / trace")]
    assert len(ratios) == 2 and all(float(r.split()[-1].rstrip("x")) > 0 for r in ratios)
