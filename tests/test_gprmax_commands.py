"""gprMax 4.0.1 commands beyond the classic subset (issue #33): side by side with gprMax.

Each newly supported command runs in a small 2-D TMz model (40 x 40 cells of 2 mm, 1 ns,
a few hundred steps) through gprMax 4.0.1 (the optional oracle, run once for the whole
module in two processes) and through acgpr; every receiver's Ez, Hx and Hy must agree
within ``BAR`` of that component's peak.

Why 1e-3: with the semantics right the two float32 engines agree to 2e-6 .. 2.2e-5 (round-off
over the run; docs/gprmax_commands.md lists each measured value), while the nearest wrong
readings measured while building this are 1e-2 or more: a source sampled half a step late
(3e-2), a material range binned at the ends instead of the bin centres (2e-2), a Lorentz
or Drude frequency taken as rad/s instead of Hz (1e-1 .. 8e-1), triangle cells tested in
metres instead of node units (1e-1), the documented built-in water (3e-3). The bar sits an
order of magnitude above the worst match and below every wrong variant.

Tests that need no oracle: bad input for every new command (one line-numbered error
each), the shipped 2-D examples (parse, build, a shortened run) and the waveguide examples
(refused with the reason).
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipelines.physics.model import ModelError
from pipelines.physics.model_io import ModelFileWarning, read_model
from pipelines.physics.simulate import simulate

BAR = 1e-3
DT = 4.717308673499368e-12  # the CFL step of 2 mm x 2 mm cells (s)

HEAD = """#domain_mode: TM
#domain: 0.080 0.080 inf
#dx_dy_dz: 0.002 0.002 0.002
#time_window: 1e-9
#pml_cells: 10 10 0 10 10 0
#waveform: ricker 1 2e9 pulse
"""
SRC = "#hertzian_dipole: z 0.020 0.060 0 pulse\n"
RXS = "#rx: 0.060 0.060 0\n#rx: 0.044 0.052 0\n"
SOIL = """#soil_peplinski: 0.5 0.5 2.0 2.66 0.001 0.25 soil
#fractal_box: 0 0 0 0.080 0.040 0.002 1.5 1 1 1 4 soil fb 3
#add_surface_roughness: 0 0.040 0 0.080 0.040 0.002 1.5 1 1 0.036 0.046 fb 7
"""


def _ricker(t: np.ndarray, f: float = 2e9) -> np.ndarray:
    u = t - np.sqrt(2.0) / f
    return (1 - 2 * np.pi**2 * f**2 * u**2) * np.exp(-np.pi**2 * f**2 * u**2)


def _excitation_files() -> dict[str, str]:
    k = np.arange(150)
    plain = "shaped\n" + "".join(f"{v:.9e}\n" for v in _ricker(k * DT))
    t = np.arange(0, 1.2e-9, 2 * DT)
    timed = "time timed\n" + "".join(f"{a:.9e} {v:.9e}\n" for a, v in zip(t, 0.5 * _ricker(t, 1.5e9)))
    return {"plain.txt": plain, "timed.txt": timed}


STUDY_CSV = """case_id,object_id,x_m,y_m,z_m
near,hertzian_dipole_1,0.020,0.060,0
near,rx_1,0.060,0.060,0
far,hertzian_dipole_1,0.024,0.064,0.000
far,rx_1,0.064,0.056,0
far,rx_2,0.050,0.050,0
"""

#: name (the commands it checks) -> (model text, files beside it, number of gprMax runs:
#: the cases of a study, else the B-scan traces by src/rx steps).
#: Commands share models: gprMax 4.0.1 spends ~2.5 s of start-up per model run, which
#: would dominate the module's time with one model per command.
MODELS: dict[str, tuple[str, dict[str, str], int]] = {
    "triangle+cylindrical_sector+edge+plate+rx_array": (HEAD + SRC + """#material: 5 0.002 1 0 mat
#triangle: 0.021 0.019 0 0.041 0.023 0 0.029 0.037 0 0.002 mat
#triangle: 0.0213 0.0587 0 0.0289 0.0411 0 0.0345 0.0733 0 0.002 pec n
#cylindrical_sector: z 0.061 0.023 0 0.002 0.013 300 120 mat
#cylindrical_sector: z 0.0617 0.0529 0 inf 0.0087 20 250 pec
#edge: 0.041 0.045 0 0.041 0.045 0.002 mat
#edge: 0.030 0.040 0 0.030 0.040 inf pec
#plate: 0.045 0.035 0 0.055 0.035 0.002 mat
#plate: 0.023 0.040 0 0.023 0.050 0.002 pec
#rx_array: 0.040 0.050 0 0.056 0.060 0 0.008 0.010 0
""", {}, 1),
    "add_dispersion_lorentz+add_dispersion_drude+material_list": (HEAD + SRC + RXS + """#material: 4 0.001 1 0 lor
#add_dispersion_lorentz: 2 3 1e9 1e8 1.5 3e9 5e8 lor
#material: 2 0.001 1 0 dru
#add_dispersion_drude: 1 1e10 1e9 dru
#material: 8 0.01 1 0 wet
#add_dispersion_debye: 1 5 1e-10 wet
#material_list: lor wet ml
#fractal_box: 0 0 0 0.080 0.020 0.002 1.5 1 1 1 2 ml fb 3
#box: 0 0.020 0 0.080 0.034 0.002 lor
#cylinder: 0.040 0.042 0 0.040 0.042 0.002 0.006 dru
""", {}, 1),
    "material_range+add_surface_water": (HEAD + SRC + RXS + """#material_range: 2 6 0 0.01 1 1 0 0 rr
#fractal_box: 0 0 0 0.080 0.040 0.002 1.5 1 1 1 5 rr fb 3
#add_surface_roughness: 0 0.040 0 0.080 0.040 0.002 1.5 1 1 0.036 0.046 fb 7
#add_surface_water: 0 0.040 0 0.080 0.040 0.002 0.044 fb
""", {}, 1),
    "voltage_source+magnetic_dipole+excitation_file": (HEAD + RXS + """#material: 4 0 1 0 mat
#box: 0 0 0 0.080 0.030 0.002 mat
#voltage_source: z 0.020 0.060 0 50 pulse
#voltage_source: z 0.030 0.028 0 0 pulse
#magnetic_dipole: x 0.036 0.066 0 pulse
#magnetic_dipole: y 0.050 0.040 0 pulse
#excitation_file: plain.txt
#excitation_file: timed.txt linear 0
#hertzian_dipole: z 0.020 0.040 0 shaped
#hertzian_dipole: z 0.060 0.036 0 timed
#src_steps: 0.004 0 0
#rx_steps: 0.002 0 0
""", _excitation_files(), 2),
    "time_step_stability_factor+pml_cfs": (HEAD + SRC + RXS + """#time_step_stability_factor: 0.7
#pml_cfs: linear forward 0 0.05 quadratic forward 1 5 quartic forward 0 None
#material: 5 0 1 0 mat
#box: 0 0 0 0.080 0.040 0.002 mat
""", {}, 1),
    "study+pml_formulation": (HEAD + SRC + RXS + """#pml_formulation: MRIPML
#pml_cfs: constant forward 0 0 constant forward 1 1 quartic forward 0 None
#material: 5 0 1 0 mat
#box: 0 0 0 0.080 0.040 0.002 mat
#study: gpr traces.csv
""", {"traces.csv": STUDY_CSV}, 2),
}

DRIVER = ("import sys, gprMax\n"
          "for arg in sys.argv[1:]:\n"
          "    p, n = arg.split('::')\n"
          "    gprMax.run(inputfile=p, n=int(n), log_level=50, allow_underresolved=True)\n")


@pytest.fixture(scope="module")
def oracle(tmp_path_factory):
    """gprMax 4.0.1's receiver outputs of every model: {name: (runs, receivers, 3, steps)}."""
    pytest.importorskip("gprMax")
    h5py = pytest.importorskip("h5py")
    root = tmp_path_factory.mktemp("gprmax401")
    paths, args = [], []
    for name, (text, files, runs) in MODELS.items():
        stem = name.split("+")[0]
        d = root / stem
        d.mkdir()
        (d / f"{stem}.in").write_text(text)
        for fname, body in files.items():
            (d / fname).write_text(body)
        paths.append(d / f"{stem}.in")
        args.append(f"{d / stem}.in::{1 if '#study' in text else runs}")  # a study sets its runs
    # one OpenMP thread per process: two processes share the 2 cores, and gprMax's spinning
    # threads would otherwise slow each run several-fold on a busy machine
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", DRIVER, *args[k::2]], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for k in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err.decode()[-2000:]
    out = {}
    for name, path in zip(MODELS, paths):
        runs = MODELS[name][2]
        files = [path.with_suffix(".h5")] if runs == 1 else [
            path.parent / f"{path.stem}{k}.h5" for k in range(1, runs + 1)]
        per_run = []
        for f in files:
            with h5py.File(f) as h:
                per_run.append([[h[f"rxs/rx{r + 1}/{c}"][:] for c in ("Ez", "Hx", "Hy")]
                                for r in range(int(h.attrs["nrx"]))])
        out[name] = (np.array(per_run), path)
    return out


def _ours(path: Path, runs: int = 1) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = read_model(path)
        res = simulate(m, n_traces=1 if m.trace_positions else runs)
    n_rx = res.n_receivers
    stack = np.stack([res.traces, res.hx, res.hy], axis=1)  # (rows, 3, steps)
    return stack.reshape(-1, n_rx, 3, res.iterations)


@pytest.mark.parametrize("name", list(MODELS))
def test_same_fields_as_gprmax(oracle, name):
    ref, path = oracle[name]
    ours = _ours(path, MODELS[name][2])
    assert ours.shape == ref.shape, (ours.shape, ref.shape)
    for c, comp in enumerate(("Ez", "Hx", "Hy")):
        for r in range(ref.shape[1]):
            expected = ref[:, r, c]
            peak = np.abs(expected).max()
            if peak == 0:  # e.g. a study case whose source is off: both must be silent
                assert np.abs(ours[:, r, c]).max() == 0, (name, comp, r)
                continue
            err = np.abs(ours[:, r, c] - expected).max() / peak
            assert err < BAR, f"{name} rx{r + 1} {comp}: max |diff| = {err:.2e} of peak"


# --------------------------------------------------------------------------- bad input (no oracle)

SMALL = """#domain: 0.100 0.080 0.002
#dx_dy_dz: 0.002 0.002 0.002
#time_window: 3e-9
#material: 4 0 1 0 other
#waveform: ricker 1 1e9 w
"""  # lines 1-5; the command under test is line 6
FRACTAL = ("#fractal_box: 0 0 0 0.1 0.04 0.002 1.5 1 1 1 1 other fb 3\n"
           "#add_surface_roughness: 0 0.04 0 0.1 0.04 0.002 1.5 1 1 0.036 0.046 fb 7\n")

BAD = [
    # geometry
    ("#triangle: 0.01 0.01 0 0.05 0.01 0 0.03 0.05 0 0.002", ["expected 11 or 12 values"]),
    ("#triangle: 0.01 0.01 0 0.05 0.01 0 0.03 x 0 0.002 other", ["y3: expected a number, got 'x'"]),
    ("#triangle: 0.01 0.01 0 0.05 0.01 0 0.03 0.05 0 inf other", ["must be finite", "refuses 'inf'"]),
    ("#triangle: 0.01 0.01 0 0.05 0.01 0 0.03 0.05 0 0.002 nope", ["unknown material 'nope'"]),
    ("#triangle: 0.01 0.01 0 0.05 0.01 0 0.03 0.5 0 0.002 other", ["apex 3 is outside the domain"]),
    ("#triangle: 0.01 0.01 0 0.05 0.01 0.002 0.03 0.05 0 0.002 other", ["must lie in the x-y plane"]),
    ("#cylindrical_sector: x 0.05 0.04 0 0.002 0.01 0 90 other", ["axis must be z"]),
    ("#cylindrical_sector: z 0.05 0.04 0 0.002 0.01 0 400 other", ["the sweep lie in (0, 360]"]),
    ("#cylindrical_sector: z 0.05 0.04 0 0.002 0.01 -10 90 other", ["start angle must be zero or positive"]),
    ("#cylindrical_sector: z 0.05 0.04 0 0.002 -0.01 0 90 other", ["radius must be positive"]),
    ("#cylindrical_sector: z 0.05 0.04 0 0.002 0.01 0 90", ["expected 9 or 10 values"]),
    ("#edge: 0.05 0.04 0 0.05 0.04 0.002 nope", ["unknown material 'nope'"]),
    ("#edge: 0.05 0.04 0 0.05 0.04", ["expected 7 values"]),
    ("#edge: 0.05 0.4 0 0.05 0.4 0.002 pec", ["edge start is outside the domain"]),
    ("#plate: 0.01 0.04 0 0.05 0.04 0.002 nope", ["unknown material 'nope'"]),
    ("#plate: 0.01 0.01 0 0.05 0.05 0.002 pec", ["flat in exactly one of x or y"]),
    ("#add_surface_water: 0 0.04 0 0.1 0.04 0.002 0.044", ["expected 8 values"]),
    ("#add_surface_water: 0 0.04 0 0.1 0.04 0.002 deep fb", ["water depth: expected a number"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.046 0.052 5", ["expected 11 or 12 values"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.046 tall 5 fb", ["upper height limit: expected a number"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.046 0.052 many fb", ["number of blades: expected an integer"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.046 0.052 5 fb x", ["seed: expected an integer"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.046 0.052 5 lawn", ["no fractal box with id 'lawn'",
                                                                      "fractal boxes: fb"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 -1 0.046 0.052 5 fb", ["fractal dimension must be zero or positive"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.052 0.046 5 fb", ["lower height limit 0.052 m must lie below"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.046 0.2 5 fb", ["upper height limit 0.2 m lies outside"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.03 0.052 5 fb", ["lies below the grass surface"]),
    ("#add_grass: 0 0.04 0 0.1 0.04 0.002 1.5 0.046 0.052 -3 fb", ["number of blades must lie in [0"]),
    ("#add_grass: 0 0.03 0 0.1 0.03 0.002 1.5 0.046 0.052 5 fb", ["outer face of fractal box 'fb'"]),
    ("#add_grass: 0 0 0 0.1 0 0.002 1.5 0.046 0.052 5 fb", ["positive axis direction", "y- face"]),
    ("#add_grass: 0 0 0.002 0.1 0.04 0.002 1.5 0.046 0.052 5 fb", ["grass must span the one cell in z"]),
    ("#add_grass: 0 0.04 0 0.12 0.04 0.002 1.5 0.046 0.052 5 fb", ["grass surface end is outside"]),
    ("#add_grass: 0.1 0 0 0.1 0.08 0.002 1.5 0.11 0.12 5 fb", ["extends beyond fractal box 'fb' in y"]),
    # materials
    ("#add_dispersion_lorentz: 1 3 1e9 other", ["expected a positive number of poles"]),
    ("#add_dispersion_lorentz: 1 3 1e9 1e8 nope", ["unknown material 'nope'"]),
    ("#add_dispersion_lorentz: 1 3 1e9 1e10 other", ["must be below 2 pi omega"]),
    ("#add_dispersion_lorentz: one 3 1e9 1e8 other", ["number of poles: expected an integer"]),
    ("#add_dispersion_drude: 1 1e10 x other", ["pole 1 value 2: expected a number, got 'x'"]),
    ("#add_dispersion_drude: 1 1e10 -1 other", ["omega_p and gamma must be positive"]),
    ("#add_dispersion_drude: 1 1e10 1e9 pec", ["cannot add dispersion to the built-in material"]),
    ("#material_range: 2 6 0 0 1 1 0 id", ["expected 9 values"]),
    ("#material_range: 2 6 0 0 2 2 0 0 id", ["magnetic materials are not supported"]),
    ("#material_range: 0.5 6 0 0 1 1 0 0 id", ["relative permittivity must lie in [1, 1e+06]"]),
    ("#material_list: other", ["at least one material name and an id"]),
    ("#material_list: other nope lst", ["unknown material 'nope'"]),
    # sources and receivers
    ("#magnetic_dipole: z 0.05 0.04 0 w", ["must be x- or y-polarised"]),
    ("#magnetic_dipole: x 0.05 0.04 0 nope", ["waveform 'nope' is not defined"]),
    ("#magnetic_dipole: x 0.05 0.4 0 w", ["source is outside the domain"]),
    ("#magnetic_dipole: x 0.05 0.04 w", ["expected 5 or 7 values"]),
    ("#voltage_source: z 0.05 0.04 0 -5 w", ["resistance must be zero"]),
    ("#voltage_source: z 0.05 0.04 0 fifty w", ["resistance: expected a number"]),
    ("#voltage_source: z 0.5 0.04 0 50 w", ["source is outside the domain"]),
    ("#voltage_source: z 0.05 0.04 0 50 nope", ["waveform 'nope' is not defined"]),
    ("#voltage_source: z 0.05 0.04 0 50 w 1e-9 2e-9", ["start/stop times are not supported"]),
    ("#rx_array: 0.01 0.01 0 0.05 0.05 0 0.002 0.002", ["expected 9 values"]),
    ("#rx_array: 0.01 0.01 0 0.05 0.5 0 0.002 0.002 0", ["receiver array upper corner is outside"]),
    ("#rx_array: 0.05 0.01 0 0.01 0.05 0 0.002 0.002 0", ["lower x coordinate is above the upper"]),
    ("#rx_array: 0.01 0.01 0 0.05 0.05 0 0.0001 0.002 0", ["x step must be 0 or at least one cell"]),
    ("#excitation_file: missing.txt", ["excitation file", "missing.txt' not found"]),
    ("#excitation_file: a.txt linear", ["expected 1 or 3 values"]),
    ("#excitation_file: a.txt wobbly 0", ["unknown interpolation kind 'wobbly'"]),
    # numerics
    ("#time_step_stability_factor: 1.5", ["must lie in (0, 1]"]),
    ("#time_step_stability_factor: fast", ["expected a number, got 'fast'"]),
    ("#pml_formulation: UPML", ["must be HORIPML or MRIPML"]),
    ("#pml_cfs: constant forward 0 0 constant forward 1 1 quartic forward 0", ["expected 12 values"]),
    ("#pml_cfs: wavy forward 0 0 constant forward 1 1 quartic forward 0 None", ["alpha scaling must be"]),
    ("#pml_cfs: constant sideways 0 0 constant forward 1 1 quartic forward 0 None", ["alpha direction"]),
    ("#pml_cfs: constant forward 0 0 constant forward 0.5 1 quartic forward 0 None", ["minimum of kappa"]),
    ("#study: port ports.csv", ["only GPR acquisition studies"]),
    ("#study: gpr missing.csv", ["study file", "missing.csv' not found"]),
]


def _expect(tmp_path, text: str, lineno: int, words) -> str:
    p = tmp_path / "m.in"
    p.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ModelError) as info:
            read_model(p)
    msg = str(info.value)
    assert "\n" not in msg
    assert f"{p}:{lineno}:" in msg, msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


@pytest.mark.parametrize("cmd, words", BAD, ids=[c for c, _ in BAD])
def test_bad_input_is_one_clear_error(tmp_path, cmd, words):
    extra = ("#hertzian_dipole: z 0.05 0.06 0 w\n#rx: 0.07 0.06 0\n" + FRACTAL
             if cmd.startswith("#add_surface_water") else
             "#hertzian_dipole: z 0.05 0.06 0 w\n#rx: 0.07 0.06 0\n" + FRACTAL.splitlines()[0] + "\n"
             if cmd.startswith("#add_grass") else
             "#hertzian_dipole: z 0.05 0.06 0 w\n#rx: 0.07 0.06 0\n")
    _expect(tmp_path, SMALL + cmd + "\n" + extra, 6, words)


@pytest.mark.parametrize("body, words", [
    ("", ["needs a header row of names and at least one row"]),
    ("pulse\n", ["needs a header row"]),
    ("pulse\n1\n2 3\n", ["line 3: 2 values for 1 columns"]),
    ("pulse\n1\nx\n", ["line 3: expected numbers, got 'x'"]),
    ("pulse\n1\nnan\n", ["line 3: values must be finite"]),
    ("time pulse\n0 1\n0 2\n", ["the time column must increase"]),
    ("w\n1\n", ["waveform 'w' is defined more than once"]),
])
def test_bad_excitation_file(tmp_path, body, words):
    (tmp_path / "a.txt").write_text(body)
    _expect(tmp_path, SMALL + "#excitation_file: a.txt\n#hertzian_dipole: z 0.05 0.06 0 pulse\n"
            "#rx: 0.07 0.06 0\n", 6, words)


@pytest.mark.parametrize("body, words", [
    ("", ["has no cases"]),
    ("case,x\n1,2\n", ["needs the columns case_id,object_id,x_m,y_m,z_m"]),
    ("case_id,object_id,x_m,y_m,z_m\na,tx_9,0.05,0.06,0\n", ["m.csv:2", "unknown object 'tx_9'"]),
    ("case_id,object_id,x_m,y_m,z_m\na,rx_1,0.05,far,0\n", ["x_m, y_m and z_m must be numbers"]),
    ("case_id,object_id,x_m,y_m,z_m\na,rx_1,0.05,0.06,inf\n", ["positions must be finite"]),
    ("case_id,object_id,x_m,y_m,z_m\na,rx_1,0.05,0.9,0\n", ["study position is outside the domain"]),
])
def test_bad_study_file(tmp_path, body, words):
    (tmp_path / "m.csv").write_text(body)
    _expect(tmp_path, SMALL + "#study: gpr m.csv\n#hertzian_dipole: z 0.05 0.06 0 w\n"
            "#rx: 0.07 0.06 0\n", 6, words)


def test_excitation_file_beyond_its_times_is_a_model_error(tmp_path):
    (tmp_path / "a.txt").write_text("time pulse\n0 0\n1e-10 1\n")
    p = tmp_path / "m.in"
    p.write_text(SMALL + "#excitation_file: a.txt\n#hertzian_dipole: z 0.05 0.06 0 pulse\n"
                 "#rx: 0.07 0.06 0\n")
    with pytest.raises(ModelError, match="the file's times must cover the time window"):
        simulate(read_model(p))


@pytest.mark.parametrize("cmd, words", [
    ("#transmission_line: z 0.05 0.04 0 50 w", ["refuses it in 2-D", "#voltage_source"]),
    ("#eigenmode_port: 1 0.02 0.005 0 0.02 0.075 inf + 1,2 auto", ["eigenmode (waveguide) ports"]),
    ("#geometry_objects_read: 0 0 0 a.h5 m.txt", ["HDF5"]),
    ("#material_from_database: water", ["material database"]),
    ("#plane_wave_angles: 0 0 0 1 1 1 0 0 0 w", ["plane-wave (TFSF)"]),
    ("#sphere: 0.05 0.04 0 0.01 pec", ["3-D solid"]),
])
def test_refused_commands_name_line_and_reason(tmp_path, cmd, words):
    name = cmd.split(":")[0]
    _expect(tmp_path, SMALL + cmd + "\n", 6, [f"'{name}' is not supported: "] + words)


def test_zero_thickness_triangle_is_skipped_with_a_warning(tmp_path):
    p = tmp_path / "m.in"
    p.write_text(SMALL + "#triangle: 0.01 0.01 0 0.05 0.01 0 0.03 0.05 0 0 pec\n"
                 "#hertzian_dipole: z 0.05 0.06 0 w\n#rx: 0.07 0.06 0\n")
    with pytest.warns(ModelFileWarning, match="zero-thickness triangle"):
        m = read_model(p)
    assert m.geometry == [] and m.classic


# --------------------------------------------------------------------------- shipped examples

def _examples() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("gprMax")
    if spec is None or spec.origin is None:
        pytest.skip("gprMax (its shipped examples) is not installed")
    root = Path(spec.origin).parent / "_examples"
    if not root.is_dir():
        pytest.skip("this gprMax has no _examples folder")
    return root


GPR_2D = ["gpr/basic/cylinder_Ascan_2D.in", "gpr/basic/cylinder_Bscan_2D.in",
          "gpr/basic/cylinder_Bscan_2D_study.in"]
WAVEGUIDES_2D = ["features/eigenmode_ports/example_1_straight_waveguide/straight_waveguide.in",
                 "features/eigenmode_ports/example_2_curved_waveguide/curved_waveguide.in"]


@pytest.mark.parametrize("rel", GPR_2D)
def test_shipped_2d_gpr_examples_read_unchanged(rel):
    path = _examples() / rel
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelFileWarning)
        m = read_model(path)
    assert m.shape == (120, 105) and len(m.sources) == 1 and len(m.receivers) == 1
    assert m.classic == (not rel.endswith("study.in"))  # the batched engines run the other two
    if rel.endswith("study.in"):
        assert len(m.trace_positions) == 60
        assert m.trace_positions[59] == (((0.158, 0.170),), ((0.198, 0.170),))


@pytest.mark.parametrize("rel", WAVEGUIDES_2D)
def test_shipped_2d_waveguide_examples_are_refused(rel):
    path = _examples() / rel
    with pytest.raises(ModelError, match=r"\.in:\d+: '#eigenmode_\w+' is not supported: eigenmode"):
        read_model(path)


def _shortened_study(tmp_path: Path, cases: int) -> Path:
    src = _examples() / "gpr/basic"
    text = (src / "cylinder_Bscan_2D_study.in").read_text().replace("#time_window: 3e-9",
                                                                    "#time_window: 1.2e-9")
    csv_lines = (src / "cylinder_Bscan_2D_study.csv").read_text().splitlines()
    (tmp_path / "cylinder_Bscan_2D_study.csv").write_text("\n".join(csv_lines[:1 + 2 * cases]) + "\n")
    p = tmp_path / "study.in"
    p.write_text(text)
    return p


def test_shipped_study_matches_the_shipped_bscan(tmp_path):
    """The study example's first three traces (shortened to 1.2 ns) through the extended
    solver equal the B-scan example's first three (src/rx steps) through the batched engine."""
    study = _shortened_study(tmp_path, 3)
    bscan = tmp_path / "bscan.in"
    bscan.write_text((_examples() / "gpr/basic/cylinder_Bscan_2D.in").read_text().replace(
        "#time_window: 3e-9", "#time_window: 1.2e-9"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = simulate(read_model(study))
        b = simulate(read_model(bscan), n_traces=3)
    assert a.traces.shape == b.traces.shape == (3, iteration_count(1.2e-9))
    assert np.allclose(a.rx_positions, b.rx_positions) and np.allclose(a.src_positions, b.src_positions)
    err = np.abs(a.traces - b.traces).max() / np.abs(b.traces).max()
    assert err < 1e-5, err


def iteration_count(seconds: float) -> int:
    from pipelines.physics.grid import cfl_time_step, iteration_count as count

    return count(seconds, cfl_time_step(0.002, 0.002))


@pytest.mark.slow
def test_shipped_study_example_full_against_gprmax(tmp_path):
    """The whole study example (60 traces, 3 ns) by gprMax 4.0.1 and by acgpr (and the
    B-scan example, the same positions by steps, through the batched engine)."""
    pytest.importorskip("gprMax")
    h5py = pytest.importorskip("h5py")
    src = _examples() / "gpr/basic"
    for name in ("cylinder_Bscan_2D_study.in", "cylinder_Bscan_2D_study.csv"):
        (tmp_path / name).write_text((src / name).read_text())
    path = tmp_path / "cylinder_Bscan_2D_study.in"
    subprocess.run([sys.executable, "-m", "gprMax", path.name], cwd=tmp_path, check=True,
                   capture_output=True, timeout=3000, env={**os.environ, "OMP_NUM_THREADS": "2"})
    ref = []
    for k in range(1, 61):
        with h5py.File(tmp_path / f"cylinder_Bscan_2D_study{k}.h5") as f:
            ref.append(f["rxs/rx1/Ez"][:])
    ref = np.array(ref)
    ours = simulate(read_model(path)).traces
    err = np.abs(ours - ref).max() / np.abs(ref).max()
    # the B-scan example puts the antennas at the same 60 positions by src/rx steps: the
    # batched engine's B-scan against the same gprMax traces
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelFileWarning)
        bscan = simulate(read_model(src / "cylinder_Bscan_2D.in"), n_traces=60).traces
    err_bscan = np.abs(bscan - ref).max() / np.abs(ref).max()
    print(f"study example: {err:.2e} of peak; B-scan example: {err_bscan:.2e} of peak")
    assert err < BAR and err_bscan < BAR, (err, err_bscan)


# --------------------------------------------------------------------------- the CLI

ARRAY_MODEL = SMALL + "#hertzian_dipole: z 0.04 0.05 0 w\n#rx_array: 0.06 0.05 0 0.066 0.05 0 0.002 0 0\n"


def test_cli_writes_every_receiver_of_an_array(tmp_path):
    from cli import run_cli

    p = tmp_path / "array.in"
    p.write_text(ARRAY_MODEL.replace("#time_window: 3e-9", "#time_window: 1e-9"))
    r = run_cli("simulate", str(p), "-n", "2")
    assert r.returncode == 0, r.stderr
    assert "2 trace(s) x 4 receivers x 213 iterations" in r.stdout
    with np.load(p.with_suffix(".npz")) as f:
        assert f["traces"].shape == (8, 213) and int(f["n_receivers"]) == 4
        np.testing.assert_allclose(f["rx_positions"][:4, 0], [0.060, 0.062, 0.064, 0.066])
        np.testing.assert_allclose(f["rx_positions"][4:, 0], [0.060, 0.062, 0.064, 0.066])
        # the source moves by no step here, so both traces are the same
        np.testing.assert_array_equal(f["traces"][:4], f["traces"][4:])


def test_extended_model_refuses_the_native_backend(tmp_path):
    from cli import run_cli

    p = tmp_path / "array.in"
    p.write_text(ARRAY_MODEL)
    r = run_cli("simulate", str(p), "--backend", "native")
    assert r.returncode != 0
    assert "only acgpr's extended CPU solver" in r.stderr and str(p) in r.stderr


def test_second_pml_cfs_term_is_refused_on_its_line(tmp_path):
    term = "#pml_cfs: constant forward 0 0 constant forward 1 1 quartic forward 0 None\n"
    _expect(tmp_path, SMALL + term + term, 7, ["second-order PML", "the first is on line 6"])


def test_mripml_with_a_custom_cfs_term_is_refused(tmp_path):
    _expect(tmp_path, SMALL + "#pml_formulation: MRIPML\n"
            "#pml_cfs: linear forward 0 0.05 constant forward 1 1 quartic forward 0 None\n", 7,
            ["MRIPML with a non-default #pml_cfs term"])


def test_study_sets_the_trace_count(tmp_path):
    (tmp_path / "t.csv").write_text(STUDY_CSV)
    p = tmp_path / "m.in"
    p.write_text(HEAD + SRC + RXS + "#study: gpr t.csv\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = read_model(p)
        assert simulate(m).traces.shape == (2 * 2, 213)  # 2 cases x 2 receivers
        with pytest.raises(ModelError, match="its #study defines 2 traces; -n must be 1 or 2, got 5"):
            simulate(m, n_traces=5)


# --------------------------------------------------------------------------- #add_grass against gprMax
# gprMax 4.0.1 places blades by its own random draws, which acgpr does not reproduce
# (docs/gprmax_commands.md, "#add_grass"); so its soil and its grass material are compared
# exactly, its blades by their statistics over seeds and by the energy they scatter.

GRASS_HEAD = """#domain_mode: TM
#domain: {w} {h} inf
#dx_dy_dz: 0.002 0.002 0.002
#time_window: 1.5e-9
#pml_cells: 10 10 0 10 10 0
#waveform: ricker 1 2e9 pulse
"""
#: soil of a 5-bin material range under grass: the box's field must be cell for cell gprMax's
GRASS_SOIL = GRASS_HEAD.format(w=0.080, h=0.080) + """#material_range: 2 6 0 0.01 1 1 0 0 rr
#fractal_box: 0 0 0 0.060 0.040 0.002 1.5 1 1 1 5 rr fb 3
#add_grass: 0 0.040 0 0.060 0.040 0.002 1.5 0.050 0.060 10 fb 5
#geometry_view: 0 0 0 0.080 0.080 0.002 0.002 0.002 0.002 geo n
"""
#: 50 blades on 200 columns, tips 0.050 .. 0.060 m (cells 25 .. 29), seeds 0 .. 23
GRASS_SEEDS = 24
GRASS_STATS = GRASS_HEAD.format(w=0.400, h=0.080) + """#material: 4 0 1 0 mat
#fractal_box: 0 0 0 0.400 0.040 0.002 1.5 1 1 1 1 mat fb 3
#add_grass: 0 0.040 0 0.400 0.040 0.002 1.5 0.050 0.060 50 fb {seed}
#geometry_view: 0 0 0 0.400 0.080 0.002 0.002 0.002 0.002 geo n
"""
#: a trace over 15 blades on a lossy half-space, and the same half-space bare
GRASS_TRACES = 8
GRASS_TRACE = GRASS_HEAD.format(w=0.080, h=0.100) + """#hertzian_dipole: z 0.024 0.068 0 pulse
#rx: 0.056 0.068 0
#material: 6 0.005 1 0 mat
{body}"""
GRASS_BODY = ("#fractal_box: 0 0 0 0.080 0.040 0.002 1.5 1 1 1 1 mat fb 3\n"
              "#add_grass: 0 0.040 0 0.080 0.040 0.002 1.5 0.044 0.056 15 fb {seed}\n")
BARE_BODY = "#box: 0 0 0 0.080 0.040 0.002 mat n\n"

GRASS_DRIVER = ("import sys, gprMax\n"
                "for arg in sys.argv[1:]:\n"
                "    p, geo = arg.split('::')\n"
                "    gprMax.run(inputfile=p, geometry_only=geo == '1', log_level=50)\n")


def _grass_cells(path: Path) -> tuple[np.ndarray, list[str]]:
    from pipelines.physics.grid import rasterise
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cells = rasterise(read_model(path))
    return cells.material, [m.name for m in cells.materials]


@pytest.fixture(scope="module")
def grass_oracle(tmp_path_factory):
    """gprMax 4.0.1's geometry views and traces of the grass models (one process)."""
    pytest.importorskip("gprMax")
    h5py = pytest.importorskip("h5py")
    root = tmp_path_factory.mktemp("grass401")
    jobs = {"soil": (GRASS_SOIL, "1")}
    jobs.update({f"stats{s}": (GRASS_STATS.format(seed=s), "1") for s in range(GRASS_SEEDS)})
    jobs.update({f"trace{s}": (GRASS_TRACE.format(body=GRASS_BODY.format(seed=s)), "0")
                 for s in range(1, GRASS_TRACES + 1)})
    jobs["bare"] = (GRASS_TRACE.format(body=BARE_BODY), "0")
    args = []
    for name, (text, geo) in jobs.items():
        (root / name).mkdir()
        (root / name / "m.in").write_text(text)
        args.append(f"{root / name / 'm.in'}::{geo}")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", GRASS_DRIVER, *args], env=env, timeout=600,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    out = {}
    for name, (_, geo) in jobs.items():
        if geo == "1":
            with h5py.File(root / name / "geo.vtkhdf") as h:
                ids = [x.decode() if isinstance(x, bytes) else x
                       for x in h["VTKHDF/FieldData/material_ids"][:]]
                out[name] = (h["VTKHDF/CellData/Material"][0].T, ids, root / name / "m.in")
        else:
            with h5py.File(root / name / "m.h5") as h:
                out[name] = (h["rxs/rx1/Ez"][:], root / name / "m.in")
    return out


def test_grass_soil_and_material_are_gprmax_s(grass_oracle):
    """The soil under grass is drawn over the box widened to the upper height limit, as for
    a rough surface: outside the blades every cell of the view is gprMax's (the field drawn
    over the box alone matches 28 % of them)."""
    ref, ids, path = grass_oracle["soil"]
    ours, names = _grass_cells(path)
    g_ref, g_ours = ref == ids.index("grass"), ours == names.index("grass")
    soil = ~g_ref & ~g_ours
    ref_names = np.array(ids)[ref[soil]]
    ours_names = np.array(names)[ours[soil]]
    # gprMax names a range's materials by their values, acgpr by bin: compare by bin order
    order = {n: k for k, n in enumerate(sorted(set(ref_names), key=lambda n: ids.index(n)))}
    mine = {n: k for k, n in enumerate(sorted(set(ours_names), key=lambda n: names.index(n)))}
    assert [order[n] for n in ref_names] == [mine[n] for n in ours_names]
    from pipelines.physics.model_io.builder import GRASS
    assert (GRASS.eps_r, GRASS.eps_r + GRASS.poles[0].delta_eps, GRASS.poles[0].tau) == \
        pytest.approx((12.7174, 18.5087, 1.0793e-11))
    # blades stand on the box's top (row 20) and below the upper limit (row 30)
    assert g_ours[:, 30:].sum() == 0 and g_ours[:, 20].sum() > 0


def test_grass_blade_statistics_match_gprmax(grass_oracle):
    """Fraction of grass cells per row over 24 seeds (blades 50 on 200 columns).

    Why 0.03: gprMax against itself on two halves of 20 seeds differs by up to 0.009 and
    acgpr against gprMax on 40 seeds by 0.012 (the rows hold ~0.22 of the columns);
    leaving out the roots moves row 19 by 0.11, tips reaching the upper limit move row 29
    (cell 30) by 0.04; the bar sits between."""
    ref = np.mean([grass_oracle[f"stats{s}"][0] == grass_oracle[f"stats{s}"][1].index("grass")
                   for s in range(GRASS_SEEDS)], axis=(0, 1))
    ours = []
    for s in range(GRASS_SEEDS):
        m, names = _grass_cells(grass_oracle[f"stats{s}"][2])
        ours.append(m == names.index("grass"))
    ours = np.mean(ours, axis=(0, 1))
    diff = np.abs(ours - ref).max()
    assert diff < 0.03, f"max |row fraction difference| = {diff:.3f}\n{ref.round(3)}\n{ours.round(3)}"


def test_grass_scatters_the_energy_gprmax_s_does(grass_oracle):
    """The bare half-space's trace is gprMax's to 3e-6 of its peak; the grass adds a
    scattered part whose energy ||Ez - Ez_bare|| / ||Ez_bare||, averaged over 8 seeds, is
    0.327 in gprMax (seed to seed 0.24 .. 0.41) and 0.377 in acgpr (0.34 .. 0.46).

    Why 0.3 (relative): one seed's value scatters by 17 % in gprMax, so means of 8 seeds
    differ by ~8 % by chance alone; acgpr's blades (uniform tips, no out-of-plane curve)
    measure 15 % above gprMax's. No grass would be 100 % off, the grass's eps taken as
    free space likewise; the bar catches those, not the draws."""
    bare_ref, bare_path = grass_oracle["bare"]
    bare = _ours(bare_path)[0, 0, 0]
    assert np.abs(bare - bare_ref).max() / np.abs(bare_ref).max() < BAR
    r_ref, r_ours = [], []
    for s in range(1, GRASS_TRACES + 1):
        ref, path = grass_oracle[f"trace{s}"]
        ours = _ours(path)[0, 0, 0]
        r_ref.append(np.linalg.norm(ref - bare_ref) / np.linalg.norm(bare_ref))
        r_ours.append(np.linalg.norm(ours - bare) / np.linalg.norm(bare))
    rel = abs(np.mean(r_ours) - np.mean(r_ref)) / np.mean(r_ref)
    assert rel < 0.3, f"scattered energy: acgpr {np.mean(r_ours):.3f}, gprMax {np.mean(r_ref):.3f} ({rel:.1%})"
