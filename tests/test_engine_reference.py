"""The engine reproduces gprMax 4.0.1's reference traces (tests/data, copied from shared/)."""

import numpy as np
import pytest

from pipelines.physics.model_io import read_model
from pipelines.physics.simulate import simulate
from pipelines.physics.solver_native import native_available

BACKENDS = ["torch"] + (["native"] if native_available() else [])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["cylinder_Ascan_2D", "2D_EzHxHy"])
def test_reference_traces_within_1e3_of_peak(data_dir, name, backend):
    ref = np.load(data_dir / f"{name}.npz")
    res = simulate(read_model(data_dir / f"{name}.in"), backend=backend)
    assert res.dt == pytest.approx(float(ref["dt"]), rel=1e-12)
    assert res.iterations == ref["Ez"].shape[0]
    for ours, field in ((res.traces[0], "Ez"), (res.hx[0], "Hx"), (res.hy[0], "Hy")):
        expected = ref[field]
        err = np.abs(ours - expected).max() / np.abs(expected).max()
        assert err < 1e-3, f"{field}: max |diff| = {err:.2e} of peak"
    # The agreement is float32 round-off, far inside the 1e-3 goal.
    assert np.abs(res.traces[0] - ref["Ez"]).max() / np.abs(ref["Ez"]).max() < 1e-4


def test_native_kernel_builds_on_this_machine():
    assert native_available(), "a C compiler is on every supported machine; the fast path must build"
