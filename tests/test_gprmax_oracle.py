"""Side by side with gprMax 4.0.1 (the optional `gprmax` extra, a test oracle only):
the same model files run through both engines agree within 1e-3 of the peak."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gprMax")
h5py = pytest.importorskip("h5py")

from pipelines.physics.model_io import read_model  # noqa: E402
from pipelines.physics.simulate import simulate  # noqa: E402

HEADER = """#domain: 0.200 0.150 0.002
#dx_dy_dz: 0.002 0.002 0.002
#time_window: 4e-9
#waveform: ricker 1 1e9 pulse
#hertzian_dipole: z 0.060 0.130 0 pulse
#rx: 0.080 0.130 0
#src_steps: 0.020 0 0
#rx_steps: 0.020 0 0
"""

MODELS = {
    # Peplinski soil as a seeded fractal of 8 Debye materials, a PVC pipe and a water-filled one
    "debye_soil_pvc": HEADER + """#title: fractal Peplinski soil with PVC pipes
#soil_peplinski: 0.5 0.3 2.0 2.66 0.01 0.20 soil
#fractal_box: 0 0 0 0.200 0.110 0.002 1.5 1 1 1 8 soil soil_box 42
#material: 4.0 0 1 0 pvc
#material: 80 0.05 1 0 water
#cylinder: 0.080 0.060 0 0.080 0.060 0.002 0.020 pvc
#cylinder: 0.140 0.070 0 0.140 0.070 0.002 0.015 pvc
#cylinder: 0.140 0.070 0 0.140 0.070 0.002 0.010 water
""",
    # one Debye material by #add_dispersion_debye, a lossy layer, a hollow PEC pipe, a rigid box
    "debye_layers_pec": HEADER + """#title: Debye and lossy layers with a hollow metal pipe
#material: 5 0.002 1 0 clay
#add_dispersion_debye: 1 6.0 2e-10 clay
#material: 9 0.01 1 0 wet
#box: 0 0 0 0.200 0.110 0.002 clay
#box: 0 0 0 0.200 0.050 0.002 wet
#cylinder: 0.100 0.070 0 0.100 0.070 0.002 0.016 pec
#cylinder: 0.100 0.070 0 0.100 0.070 0.002 0.010 free_space
#box: 0.150 0.020 0 0.170 0.040 0.002 wet n
""",
}


def _gprmax(path: Path, n: int) -> np.ndarray:
    subprocess.run([sys.executable, "-m", "gprMax", path.name, "-n", str(n)], cwd=path.parent,
                   check=True, capture_output=True, timeout=300)
    out = []
    for k in range(1, n + 1):
        with h5py.File(path.parent / f"{path.stem}{k}.h5") as f:
            out.append(np.stack([f[f"rxs/rx1/{c}"][:] for c in ("Ez", "Hx", "Hy")]))
    return np.stack(out)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_same_file_same_traces_as_gprmax(tmp_path, name):
    path = tmp_path / f"{name}.in"
    path.write_text(MODELS[name])
    n = 3
    ref = _gprmax(path, n)
    res = simulate(read_model(path), n_traces=n)
    for c, ours in enumerate((res.traces, res.hx, res.hy)):
        expected = ref[:, c]
        err = np.abs(ours - expected).max() / np.abs(expected).max()
        assert err < 1e-3, f"{name} field {c}: max |diff| = {err:.2e} of peak"
