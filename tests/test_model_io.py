"""Tests of the model readers (pipelines.physics.model_io): gprMax .in and acgpr TOML."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipelines.physics.model import (
    Box,
    Cylinder,
    DebyePole,
    Mask,
    Material,
    MaterialMap,
    Model,
    ModelError,
    Receiver,
    Source,
    Waveform,
)
from pipelines.physics.model_io import (
    ModelFileWarning,
    parse_gprmax,
    parse_toml,
    read_model,
    write_toml,
)
from pipelines.physics.cells import round_half_down
from pipelines.physics.grid import cfl_time_step as cfl_dt
from pipelines.physics.model_io import toml_model

HEAD = """\
#domain: 0.100 0.080 0.002
#dx_dy_dz: 0.002 0.002 0.002
#time_window: 3e-9
"""  # lines 1-3 of every small test model

SOIL_MODEL = HEAD + """\
#material: 4 0 1 0 other
#soil_peplinski: 0.5 0.5 2.0 2.66 0.001 0.25 my_soil
#box: 0 0 0 0.1 0.06 0.002 other
#fractal_box: 0.010 0.004 0 0.090 0.050 0.002 1.5 1 1 1 8 my_soil my_fractal 42
#add_surface_roughness: 0.010 0.050 0 0.090 0.050 0.002 1.5 1 1 0.040 0.058 my_fractal 7
"""


def write(tmp_path, text: str, name: str = "m.in"):
    p = tmp_path / name
    p.write_text(text)
    return p


def expect_error(tmp_path, text: str, lineno: int | None, *words: str) -> str:
    """Read ``text`` as a file; assert a ModelError naming the file, line, its text, words."""
    p = write(tmp_path, text)
    with pytest.raises(ModelError) as info:
        read_model(p)
    msg = str(info.value)
    assert str(p) in msg
    if lineno is not None:
        assert f"{p}:{lineno}:" in msg
        line = text.splitlines()[lineno - 1].rstrip()
        assert f"'{line}'" in msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


# --------------------------------------------------------------------------- reference files


def test_cylinder_ascan_reference(data_dir):
    m = read_model(data_dir / "cylinder_Ascan_2D.in")
    expected = Model(
        domain=(0.24, 0.21), cell=(0.002, 0.002), time_window=3e-9,
        title="A-scan of a PEC cylinder in a dielectric half-space",
        materials={"half_space": Material("half_space", 6.0, 0.0)},
        waveforms={"pulse": Waveform("ricker", 1.0, 1.5e9, "pulse")},
        sources=[Source(0.1, 0.17, "pulse")],
        receivers=[Receiver(0.14, 0.17)],
        geometry=[Box(0.0, 0.0, 0.24, 0.17, "half_space", True),
                  Cylinder(0.12, 0.08, 0.01, "pec", True)],
    )
    assert m == expected
    assert m.shape == (120, 105)
    assert m.pml_cells == 10 and m.src_step == (0.0, 0.0) and m.rx_step == (0.0, 0.0)
    # The time step and iteration count the gprMax reference output has (README table).
    dt = cfl_dt(*m.cell)
    assert dt == pytest.approx(4.717308673499368e-12, rel=1e-15)
    assert math.ceil(m.time_window / dt) + 1 == 637


def test_free_space_reference(data_dir):
    m = read_model(data_dir / "2D_EzHxHy.in")
    expected = Model(
        domain=(0.1, 0.1), cell=(0.001, 0.001), time_window=3e-9,
        title="2-D TMz free-space propagation",
        waveforms={"pulse": Waveform("gaussiandot", 1.0, 1e9, "pulse")},
        sources=[Source(0.05, 0.05, "pulse")],
        receivers=[Receiver(0.07, 0.07)],
    )
    assert m == expected
    assert math.ceil(m.time_window / cfl_dt(*m.cell)) + 1 == 1273


# --------------------------------------------------------------------------- syntax


def test_comments_blank_and_non_command_lines_are_ignored():
    text = textwrap.dedent("""\
        ## a comment, with #box: inside
        free text that is not a command: #nothing
          #box: indented lines do not start with '#', so gprMax ignores them

        #domain: 0.1 0.1 0.001
        ##title: commented out
        #dx_dy_dz: 0.001 0.001 0.001
        #time_window: 3e-9
        #title: colons: are kept: in titles
        """)
    m = parse_gprmax(text)
    assert m.title == "colons: are kept: in titles"
    assert m.geometry == [] and m.sources == []


def test_command_order_is_free_except_geometry():
    # As in gprMax: a material, its dispersion and a waveform may follow their users.
    text = HEAD + textwrap.dedent("""\
        #box: 0 0 0 0.1 0.04 0.002 wet n
        #hertzian_dipole: z 0.05 0.06 0 w
        #add_dispersion_debye: 1 10 1e-11 wet
        #waveform: gaussiandotnorm 2 1e9 w
        #material: 5 0.01 1 0 wet
        #box: 0.02 0.02 0 0.06 0.03 0.002 free_space
        """)
    m = parse_gprmax(text)
    assert m.materials["wet"] == Material("wet", 5.0, 0.01, (DebyePole(10.0, 1e-11),))
    assert m.waveforms["w"] == Waveform("gaussiandotnorm", 2.0, 1e9, "w")
    assert m.geometry == [Box(0, 0, 0.1, 0.04, "wet", False),
                          Box(0.02, 0.02, 0.06, 0.03, "free_space", True)]


def test_optional_settings():
    text = HEAD + textwrap.dedent("""\
        #pml_cells: 8 8 0 8 8 0
        #src_steps: 0.002 0 0
        #rx_steps: 0.004 0.002 0
        #material: 3 inf 1 0 metal
        #waveform: ricker 1 1e9 w
        #hertzian_dipole: Z 0.01 0.01 0 w 0 5e-9
        #rx: 0.02 0.02 0 myrx Ez Hx
        #cylinder: 0.05 0.04 0.002 0.05 0.04 0 0.01 metal n
        #add_dispersion_debye: 2 1 1e-10 2 1e-9 metal2
        #material: 6 0 1 0 metal2
        """)
    m = parse_gprmax(text)
    assert m.pml_cells == 8
    assert m.src_step == (0.002, 0.0) and m.rx_step == (0.004, 0.002)
    assert m.materials["metal"] == Material("metal", pec=True)  # sigma = inf is PEC in gprMax
    assert m.materials["metal2"].poles == (DebyePole(1.0, 1e-10), DebyePole(2.0, 1e-9))
    assert m.sources == [Source(0.01, 0.01, "w")]
    assert m.receivers == [Receiver(0.02, 0.02)]
    assert m.geometry == [Cylinder(0.05, 0.04, 0.01, "metal", False)]


def test_time_window_in_iterations():
    text = HEAD.replace("#time_window: 3e-9", "#time_window: 637")
    m = parse_gprmax(text)
    dt = cfl_dt(0.002, 0.002)
    assert m.time_window == pytest.approx(636 * dt, rel=1e-12)
    assert math.ceil(m.time_window / dt) + 1 == 637
    for n in (2, 3, 1000, 12345):
        t = parse_gprmax(HEAD.replace("3e-9", str(n))).time_window
        assert math.ceil(t / dt) + 1 == n
    # "637.0" is a float: seconds, as gprMax reads it (and 637 s is 1.35e14 iterations,
    # beyond the 1e9 allowed); "6.37e-9" is seconds too
    with pytest.raises(ModelError, match=r"time window 637 s is 1.35e\+14 time steps.*at most 1,000,000,000"):
        parse_gprmax(HEAD.replace("3e-9", "637.0"))
    assert parse_gprmax(HEAD.replace("3e-9", "6.37e-9")).time_window == 6.37e-9


def test_rounding_is_half_towards_zero():
    assert [round_half_down(v) for v in (2.5, 3.5, 2.5000001, -0.5, -1.5, -1.6, 0.49)] == \
        [2, 3, 3, 0, -1, -2, 0]
    head = "#domain: 1 1 0.25\n#dx_dy_dz: 0.25 0.25 0.25\n#time_window: 1e-8\n#waveform: ricker 1 1e8 w\n"
    # 1.125 m is cell 4.5 -> 4 = n: inside; -0.125 m is cell -0.5 -> 0: inside.
    m = parse_gprmax(head + "#rx: 1.125 -0.125 0\n#pml_cells: 1\n")
    assert m.receivers == [Receiver(1.125, -0.125)]
    with pytest.raises(ModelError, match="outside the domain"):
        parse_gprmax(head + "#rx: 1.13 0 0\n#pml_cells: 1\n")


# --------------------------------------------------------------------------- errors, by line


@pytest.mark.parametrize(
    "extra, words",
    [
        ("#box: 0 0 0 1 half_space", ["#box", "expected 7 or 8 values, got 5"]),
        ("#box: 0 0 0 0.1 abc 0.002 other", ["expected a number, got 'abc'"]),
        ("#box: 0 0 0 0.1 0.05 0.002 mud", ["unknown material 'mud'", "known: ", "other", "pec"]),
        ("#box: 0 0 0 0.2 0.05 0.002 other", ["box upper corner is outside the domain", "x = 0.2"]),
        ("#box: 0.05 0 0 0.05 0.05 0.002 other", ["no cells in x"]),
        ("#box: 0 0 0 0.1 0.05 0 other", ["must span the one cell in z"]),
        ("#box: 0 0 0 0.1 0.05 0.002 other maybe", ["expected 'y' or 'n'"]),
        ("#cylinder: 0.05 0.04 0 0.06 0.04 0.002 0.01 other", ["must run along z"]),
        ("#cylinder: 0.15 0.04 0 0.15 0.04 0.002 0.01 other", ["cylinder centre is outside the domain"]),
        ("#cylinder: 0.05 0.04 0 0.05 0.04 0.002 -0.01 other", ["radius must be positive"]),
        ("#cylinder: 0.05 0.04 0 0.05 0.04 0.002 0.01 pvc", ["unknown material 'pvc'"]),
        ("#material: 4 0 2 0 magnetite", ["magnetic materials are not supported"]),
        ("#material: 4 0 1 0.5 lossy_h", ["magnetic materials are not supported"]),
        ("#material: 0.5 0 1 0 thin", ["relative permittivity must be 1 or more"]),
        ("#material: 4 -1 1 0 neg", ["conductivity must be zero or positive"]),
        ("#material: 4 0 1 0 other", ["'other' is defined more than once"]),
        ("#material: 4 0 1 0 pec", ["built in"]),
        ("#material: 4 0 1 other", ["expected 5 values"]),
        ("#add_dispersion_debye: 1 2 1e-9 clay", ["unknown material 'clay'"]),
        ("#add_dispersion_debye: 2 2 1e-9 other", ["positive number of poles"]),
        ("#add_dispersion_debye: 1 2 -1e-9 other", ["tau must be finite and positive"]),
        ("#add_dispersion_debye: one 2 1e-9 other", ["expected an integer, got 'one'"]),
        ("#waveform: sine 1 1e9 w2", ["unsupported waveform kind 'sine'", "ricker"]),
        ("#waveform: ricker 1 0 w2", ["frequency must be positive"]),
        ("#waveform: ricker 1 1e9 w", ["waveform 'w' is defined more than once"]),
        ("#hertzian_dipole: z 0.05 0.04 0 nope", ["waveform 'nope' is not defined", "defined: w"]),
        ("#hertzian_dipole: x 0.05 0.04 0 w", ["only z-polarised sources"]),
        ("#hertzian_dipole: z 0.05 0.04 0.002 w", ["must lie at z = 0"]),
        ("#hertzian_dipole: z 0.05 0.09 0 w", ["source is outside the domain", "y = 0.09"]),
        ("#hertzian_dipole: z 0.05 0.04 0 w 1e-9 2e-9", ["start/stop times are not supported"]),
        ("#hertzian_dipole: z 0.05 0.04 0 w 0", ["expected 5 or 7 values"]),
        ("#rx: -0.01 0.04 0", ["receiver is outside the domain", "x = -0.01"]),
        ("#rx: 0.05 0.04 0 id", ["expected 3 values"]),
        ("#rx: 0.05 0.04 0.01", ["receiver is outside the domain: z = 0.01"]),
        ("#pml_cells: 10 10 0 10 12 0", ["different PML thicknesses"]),
        ("#pml_cells: 30", ["does not fit"]),
        ("#pml_cells: 10 10", ["expected 1 or 6 values"]),
        ("#src_steps: 0.002 0 0.002", ["cannot step along z"]),
        ("#rx_steps: 0.002 0", ["expected 3 values"]),
        ("#pml_cfx: constant forward 0 0 constant forward 1 1 constant forward 0 0",
         ["unsupported command '#pml_cfx'", "supported: ", "#fractal_box"]),
        ("#domian: 1 1 1", ["unsupported command '#domian'"]),
        ("#box 0 0 0 0.1 0.05 0.002 other", ["expected '#command: values'"]),
        ("#box:0 0 0 0.1 0.05 0.002 other", ["must be a space"]),
        ("#time_window: 5e-9", ["may appear only once", "line 3"]),
        ("#python:", ["'#python' blocks are not supported", "never executes them"]),
        ("#end_python:", ["'#python' blocks are not supported"]),
        ("#include_file: other.in", ["'#include_file' is not supported", "never executes them"]),
        ("#soil_peplinski: 0.5 0.5 2.0 2.66 0.001 0.25", ["expected 7 values"]),
        ("#soil_peplinski: 1.5 0.5 2.0 2.66 0.001 0.25 bad", ["Peplinski"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1 1 1 8 loam fb 1",
         ["unknown soil or material 'loam'", "other"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1 1 1 8 other fb 1",
         ["'other' is a material, not a soil"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1 1 1 1 other fb 1",
         ["just a box: use #box"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1 1 1 8 other fb 1.5", ["expected an integer"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 -1 1 1 1 1 other fb 1",
         ["fractal dimension must be zero or positive"]),
        ("#add_surface_roughness: 0 0.05 0 0.1 0.05 0.002 1.5 1 1 0.04 0.06 nofb 3",
         ["no fractal box with id 'nofb'"]),
        ("#add_surface_roughness: 0 0.05 0 0.1 0.05 0.002 1.5 1 1 0.04 0.06", ["expected 12 or 13"]),
    ],
)
def test_line_errors(tmp_path, extra, words):
    base = HEAD + "#material: 4 0 1 0 other\n#waveform: ricker 1 1e9 w\n"
    expect_error(tmp_path, base + extra + "\n", 6, *words)


def test_more_line_errors(tmp_path):
    # errors in the first three lines
    expect_error(tmp_path, HEAD.replace("0.100 0.080 0.002", "0.100 -0.080 0.002"), 1,
                 "domain size in y must be positive")
    expect_error(tmp_path, HEAD.replace("0.100 0.080 0.002", "0.100 0 0.002"), 1,
                 "domain size in y must be positive")
    expect_error(tmp_path, HEAD.replace("0.100 0.080 0.002", "0.100 0.080 0.004"), 1,
                 "only 2-D TMz models (one cell in z) are supported")
    expect_error(tmp_path, HEAD.replace("0.002 0.002 0.002", "0.002 0 0.002"), 2,
                 "cell size dy must be positive")
    expect_error(tmp_path, HEAD.replace("0.002 0.002 0.002", "0.002 x 0.002"), 2,
                 "expected a number, got 'x'")
    expect_error(tmp_path, HEAD.replace("3e-9", "1e-12"), 3, "shorter than one time step")
    expect_error(tmp_path, HEAD.replace("3e-9", "1"), 3, "shorter than one time step")
    expect_error(tmp_path, HEAD.replace("3e-9", "0"), 3, "must be positive")
    expect_error(tmp_path, HEAD.replace("3e-9", "3e-9 4e-9"), 3, "expected 1 values")
    expect_error(tmp_path, HEAD.replace("3e-9", "nan"), 3, "expected a number, got 'nan'")
    # a #python block is refused at its first line, before anything is run
    text = HEAD + "#python:\nprint('#box: 0 0 0 0.1 0.1 0.002 pec')\n#end_python:\n"
    expect_error(tmp_path, text, 4, "'#python' blocks are not supported")


@pytest.mark.parametrize("drop", ["#domain", "#dx_dy_dz", "#time_window"])
def test_missing_required_command(tmp_path, drop):
    text = "".join(line + "\n" for line in HEAD.splitlines() if not line.startswith(drop + ":"))
    msg = expect_error(tmp_path, text, None, f"missing required command(s) {drop}")
    assert "#domain, #dx_dy_dz, #time_window" in msg


def test_read_model_rejects_unknown_suffix(tmp_path):
    p = write(tmp_path, HEAD, "model.txt")
    with pytest.raises(ModelError, match=r"model\.txt.*'\.txt'.*\.in, \.toml"):
        read_model(p)
    with pytest.raises(ModelError, match="not found"):
        read_model(tmp_path / "absent.in")


def test_parse_string_source_name():
    with pytest.raises(ModelError, match=r"^<string>:2: unsupported command '#oops'"):
        parse_gprmax("## x\n#oops: 1\n")
    with pytest.raises(ModelError, match=r"^here\.in:4: #box: expected 7 or 8 values, got 1"):
        parse_gprmax(HEAD + "#box: 1\n", source="here.in")


# --------------------------------------------------------------------------- TOML


def test_toml_round_trip_of_references(data_dir):
    for name in ("cylinder_Ascan_2D.in", "2D_EzHxHy.in"):
        m = read_model(data_dir / name)
        assert parse_toml(write_toml(m)) == m


def test_toml_round_trip_rich_model():
    m = Model(
        domain=(0.3, 0.2), cell=(0.001, 0.002), time_window=7.5e-9,
        title='quotes " and \\ backslash, tab\t, unicode µ',
        materials={"wet": Material("wet", 5.5, 0.012, (DebyePole(10.0, 1e-11), DebyePole(1.5, 3e-9))),
                   "metal": Material("metal", pec=True),
                   "dry": Material("dry", 3.0, 1e-4)},
        waveforms={"p": Waveform("gaussiandotdot", -2.5, 8e8, "p"),
                   "q": Waveform("ricker", 1.0, 1.5e9, "q")},
        sources=[Source(0.1, 0.15, "p"), Source(0.2, 0.15, "q")],
        receivers=[Receiver(0.12, 0.15), Receiver(0.3, 0.2)],
        geometry=[Box(0, 0, 0.3, 0.12, "dry"), Box(0.1, 0.05, 0.2, 0.1, "wet", False),
                  Cylinder(0.15, 0.06, 0.012, "metal"), Cylinder(0.15, 0.06, 0.008, "free_space", False)],
        src_step=(0.002, 0.0), rx_step=(0.002, -0.001), pml_cells=12,
    )
    text = write_toml(m)
    assert parse_toml(text) == m
    assert text.index("type = \"box\"") < text.index("type = \"cylinder\"")


def test_toml_equals_in_file(data_dir):
    text = textwrap.dedent("""\
        title = "A-scan of a PEC cylinder in a dielectric half-space"
        domain = [0.24, 0.21]
        cell = [0.002, 0.002]
        time_window = 3e-9
        pml_cells = 10

        [[material]]
        name = "half_space"
        eps_r = 6

        [[waveform]]
        name = "pulse"
        kind = "ricker"
        frequency = 1.5e9

        [[source]]
        x = 0.1
        y = 0.17
        waveform = "pulse"

        [[receiver]]
        x = 0.14
        y = 0.17

        [[geometry]]
        type = "box"
        x0 = 0
        y0 = 0
        x1 = 0.24
        y1 = 0.17
        material = "half_space"

        [[geometry]]
        type = "cylinder"
        cx = 0.12
        cy = 0.08
        radius = 0.01
        material = "pec"
        """)
    assert parse_toml(text) == read_model(data_dir / "cylinder_Ascan_2D.in")


def test_toml_iterations_and_read_model(tmp_path):
    p = write(tmp_path, 'domain = [0.1, 0.1]\ncell = [0.001, 0.001]\niterations = 1273\n', "m.toml")
    m = read_model(p)
    assert math.ceil(m.time_window / cfl_dt(0.001, 0.001)) + 1 == 1273


def test_toml_docstring_example_parses():
    doc = toml_model.__doc__
    example = textwrap.dedent(doc.split("::", 1)[1].split("Unknown keys", 1)[0])
    m = parse_toml(example)
    assert m.title == "A-scan of a PEC cylinder"
    assert [type(g) for g in m.geometry] == [Box, Cylinder, MaterialMap]
    assert m.materials["half_space"].poles == (DebyePole(2.5, 1e-10),)


TOML_BASE = 'domain = [0.1, 0.08]\ncell = [0.002, 0.002]\ntime_window = 3e-9\n'


@pytest.mark.parametrize(
    "extra, words",
    [
        ("colour = 3\n", ["top level", "unknown key 'colour'", "allowed: "]),
        ('[[material]]\nname = "a"\nmu_r = 2\n', ["[[material]] #1 'a'", "unknown key 'mu_r'"]),
        ('[[material]]\nname = "a"\neps_r = "six"\n', ["'eps_r' must be a number"]),
        ('[[material]]\neps_r = 3\n', ["[[material]] #1", "missing key 'name'"]),
        ('[[geometry]]\ntype = "sphere"\n', ["[[geometry]] #1", "'type' must be one of"]),
        ('[[geometry]]\ntype = "box"\nx0 = 0\ny0 = 0\nx1 = 0.1\ny1 = 0.05\nmaterial = "pec"\nradius = 1\n',
         ["[[geometry]] #1 (box)", "unknown key 'radius'"]),
        ('[[geometry]]\ntype = "box"\nx0 = 0\ny0 = 0\nx1 = 0.1\ny1 = 0.05\nmaterial = "mud"\n',
         ["[[geometry]] #1 (box)", "unknown material 'mud'"]),
        ('[[geometry]]\ntype = "cylinder"\ncx = 0.2\ncy = 0\nradius = 0.01\nmaterial = "pec"\n',
         ["(cylinder)", "outside the domain"]),
        ('[[waveform]]\nname = "w"\nkind = "ricker"\nfrequency = 1e9\n'
         '[[source]]\nx = 0.05\ny = 0.04\nwaveform = "v"\n', ["[[source]] #1: ", "'v' is not defined"]),
        ('[[receiver]]\nx = 0.05\n', ["[[receiver]] #1", "missing key 'y'"]),
        ("pml_cells = 10.5\n", ["'pml_cells' must be an integer"]),
        ("iterations = 10\n", ["exactly one of 'time_window'"]),
        ("title = \n", ["invalid TOML"]),
    ],
)
def test_toml_errors(extra, words):
    with pytest.raises(ModelError) as info:
        parse_toml(TOML_BASE + extra, source="x.toml")
    msg = str(info.value)
    assert msg.startswith("x.toml: ")
    for w in words:
        assert w in msg, (w, msg)


def test_toml_missing_grid():
    with pytest.raises(ModelError, match="missing required key 'cell'"):
        parse_toml('domain = [0.1, 0.1]\ntime_window = 1e-9\n')


def test_write_toml_refuses_masks_and_maps():
    m = parse_gprmax(SOIL_MODEL)
    with pytest.raises(ModelError, match="MaterialMap.*cannot be written to TOML"):
        write_toml(m)
    m = Model((0.01, 0.01), (0.001, 0.001), 1e-9,
              geometry=[Mask(np.zeros((10, 10), bool), "pec")])
    with pytest.raises(ModelError, match="Mask.*cannot be written to TOML"):
        write_toml(m)


# --------------------------------------------------------------------------- soils and fractals


def test_fractal_box_with_rough_top():
    m = parse_gprmax(SOIL_MODEL)
    assert [type(g) for g in m.geometry] == [Box, MaterialMap]
    fm = m.geometry[1]
    names = [f"my_soil_{k}" for k in range(8)]
    assert fm.materials == tuple(names)
    for n in names:
        assert m.materials[n].poles and m.materials[n].eps_r > 1
    assert not fm.smoothing  # gprMax's default for fractal boxes
    # the box grows up to the upper roughness limit (0.058 m -> cell 29)
    assert (fm.x0, fm.y0, fm.x1) == pytest.approx((0.010, 0.004, 0.090))
    assert fm.y1 == pytest.approx(0.058)
    assert fm.index.shape == (40, 27)
    idx = fm.index
    assert idx.min() == -1 and idx.max() == 7
    # below the lower limit (cell 20 -> row 18 of the box) every cell is soil
    assert (idx[:, :18] >= 0).all()
    # each column is soil up to its surface height and unchanged (-1) above it
    for col in idx:
        soil = col >= 0
        top = soil.sum()
        assert soil[:top].all() and not soil[top:].any()
    heights = (idx >= 0).sum(axis=1) + 2  # cells from the box's y0 = cell 2
    assert heights.min() >= 20 and heights.max() <= 29
    # reproducible with a seed
    again = parse_gprmax(SOIL_MODEL).geometry[1]
    assert np.array_equal(again.index, idx)


def test_fractal_box_toml_equivalent():
    text = TOML_BASE + textwrap.dedent("""\
        [[material]]
        name = "other"
        eps_r = 4
        [[soil]]
        name = "my_soil"
        sand = 0.5
        clay = 0.5
        bulk_density = 2.0
        sand_density = 2.66
        water = [0.001, 0.25]
        [[geometry]]
        type = "box"
        x0 = 0
        y0 = 0
        x1 = 0.1
        y1 = 0.06
        material = "other"
        [[geometry]]
        type = "surface_roughness"
        fractal_box = "my_fractal"
        x0 = 0.010
        y0 = 0.050
        x1 = 0.090
        y1 = 0.050
        dimension = 1.5
        limits = [0.040, 0.058]
        seed = 7
        [[geometry]]
        type = "fractal_box"
        id = "my_fractal"
        x0 = 0.010
        y0 = 0.004
        x1 = 0.090
        y1 = 0.050
        dimension = 1.5
        n_materials = 8
        soil = "my_soil"
        seed = 42
        """)
    a = parse_toml(text).geometry
    b = parse_gprmax(SOIL_MODEL).geometry
    assert a[0] == b[0]
    assert np.array_equal(a[1].index, b[1].index) and a[1].materials == b[1].materials
    assert (a[1].x0, a[1].y0, a[1].x1, a[1].y1) == (b[1].x0, b[1].y0, b[1].x1, b[1].y1)


def test_fractal_of_one_material_and_side_faces():
    text = HEAD + textwrap.dedent("""\
        #material: 7 0.01 1 0 grit
        #fractal_box: 0.010 0.020 0 0.090 0.050 0.002 1.5 1 1 1 1 grit fb 3
        #add_surface_roughness: 0.010 0.020 0 0.010 0.050 0.002 1.8 1 1 0.002 0.016 fb 12
        #add_surface_roughness: 0.090 0.020 0 0.090 0.050 0.002 1.8 1 1 0.080 0.096 fb 13
        """)
    fm = parse_gprmax(text).geometry[0]
    assert fm.materials == ("grit",)
    assert (fm.x0, fm.x1) == pytest.approx((0.002, 0.096))  # grown to both outer limits
    assert set(np.unique(fm.index)) == {-1, 0}
    # rows are soil from the left surface to the right surface, unchanged outside
    for row in fm.index.T:
        soil = np.flatnonzero(row >= 0)
        assert soil.size and (np.diff(soil) == 1).all()


@pytest.mark.parametrize(
    "extra, words",
    [
        ("#add_surface_roughness: 0.010 0.030 0 0.090 0.030 0.002 1.5 1 1 0.02 0.04 fb 1",
         ["outer face of fractal box 'fb'"]),
        ("#add_surface_roughness: 0.010 0.050 0 0.090 0.060 0.002 1.5 1 1 0.04 0.06 fb 1",
         ["line along x or y"]),
        ("#add_surface_roughness: 0.010 0.050 0 0.090 0.050 0.002 1.5 1 1 0.001 0.06 fb 1",
         ["lies below fractal box 'fb'"]),
        ("#add_surface_roughness: 0.010 0.050 0 0.090 0.050 0.002 1.5 1 1 0.04 0.09 fb 1",
         ["outside the domain"]),
        ("#add_surface_roughness: 0.010 0.050 0 0.090 0.050 0.002 1.5 1 1 0.04 0.06 fb",
         ["already has a rough surface on its yplus face"]),
        ("#add_surface_roughness: 0.010 0.004 0 0.010 0.050 0.002 1.5 1 1 0.004 0.095 fb",
         ["upper limit 0.095 m lies above fractal box 'fb'"]),
        ("#add_surface_roughness: 0.010 0.004 0 0.090 0.004 0.002 1.5 1 1 -0.01 0.01 fb",
         ["outside the domain"]),
        ("#add_surface_roughness: 0.010 0.050 0 0.090 0.050 0.002 1.5 1 1 0.06 0.055 fb",
         ["lower limit is above the upper limit"]),
        ("#add_surface_roughness: 0.010 0.050 0 0.012 0.050 0.002 1.5 1 1 0.04 0.06 fb",
         ["at least 2 cells long"]),
        ("#add_surface_roughness: 0.010 0.050 0 0.090 0.050 0 1.5 1 1 0.04 0.06 fb",
         ["must span the one cell in z"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1 1 1 8 my_soil fb 1",
         ["fractal box id 'fb' is used more than once"]),
        ("#soil_peplinski: 0.5 0.5 2.0 2.66 0.001 0.25 my_soil", ["soil 'my_soil' is defined more than once"]),
    ],
)
def test_fractal_errors(tmp_path, extra, words):
    base = HEAD + textwrap.dedent("""\
        #soil_peplinski: 0.5 0.5 2.0 2.66 0.001 0.25 my_soil
        #fractal_box: 0.010 0.004 0 0.090 0.050 0.002 1.5 1 1 1 8 my_soil fb 42
        """)
    # line 6: a rough top only where the case is about a second surface on that face
    line6 = ("#add_surface_roughness: 0.010 0.050 0 0.090 0.050 0.002 1.5 1 1 0.040 0.058 fb 7"
             if "already has" in words[0] else "## no surface yet")
    expect_error(tmp_path, base + line6 + "\n" + extra + "\n", 7, *words)


def test_same_soil_binned_twice_keeps_distinct_materials():
    text = HEAD + textwrap.dedent("""\
        #soil_peplinski: 0.5 0.5 2.0 2.66 0.001 0.25 s
        #fractal_box: 0 0 0 0.05 0.04 0.002 1.5 1 1 1 4 s a 1
        #fractal_box: 0.05 0 0 0.1 0.04 0.002 1.5 1 1 1 6 s b 2
        """)
    m = parse_gprmax(text)
    a, b = m.geometry
    assert len(set(a.materials)) == 4 and len(set(b.materials)) == 6
    assert not set(a.materials) & set(b.materials)
    assert all(n in m.materials for n in a.materials + b.materials)


@pytest.mark.slow
def test_fractal_cells_match_gprmax(tmp_path):
    """gprMax 4.0.1 (the oracle) lays down the same cells, soil bins included."""
    pytest.importorskip("gprMax")
    h5py = pytest.importorskip("h5py")
    import json
    import subprocess
    import sys

    text = SOIL_MODEL + "#add_surface_roughness: 0.090 0.010 0 0.090 0.040 0.002 1.5 1 1 0.080 0.096 my_fractal 9\n"
    write(tmp_path, text.replace("3e-9", "2") + "#geometry_objects_write: 0 0 0 0.1 0.08 0.002 geo\n")
    subprocess.run([sys.executable, "-m", "gprMax", "m.in", "--geometry-only"], cwd=tmp_path,
                   check=True, capture_output=True)
    with h5py.File(tmp_path / "geo.h5") as f:
        ids = f["data"][:, :, 0]
        keys = [k.decode() if isinstance(k, bytes) else k for k in f["material_keys"][:]]
    mats = json.loads((tmp_path / "geo_materials.json").read_text())["materials"]
    theirs = np.vectorize(lambda k: mats[keys[k]]["base"]["relative_permittivity"])(ids)

    m = parse_gprmax(text)
    names = np.full(m.shape, "free_space", dtype=object)
    for g in m.geometry:
        if isinstance(g, Box):
            i0, j0, i1, j1 = (round(v / 0.002) for v in (g.x0, g.y0, g.x1, g.y1))
            names[i0:i1, j0:j1] = g.material
        else:
            i0, j0 = round(g.x0 / 0.002), round(g.y0 / 0.002)
            sub = names[i0:i0 + g.index.shape[0], j0:j0 + g.index.shape[1]]
            sel = g.index >= 0
            sub[sel] = np.array(g.materials, dtype=object)[g.index[sel]]
    ours = np.vectorize(lambda n: m.material(n).eps_r)(names)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6)


# --------------------------------------------------------------------------- gprMax 4 2-D form

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# gprMax 4.0.1's own _examples/gpr/basic/cylinder_Bscan_2D.in: the model of
# examples/cylinder_Bscan_2D.in written with '#domain_mode: TM' and 'inf' for z.
GPRMAX4_BSCAN = """\
#title: B-scan from a metal cylinder buried in a dielectric half-space
#domain_mode: TM
#domain: 0.240 0.210 inf
#dx_dy_dz: 0.002 0.002 0.002
#time_window: 3e-9

#material: 6 0 1 0 half_space

#waveform: ricker 1 1.5e9 my_ricker
#hertzian_dipole: z 0.040 0.170 inf my_ricker
#rx: 0.080 0.170 inf
#src_steps: 0.002 0 0
#rx_steps: 0.002 0 0

#box: 0 0 0 0.240 0.170 inf half_space
#cylinder: 0.120 0.080 0 0.120 0.080 inf 0.010 pec
"""


def same_model(a: Model, b: Model) -> bool:
    """Model equality, comparing material maps (eq=False) by their contents."""
    if len(a.geometry) != len(b.geometry):
        return False
    for g, h in zip(a.geometry, b.geometry):
        if isinstance(g, MaterialMap) and isinstance(h, MaterialMap):
            if ((g.x0, g.y0, g.x1, g.y1, g.materials, g.smoothing) !=
                    (h.x0, h.y0, h.x1, h.y1, h.materials, h.smoothing)
                    or not np.array_equal(g.index, h.index)):
                return False
        elif g != h:
            return False
    return dataclasses.replace(a, geometry=[]) == dataclasses.replace(b, geometry=[])


def test_gprmax4_bscan_example_equals_legacy_form():
    legacy = read_model(EXAMPLES / "cylinder_Bscan_2D.in")
    assert "#domain_mode" not in (EXAMPLES / "cylinder_Bscan_2D.in").read_text()
    assert parse_gprmax(GPRMAX4_BSCAN, "cylinder_Bscan_2D.in") == legacy


def test_gprmax4_bscan_example_is_gprmax_own_file(tmp_path):
    spec = importlib.util.find_spec("gprMax")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("gprMax is not installed")
    f = Path(list(spec.submodule_search_locations)[0]) / "_examples/gpr/basic/cylinder_Bscan_2D.in"
    if not f.exists():
        pytest.skip(f"{f} not found")
    assert f.read_text().strip() == GPRMAX4_BSCAN.strip()
    assert read_model(f) == read_model(EXAMPLES / "cylinder_Bscan_2D.in")


def test_domain_mode_variants():
    legacy = parse_gprmax(HEAD)
    new = HEAD.replace("0.100 0.080 0.002", "0.100 0.080 inf")
    assert parse_gprmax("#domain_mode: TM\n" + new) == legacy
    assert parse_gprmax("#domain_mode: tm\n" + new) == legacy  # any case, as gprMax
    assert parse_gprmax(new) == legacy  # gprMax: 'inf' without #domain_mode means TM
    assert parse_gprmax(new.replace("inf", "-inf")) == legacy
    # gprMax runs an explicit 3D model one cell thick in z as 2-D TMz
    assert parse_gprmax("#domain_mode: 3D\n" + HEAD) == legacy


def test_inf_coordinates_resolve_as_gprmax():
    base = HEAD + "#material: 4 0 1 0 other\n#waveform: ricker 1 1e9 w\n"
    new = "#domain_mode: TM\n" + base.replace("0.100 0.080 0.002", "0.100 0.080 inf")
    m = parse_gprmax(new + "#box: -inf 0 -inf inf 0.04 inf other\n"
                           "#box: 0.02 0.02 0 0.03 -inf -inf other n\n"
                           "#cylinder: 0.05 0.04 inf 0.05 0.04 -inf 0.01 pec\n"
                           "#hertzian_dipole: z 0.05 0.04 -inf w\n"
                           "#rx: inf -inf inf\n")
    ref = parse_gprmax(base + "#box: 0 0 0 0.1 0.04 0.002 other\n"
                              "#box: 0.02 0.02 0 0.03 0.08 0.002 other n\n"
                              "#cylinder: 0.05 0.04 0 0.05 0.04 0.002 0.01 pec\n"
                              "#hertzian_dipole: z 0.05 0.04 0 w\n"
                              "#rx: 0.1 0 0\n")
    assert m == ref
    # in the legacy form too: gprMax resolves 'inf' in any 2-D model
    assert parse_gprmax(base + "#box: 0 0 0 inf 0.04 inf other\n").geometry == \
        [Box(0.0, 0.0, 0.1, 0.04, "other", True)]


def test_inf_in_fractal_box_and_rough_surface():
    new = (SOIL_MODEL.replace("0.100 0.080 0.002", "0.100 0.080 inf")
           .replace("#box: 0 0 0 0.1 0.06 0.002", "#box: 0 0 0 inf 0.06 inf")
           .replace("0.010 0.004 0 0.090 0.050 0.002 1.5", "0.010 0.004 -inf 0.090 0.050 inf 1.5")
           .replace("0.010 0.050 0 0.090 0.050 0.002 1.5", "0.010 0.050 inf 0.090 0.050 inf 1.5"))
    assert new.count("inf") == 7
    assert same_model(parse_gprmax("#domain_mode: TM\n" + new), parse_gprmax(SOIL_MODEL))
    # a flat axis given as 'inf' at both ends is resolved like a point: the top face
    top = SOIL_MODEL.replace("0.010 0.004 0 0.090 0.050 0.002", "0.010 0.004 0 0.090 0.080 0.002")
    top = top.replace("0.010 0.050 0 0.090 0.050 0.002 1.5 1 1 0.040 0.058",
                      "0.010 {y} 0 0.090 {y} 0.002 1.5 1 1 0.060 0.080")
    assert same_model(parse_gprmax(top.format(y="inf")), parse_gprmax(top.format(y="0.080")))


@pytest.mark.parametrize(
    "mode, domain, lineno, words",
    [
        ("TE", "0.100 0.080 inf", 1, ["#domain_mode", "2-D TE models are not supported",
                                      "2-D TMz"]),
        ("te", "0.100 0.080 inf", 1, ["2-D TE models are not supported"]),
        ("TMz", "0.100 0.080 inf", 1, ["must be 'TM', 'TE' or '3D', got 'TMz'"]),
        ("TM TE", "0.100 0.080 inf", 1, ["expected 1 values"]),
        ("TM", "inf 0.080 0.002", 2, ["'inf' as the x size", "2-D TMz models only"]),
        ("TM", "0.100 inf 0.002", 2, ["'inf' as the y size", "2-D TMz models only"]),
        ("TM", "inf 0.080 inf", 2, ["one axis only", "x, z"]),
        ("TM", "0.100 0.080 0.002", 2, ["must be 'inf'", "line 1"]),
        ("3D", "0.100 0.080 inf", 2, ["needs '#domain_mode: TM', not 3D", "line 1"]),
        ("3D", "0.100 0.080 0.004", 2, ["only 2-D TMz models (one cell in z)"]),
        (None, "inf 0.080 0.002", 1, ["'inf' as the x size", "2-D TMz models only"]),
        (None, "0.100 0.080 nan", 1, ["expected a number, got 'nan'"]),
    ],
)
def test_domain_mode_errors(tmp_path, mode, domain, lineno, words):
    text = HEAD.replace("0.100 0.080 0.002", domain)
    if mode is not None:
        text = f"#domain_mode: {mode}\n" + text
    expect_error(tmp_path, text, lineno, *words)


def test_more_domain_mode_errors(tmp_path):
    new = "#domain_mode: TM\n" + HEAD.replace("0.100 0.080 0.002", "0.100 0.080 inf")
    expect_error(tmp_path, new + "#domain_mode: TM\n", 5, "may appear only once", "line 1")
    expect_error(tmp_path, new.replace("0.002 0.002 0.002", "0.002 0.002 inf"), 3,
                 "dz: must be finite")
    expect_error(tmp_path, new + "#material: 4 0 1 0 other\n"
                                 "#cylinder: 0.05 0.04 0 0.05 0.04 inf inf other\n", 6,
                 "radius: must be finite")
    expect_error(tmp_path, new + "#src_steps: inf 0 0\n", 5, "x: must be finite")
    # 'inf' on x at both ends of a cylinder: from x = 0 to the domain's edge, not along z
    expect_error(tmp_path, new + "#cylinder: inf 0.04 0 inf 0.04 inf 0.01 pec\n", 5,
                 "must run along z")


# --------------------------------------------------------------------------- ignored commands

OUTPUT_ONLY = """\
#geometry_view: 0 0 0 0.1 0.08 0.002 0.002 0.002 0.002 geom n
#snapshot: 0 0 0 0.1 0.08 0.002 0.002 0.002 0.002 1e-9 snap
#output_dir: results
#num_threads: 4
#omp_threads: 4
#messages: n
#geometry_objects_write: 0 0 0 0.1 0.08 0.002 objs
#geometry_view: 0 0 0 0.1 0.08 0.002 0.004 0.004 0.002 geom2 f
"""  # lines 4-11 after HEAD


def test_output_only_commands_are_ignored_with_one_warning_each(tmp_path):
    p = write(tmp_path, HEAD + OUTPUT_ONLY)
    with pytest.warns(ModelFileWarning) as record:
        m = read_model(p)
    assert m == parse_gprmax(HEAD)
    msgs = [str(w.message) for w in record if issubclass(w.category, ModelFileWarning)]
    assert len(msgs) == 7  # one per command name, in order of first appearance
    assert msgs[0] == f"{p}:4, 11: '#geometry_view' ignored: acgpr writes receiver traces only"
    assert msgs[1] == f"{p}:5: '#snapshot' ignored: acgpr writes receiver traces only"
    assert msgs[2].startswith(f"{p}:6: '#output_dir' ignored: ")
    for msg, (line, name) in zip(msgs[3:], [(7, "#num_threads"), (8, "#omp_threads"),
                                            (9, "#messages"), (10, "#geometry_objects_write")]):
        assert msg.startswith(f"{p}:{line}: '{name}' ignored: "), msg


def test_no_warning_without_ignored_commands():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_gprmax(HEAD)
        parse_gprmax(GPRMAX4_BSCAN)


@pytest.mark.parametrize("cmd, words", [
    # issue #33 made #pml_cfs, #edge, #plate, #triangle, #magnetic_dipole, #voltage_source,
    # #add_grass and #add_surface_water run (tests/test_gprmax_commands.py); what stays
    # refused in a 2-D TMz model, as gprMax 4.0.1 refuses it or acgpr does not model it:
    ("#transmission_line: z 0.05 0.04 0 50 w", ["'#transmission_line' is not supported",
                                                "refuses it in 2-D"]),
    ("#edge: 0.01 0.01 0 0.05 0.01 0 pec", ["edge must run along z"]),
    ("#plate: 0.01 0.01 0 0.05 0.05 0 pec", ["plate normal to z"]),
    ("#sphere: 0.05 0.04 0 0.01 pec", ["'#sphere' is not supported", "3-D solid"]),
    ("#magnetic_dipole: z 0.05 0.04 0 w", ["must be x- or y-polarised"]),
    ("#voltage_source: x 0.05 0.04 0 50 w", ["must be z-polarised"]),
])
def test_physics_commands_refused_in_2d(tmp_path, cmd, words):
    expect_error(tmp_path, HEAD + "#waveform: ricker 1 1e9 w\n" + cmd + "\n", 5, *words)


def test_python_block_is_still_refused_next_to_ignored_commands(tmp_path):
    text = HEAD + OUTPUT_ONLY + "#python:\nprint('#box: 0 0 0 0.1 0.1 0.002 pec')\n#end_python:\n"
    expect_error(tmp_path, text, 12, "'#python' blocks are not supported")


# --------------------------------------------------------------------------- numbers checked where they enter (issue #15)


@pytest.mark.parametrize(
    "extra, words",
    [
        ("#material: 1e7 0 1 0 dense", ["relative permittivity must lie in [1, 1e+06]", "got 1e+07"]),
        ("#add_dispersion_debye: 1 1e7 1e-9 other", ["delta_eps must lie in (0, 1e+06]"]),
        ("#waveform: ricker 1 1e16 w2", ["frequency must lie in [1, 1e+15] Hz", "got 1e+16"]),
        ("#waveform: ricker 1 0.5 w2", ["frequency must lie in [1, 1e+15] Hz"]),
        ("#waveform: ricker 1e31 1e9 w2", ["amplitude must lie in [-1e+30, 1e+30] A"]),
        ("#cylinder: 0.05 0.04 0 0.05 0.04 0.002 1e200 other",
         ["cylinder radius must lie in (0, 0.128062] m (the domain's diagonal)", "got 1e+200"]),
        ("#src_steps: 1e308 0 0", ["step in x must lie in [-0.1, 0.1] m (the domain's extent)"]),
        ("#rx_steps: 0 -0.5 0", ["step in y must lie in [-0.08, 0.08] m"]),
        ("#soil_peplinski: 0.5 0.5 2.0 1e308 0.001 0.25 s",
         ["Peplinski soil: sand_density must lie in (0, 30] g/cm3", "1e+308"]),
        ("#soil_peplinski: 0.5 0.5 -2.0 2.66 0.001 0.25 s", ["bulk_density must lie in (0, 30] g/cm3"]),
        ("#soil_peplinski: 0.5 0.5 2.0 2.66 0.001 inf s", ["upper water fraction: must be finite"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 11 1 1 1 1 other fb 1", ["fractal dimension must lie in [0, 10]"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1e7 1 1 1 other fb 1", ["weighting in x must lie in [0, 1e+06]"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1 1 1 1e308 other fb 1",
         ["number of materials must lie in [1, 10,000]"]),
        ("#fractal_box: 0 0 0 0.1 0.05 0.002 1.5 1 1 1 1 other fb -1", ["seed must be an integer in [0, 2**64 - 1]"]),
        ("#add_surface_roughness: 0 0.05 0 0.1 0.05 0.002 1e300 1 1 0.04 0.06 fb 3",
         ["fractal dimension must lie in [0, 10]"]),
        ("#box: 0 0 0 1e300 0.05 0.002 other", ["box upper corner is outside the domain", "x = 1e+300"]),
        ("#rx: 0.05 0.04 1e308", ["receiver is outside the domain: z = 1e+308"]),
        ("#cylinder: 1e308 0.04 0 1e308 0.04 0.002 0.01 other", ["cylinder centre is outside the domain"]),
    ],
)
def test_numbers_are_checked_with_their_range(tmp_path, extra, words):
    base = HEAD + "#material: 4 0 1 0 other\n#waveform: ricker 1 1e9 w\n"
    expect_error(tmp_path, base + extra + "\n", 6, *words)


def test_grid_sizes_and_time_windows_are_bounded(tmp_path):
    # the first traceback kind of issue #15: a cell so small that length / d is infinite
    expect_error(tmp_path, HEAD.replace("0.002 0.002 0.002", "5e-324 0.002 0.002"), 2,
                 "cell size dx must lie in [1e-09, 1e+06] m, got 4.94066e-324")
    expect_error(tmp_path, HEAD.replace("0.002 0.002 0.002", "0.002 1e300 0.002"), 2,
                 "cell size dy must lie in [1e-09, 1e+06] m")
    expect_error(tmp_path, HEAD.replace("0.100 0.080 0.002", "1e300 0.080 0.002"), 1,
                 "the domain is 5e+302 cells of 0.002 m in x", "at most 1,000,000,000 cells per axis")
    expect_error(tmp_path, HEAD.replace("0.100 0.080 0.002", "0.100 0.080 1e308").replace(
        "0.002 0.002 0.002", "0.002 0.002 1e-10"), 1, "only 2-D TMz models")
    expect_error(tmp_path, HEAD.replace("3e-9", "1e308"), 3, "time window 1e+308 s",
                 "at most 1,000,000,000 iterations")
    expect_error(tmp_path, HEAD.replace("3e-9", str(10**30)), 3,
                 "the number of iterations must lie in [2, 1,000,000,000]")
    assert round_half_down(math.inf) == 2**62 and round_half_down(-math.inf) == -(2**62)
    assert round_half_down(1e300) == 2**62 and round_half_down(2.5) == 2


def test_a_fractal_box_too_big_for_the_memory_is_refused_before_it_is_drawn(tmp_path):
    # the second kind: numpy's "Maximum allowed dimension exceeded" from a fractal box of
    # absurd size; now refused with the numbers, before any array is made
    text = SOIL_MODEL.replace("0.100 0.080 0.002\n#dx_dy_dz: 0.002 0.002 0.002",
                              "0.100 0.080 0.002\n#dx_dy_dz: 1e-7 1e-7 0.002")
    p = write(tmp_path, text)
    with pytest.raises(ModelError) as info:
        read_model(p, max_memory=1 << 30)
    msg = str(info.value)
    assert f"{p}:7: #fractal_box: the fractal box of 800,000 x 540,000 cells needs ~" in msg
    assert "may use 1 GiB (the memory limit given (--max-memory))" in msg
    # a small box fits the same limit
    assert read_model(write(tmp_path, SOIL_MODEL, "ok.in"), max_memory=1 << 30).geometry


def test_toml_numbers_are_checked_with_their_key(tmp_path):
    base = textwrap.dedent("""\
        domain = [0.1, 0.08]
        cell = [0.002, 0.002]
        time_window = 3e-9
        """)
    cases = [
        ("domain = [0.1, 0.08]", f"domain = [1{'0' * 400}, 0.08]", "key 'domain': 'domain' must be a number within"),
        ("time_window = 3e-9", "iterations = 10000000000", "key 'iterations': the number of iterations must lie in"),
        ("time_window = 3e-9", "time_window = 3e-9\n[[geometry]]\ntype = [1]",
         "[[geometry]] #1: 'type' must be one of box"),
        ("time_window = 3e-9", "time_window = 3e-9\n[[material]]\nname = 'x'\neps_r = inf",
         "[[material]] #1 'x': relative permittivity must be a finite number"),
        ("time_window = 3e-9", "time_window = 3e-9\n[[soil]]\nname = 's'\nsand = 0.5\nclay = 0.5\n"
         "bulk_density = 2000\nsand_density = 2660\nwater = [0.001, 0.25]",
         "[[soil]] #1 's': Peplinski soil: bulk_density must lie in (0, 30] g/cm3"),
    ]
    for old, new, words in cases:
        p = write(tmp_path, base.replace(old, new), "m.toml")
        with pytest.raises(ModelError) as info:
            read_model(p)
        assert str(info.value).startswith(f"{p}: ") and words in str(info.value), str(info.value)


def test_read_model_of_a_directory_is_a_model_error(tmp_path):
    (tmp_path / "d.in").mkdir()
    with pytest.raises(ModelError, match="is a directory"):
        read_model(tmp_path / "d.in")
