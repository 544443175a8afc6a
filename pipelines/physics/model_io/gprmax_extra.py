"""Handlers of the gprMax 4.0.1 commands beyond the classic GPR subset (issue #33).

Each handler reads one command's values (the helpers of :mod:`.gprmax_in`) and hands
them to the builder. What acgpr does with each command, and why some are refused, is in
docs/gprmax_commands.md; the physics of the new sources and poles is in
pipelines.physics.solver_extended.

2-D TMz rules applied here (as gprMax 4.0.1 applies them): only Ez, Hx and Hy exist, so
an object or source acts only through those components. A z-directed #edge is one Ez
node; a #plate normal to x or y is a line of Ez nodes; a #plate normal to z and an edge
along x or y touch no TMz component and are refused, as gprMax refuses them. A
#triangle of zero thickness in the x-y plane is a patch of Ex / Ey edges: gprMax builds
it and the fields do not change, so it is skipped with a warning; a finite thickness is
a prism along z.
"""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path
from typing import Optional

import numpy as np

from pipelines.physics.model import (DEFAULT_CFS, DrudePole, ExcitationWaveform, LorentzPole,
                                     NodeLine, PmlCfs, Receiver, Sector, Source, Triangle)

from pipelines.physics.cells import round_half_down

from .builder import ModelBuilder, Where
from . import gprmax_values as gv

#: Commands gprMax 4.0.1 has that acgpr refuses, and why (one line each).
_OUT_OF_SCOPE = "out of acgpr's scope (a 2-D GPR trace simulator)"
REFUSED_COMMANDS = {
    "#transmission_line": "gprMax 4.0.1 itself refuses it in 2-D models (its line model needs the "
                          "3-D Courant time step); use #voltage_source",
    "#geometry_objects_read": "reads geometry from HDF5 and text files, which acgpr does not read",
    "#material_from_database": "needs gprMax's material database, " + _OUT_OF_SCOPE,
    "#sphere": "a 3-D solid; acgpr models 2-D TMz cross-sections (use #cylinder)",
    "#cone": "a 3-D solid; acgpr models 2-D TMz cross-sections",
    "#ellipsoid": "a 3-D solid; acgpr models 2-D TMz cross-sections",
    "#plane_wave_angles": "plane-wave (TFSF) sources are " + _OUT_OF_SCOPE,
    "#plane_wave_vector": "plane-wave (TFSF) sources are " + _OUT_OF_SCOPE,
    "#plane_wave_axial": "plane-wave (TFSF) sources are " + _OUT_OF_SCOPE,
    "#rational_network": "network ports are antenna-port models, " + _OUT_OF_SCOPE,
    "#network_terminal": "network ports are antenna-port models, " + _OUT_OF_SCOPE,
    "#network_excitation": "network ports are antenna-port models, " + _OUT_OF_SCOPE,
    "#network_port": "network ports are antenna-port models, " + _OUT_OF_SCOPE,
    "#virtual_waveguide": "waveguide models are " + _OUT_OF_SCOPE,
    "#ntff_surface": "near-to-far-field transforms are " + _OUT_OF_SCOPE,
    "#ntff_frequency": "near-to-far-field transforms are " + _OUT_OF_SCOPE,
    "#ntff_far_field": "near-to-far-field transforms are " + _OUT_OF_SCOPE,
    "#ntff_far_field_array": "near-to-far-field transforms are " + _OUT_OF_SCOPE,
    "#ntff_antenna_ports": "near-to-far-field transforms are " + _OUT_OF_SCOPE,
    "#ksir_frequency": "radar cross-section outputs are " + _OUT_OF_SCOPE,
    "#ksir_far_field": "radar cross-section outputs are " + _OUT_OF_SCOPE,
}
#: Prefixes of whole command families that are refused.
REFUSED_PREFIXES = {
    "#eigenmode_": "eigenmode (waveguide) ports are " + _OUT_OF_SCOPE,
}


def refusal(name: str) -> Optional[str]:
    """Why acgpr refuses the gprMax command ``name``, or None if it does not."""
    if name in REFUSED_COMMANDS:
        return REFUSED_COMMANDS[name]
    return next((why for p, why in REFUSED_PREFIXES.items() if name.startswith(p)), None)


# --------------------------------------------------------------------------- numerics


def stability_factor(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#time_step_stability_factor: f``: dt = f times the CFL limit, 0 < f <= 1."""
    v = c.count((1,), "a factor in (0, 1]")
    f = c.finite(v[0], "stability factor")
    if not 0 < f <= 1:
        raise c.error(f"the stability factor must lie in (0, 1], got {f:g}")
    b.model.dt_factor = float(f)


def pml_formulation(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#pml_formulation: HORIPML|MRIPML``: with the default first-order CFS term the two
    give the same fields in gprMax 4.0.1 (within float32 round-off), which acgpr runs."""
    v = c.count((1,), "HORIPML or MRIPML")
    if v[0].upper() not in ("HORIPML", "MRIPML"):
        raise c.error(f"the PML formulation must be HORIPML or MRIPML, got '{v[0]}'")
    b.model.pml_formulation = v[0].upper()


_SCALINGS = ("constant", "linear", "quadratic", "cubic", "quartic", "quintic", "sextic")


def _cfs_part(c: gv.Cmd, v: list[str], what: str, allow_none: bool = False) -> tuple:
    scaling, direction = v[0].lower(), v[1].lower()
    if scaling not in _SCALINGS:
        raise c.error(f"{what} scaling must be one of {', '.join(_SCALINGS)}, got '{v[0]}'")
    if direction not in ("forward", "reverse"):
        raise c.error(f"{what} direction must be 'forward' or 'reverse', got '{v[1]}'")
    lo = c.finite(v[2], f"{what} minimum")
    hi = None if allow_none and v[3].lower() == "none" else c.finite(v[3], f"{what} maximum")
    if lo < 0 or (hi is not None and hi < lo):
        raise c.error(f"{what}: need 0 <= minimum <= maximum, got {v[2]} and {v[3]}")
    return (scaling, direction, lo, hi)


def pml_cfs(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#pml_cfs``: alpha, kappa and sigma profiles of one CFS term (one term only)."""
    v = c.count((12,), "alpha: scaling direction min max, kappa: ..., sigma: ...")
    cfs = PmlCfs(_cfs_part(c, v[0:4], "alpha"), _cfs_part(c, v[4:8], "kappa"),
                 _cfs_part(c, v[8:12], "sigma", allow_none=True))
    if cfs.kappa[2] < 1:
        raise c.error(f"the minimum of kappa must be 1 or more, got {cfs.kappa[2]:g}")
    if getattr(b, "pml_cfs_line", None):
        raise c.error(f"a second-order PML (a second #pml_cfs term; the first is on line "
                      f"{b.pml_cfs_line}) is not supported")
    if cfs != DEFAULT_CFS and b.model.pml_formulation == "MRIPML":
        raise c.error("MRIPML with a non-default #pml_cfs term is not supported (acgpr's "
                      "PML is HORIPML; the two agree for the default term only)")
    b.model.pml_cfs = () if cfs == DEFAULT_CFS else (cfs,)  # the default runs the classic PML
    b.pml_cfs_line = c.lineno


# --------------------------------------------------------------------------- materials


def _poles_and_names(c: gv.Cmd, per_pole: int, meaning: str) -> tuple[list[list[float]], list[str]]:
    """``i1`` then ``per_pole`` numbers per pole, then one or more material names."""
    v = c.values
    if not v:
        raise c.error(f"expected the number of poles, {meaning} per pole, then material names")
    n = c.integer(v[0], "number of poles")
    need = 2 + per_pole * max(n, 1)
    if n <= 0 or len(v) < need:
        raise c.error(f"expected a positive number of poles, then {meaning} for each pole, "
                      f"then at least one material name ({need} or more values), got {len(v)}")
    nums = [[c.finite(v[1 + per_pole * k + j], f"pole {k + 1} value {j + 1}") for j in range(per_pole)]
            for k in range(n)]
    return nums, v[1 + per_pole * n:]


def lorentz(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#add_dispersion_lorentz: i1 (delta_eps omega delta)... names``."""
    nums, names = _poles_and_names(c, 3, "delta_eps, omega and delta")
    poles = []
    for k, (de, om, dl) in enumerate(nums, 1):
        if de <= 0 or om <= 0 or dl < 0:
            raise c.error(f"Lorentz pole {k}: need delta_eps > 0, omega > 0 and delta >= 0, "
                          f"got {de:g}, {om:g}, {dl:g}")
        if dl >= 2 * math.pi * om:
            raise c.error(f"Lorentz pole {k}: the damping delta ({dl:g} 1/s) must be below "
                          f"2 pi omega ({2 * math.pi * om:g} rad/s): an under-damped pole pair")
        poles.append(LorentzPole(de, om, dl))
    b.add_poles(poles, names, c.where, "Lorentz")


def drude(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#add_dispersion_drude: i1 (omega_p gamma)... names``."""
    nums, names = _poles_and_names(c, 2, "omega_p and gamma")
    poles = []
    for k, (om, ga) in enumerate(nums, 1):
        if om <= 0 or ga <= 0:
            raise c.error(f"Drude pole {k}: omega_p and gamma must be positive, got {om:g}, {ga:g}")
        poles.append(DrudePole(om, ga))
    b.add_poles(poles, names, c.where, "Drude")


def material_range(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#material_range: er_lo er_hi sig_lo sig_hi mu_lo mu_hi sm_lo sm_hi id``."""
    v = c.count((9,), "eps_r, sigma, mu_r and sigma* lower and upper values, then an id")
    nums = [c.finite(t, w) for t, w in zip(v[:8], ("lower eps_r", "upper eps_r", "lower sigma",
                                                   "upper sigma", "lower mu_r", "upper mu_r",
                                                   "lower sigma*", "upper sigma*"))]
    if nums[4:] != [1.0, 1.0, 0.0, 0.0]:
        raise c.error("magnetic materials are not supported (mu_r must be 1 and sigma* 0)")
    b.add_material_range(v[8], (nums[0], nums[1]), (nums[2], nums[3]), c.where)


def material_list(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#material_list: mat1 mat2 ... id``."""
    v = c.values
    if len(v) < 2:
        raise c.error(f"expected at least one material name and an id, got {len(v)} values")
    b.add_material_list(v[-1], v[:-1], c.where)


# --------------------------------------------------------------------------- sources, receivers


def _times(b: ModelBuilder, c: gv.Cmd, v: list[str]) -> tuple[None, None]:
    """Optional start and stop times (s) of a source: as for #hertzian_dipole, accepted
    only when they change nothing (start 0, stop at or after the end of the window)."""
    if v:
        gv.start_stop(b, c, v)
    return None, None


def _point(b: ModelBuilder, c: gv.Cmd, tokens: list[str], what: str) -> tuple[float, float]:
    x, y, z = gv.resolve_point(b, gv.coords(c, tokens, "xyz"), None)
    gv.check_z_node(b, c, z, what)
    b.check_point(x, y, what, c.where)
    return x, y


def magnetic_dipole(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#magnetic_dipole: x|y x y z waveform [start stop]`` (Hx or Hy in TMz)."""
    v = c.count((5, 7), "polarisation x y z waveform [start stop]")
    pol = v[0].lower()
    if pol not in ("x", "y"):
        raise c.error(f"a magnetic dipole in a 2-D TMz model must be x- or y-polarised (there is "
                      f"no Hz in TMz), got '{v[0]}'")
    x, y = _point(b, c, v[1:4], "source")
    start, stop = _times(b, c, v[5:7])
    b.require_waveform(v[4], c.where)
    b.model.sources.append(Source(x, y, v[4], pol, "magnetic", 0.0, start, stop))


def voltage_source(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#voltage_source: z x y z resistance waveform [start stop]`` (Ez in TMz)."""
    v = c.count((6, 8), "polarisation x y z resistance waveform [start stop]")
    if v[0].lower() != "z":
        raise c.error(f"a voltage source in a 2-D TMz model must be z-polarised (Ex and Ey do "
                      f"not exist in TMz), got '{v[0]}'")
    x, y = _point(b, c, v[1:4], "source")
    r = c.finite(v[4], "resistance")
    if r < 0:
        raise c.error(f"the resistance must be zero (a hard source) or positive, got {r:g} ohm")
    start, stop = _times(b, c, v[6:8])
    b.require_waveform(v[5], c.where)
    b.model.sources.append(Source(x, y, v[5], "z", "voltage", float(r), start, stop))


def rx_array(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#rx_array: x0 y0 z0 x1 y1 z1 dx dy dz``: receivers from the lower to the upper
    corner (both included) every dx, dy metres (0: one row), x outer, y inner."""
    v = c.count((9,), "x0 y0 z0 x1 y1 z1 dx dy dz")
    p = gv.box_range(b, c, v[:6], ("x0", "y0", "z0", "x1", "y1", "z1"))
    steps = [c.finite(t, f"step in {k}") for t, k in zip(v[6:], "xyz")]
    gv.check_z_node(b, c, p[2], "receiver array")
    axes = []
    for k in range(2):
        i0, i1 = b.check_point(p[0], p[1], "receiver array lower corner", c.where)[k], \
            b.check_point(p[3], p[4], "receiver array upper corner", c.where)[k]
        if i1 < i0:
            raise c.error(f"the lower {'xy'[k]} coordinate is above the upper one")
        step = b.cell_of(steps[k], k) if steps[k] else 0
        if steps[k] and (steps[k] < 0 or step < 1):
            raise c.error(f"the {'xy'[k]} step must be 0 or at least one cell "
                          f"({b.model.cell[k]:g} m), got {steps[k]:g}")
        axes.append(list(range(i0, i1 + 1, step)) if step else [i0])
    for i in axes[0]:
        for j in axes[1]:
            b.model.receivers.append(Receiver(i * b.model.cell[0], j * b.model.cell[1]))


def _read_columns(path: Path, where: Where) -> tuple[list[str], np.ndarray]:
    try:
        lines = [ln.split() for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except FileNotFoundError:
        raise where.error(f"excitation file '{path}' not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise where.error(f"cannot read excitation file '{path}' ({e})") from None
    if len(lines) < 2:
        raise where.error(f"excitation file '{path}' needs a header row of names and at least "
                          f"one row of values, got {len(lines)} non-empty lines")
    names = lines[0]
    rows = []
    for k, row in enumerate(lines[1:], 2):
        if len(row) != len(names):
            raise where.error(f"excitation file '{path}' line {k}: {len(row)} values for "
                              f"{len(names)} columns")
        try:
            vals = [float(t) for t in row]
        except ValueError:
            raise where.error(f"excitation file '{path}' line {k}: expected numbers, got "
                              f"'{' '.join(row)}'") from None
        if not all(math.isfinite(t) for t in vals):
            raise where.error(f"excitation file '{path}' line {k}: values must be finite")
        rows.append(vals)
    return names, np.array(rows, dtype=np.float64)


def excitation_file(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#excitation_file: file [kind fill_value]``: one waveform per column (the header
    names them; an optional first column ``time`` gives the sample times in seconds)."""
    v = c.count((1, 3), "file [interpolation_kind fill_value]")
    base = Path(b.source).parent if b.source and not b.source.startswith("<") else Path(".")
    path = Path(v[0]) if Path(v[0]).is_absolute() else base / v[0]
    kind, fill = "linear", None
    if len(v) == 3:
        kind = v[1].lower()
        if kind not in ("linear", "nearest", "nearest-up", "zero", "slinear", "quadratic",
                        "cubic", "previous", "next"):
            raise c.error(f"unknown interpolation kind '{v[1]}'")
        fill = "extrapolate" if v[2].lower() == "extrapolate" else c.finite(v[2], "fill value")
    names, data = _read_columns(path, c.where)
    times = None
    if names[0].lower() == "time":
        times, names, data = data[:, 0], names[1:], data[:, 1:]
        if len(times) > 1 and not np.all(np.diff(times) > 0):
            raise c.error(f"excitation file '{path}': the time column must increase")
        if not names:
            raise c.error(f"excitation file '{path}' has a time column but no waveform")
    for k, name in enumerate(names):
        if name in b.model.waveforms:
            raise c.error(f"waveform '{name}' is defined more than once")
        b.model.waveforms[name] = ExcitationWaveform(name, data[:, k].copy(), times, kind, fill)


# --------------------------------------------------------------------------- geometry


def _span_z(b: ModelBuilder, c: gv.Cmd, z0: float, z1: float, what: str) -> None:
    gv.check_z_span(b, c, min(z0, z1), max(z0, z1), what)


def triangle(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#triangle: x1 y1 z1 x2 y2 z2 x3 y3 z3 thickness material [y|n]``: a prism along z
    (thickness one cell), or a zero-thickness patch in the x-y plane (no TMz effect)."""
    v = c.count((11, 12), "x1 y1 z1 x2 y2 z2 x3 y3 z3 thickness material [y|n]")
    nums = [c.num(t, w) for t, w in zip(v[:10], ("x1", "y1", "z1", "x2", "y2", "z2",
                                                  "x3", "y3", "z3", "thickness"))]
    if any(math.isinf(t) for t in nums):
        raise c.error("the apexes and thickness must be finite (gprMax 4.0.1 refuses 'inf' "
                      "in a triangle)")
    pts = [tuple(nums[3 * k:3 * k + 3]) for k in range(3)]
    if len({round(p[2] / b.dz, 6) for p in pts}) != 1:
        raise c.error("in a 2-D TMz model a triangle must lie in the x-y plane (z1 == z2 == z3)")
    for k, p in enumerate(pts, 1):
        b.check_point(p[0], p[1], f"apex {k}", c.where)
    b.require_material(v[10], c.where)
    smoothing = c.flag(v[11]) if len(v) == 12 else True
    thickness = nums[9]
    if thickness < 0:
        raise c.error(f"the thickness must be zero or positive, got {thickness:g}")
    if thickness == 0:
        warnings.warn(f"{c.where.prefix}: a zero-thickness triangle in the x-y plane sets only "
                      "Ex / Ey, which a TMz model does not have: skipped (gprMax builds it "
                      "with no effect on the fields)", gv.ModelFileWarning, stacklevel=4)
        return
    _span_z(b, c, pts[0][2], pts[0][2] + thickness, "triangular prism")
    b.model.geometry.append(Triangle(tuple((p[0], p[1]) for p in pts), v[10], smoothing))


def cylindrical_sector(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#cylindrical_sector: z cx cy z0 z1 radius start sweep material [y|n]``."""
    v = c.count((9, 10), "axis c1 c2 lower upper radius start_angle sweep material [y|n]")
    if v[0].lower() != "z":
        raise c.error(f"in a 2-D TMz model a cylindrical sector's axis must be z, got '{v[0]}'")
    cx, cy = (c.finite(t, w) for t, w in zip(v[1:3], ("centre x", "centre y")))
    z0, z1 = gv.box_range(b, c, ["0", "0", v[3], "0", "0", v[4]], ("", "", "lower z", "", "", "upper z"))[2::3]
    _span_z(b, c, z0, z1, "cylindrical sector")
    r, start, sweep = (c.finite(t, w) for t, w in zip(v[5:8], ("radius", "start angle", "sweep")))
    if r <= 0:
        raise c.error(f"the radius must be positive, got {r:g}")
    if start < 0 or not 0 < sweep <= 360:
        raise c.error(f"the start angle must be zero or positive and the sweep lie in (0, 360] "
                      f"degrees (as gprMax 4.0.1 requires), got {start:g} and {sweep:g}")
    b.check_point(cx, cy, "sector centre", c.where)
    b.require_material(v[8], c.where)
    smoothing = c.flag(v[9]) if len(v) == 10 else True
    b.model.geometry.append(Sector(cx, cy, r, start, sweep, v[8], smoothing))


def edge(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#edge: x0 y0 z0 x1 y1 z1 material``: in TMz only a z-directed edge (one Ez node)."""
    v = c.count((7,), "x0 y0 z0 x1 y1 z1 material")
    x0, y0, z0, x1, y1, z1 = gv.box_range(b, c, v[:6], ("x0", "y0", "z0", "x1", "y1", "z1"))
    i = [b.check_point(x, y, f"edge {e}", c.where) for x, y, e in ((x0, y0, "start"), (x1, y1, "end"))]
    if i[0] != i[1]:
        raise c.error("in a 2-D TMz model an edge must run along z (x0 == x1 and y0 == y1): "
                      "an edge along x or y sets an E component TMz does not have, with no "
                      "effect (gprMax 4.0.1 refuses it too)")
    _span_z(b, c, z0, z1, "edge")
    b.require_material(v[6], c.where)
    b.model.geometry.append(NodeLine(x0, y0, x0, y0, v[6]))


def plate(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#plate: x0 y0 z0 x1 y1 z1 material``: normal to x or y, a line of Ez nodes."""
    v = c.count((7,), "x0 y0 z0 x1 y1 z1 material")
    x0, y0, z0, x1, y1, z1 = gv.box_range(b, c, v[:6], ("x0", "y0", "z0", "x1", "y1", "z1"))
    i0 = b.check_point(x0, y0, "plate lower corner", c.where)
    i1 = b.check_point(x1, y1, "plate upper corner", c.where)
    flat = [a == e for a, e in zip(i0, i1)]
    if round_half_down(z0 / b.dz) == round_half_down(z1 / b.dz):
        raise c.error("in a 2-D TMz model a plate normal to z lies on the model's z walls and "
                      "has no effect (gprMax 4.0.1 refuses it too): use a plate normal to x or y")
    if flat.count(True) != 1:
        raise c.error("a plate must be flat in exactly one of x or y (x0 == x1 or y0 == y1)")
    if any(e < a for a, e in zip(i0, i1)):
        raise c.error("the plate's lower corner lies above its upper corner")
    _span_z(b, c, z0, z1, "plate")
    b.require_material(v[6], c.where)
    b.model.geometry.append(NodeLine(x0, y0, x1, y1, v[6]))


# --------------------------------------------------------------------------- study

_STUDY_COLUMNS = ("case_id", "object_id", "x_m", "y_m", "z_m")


def _object_ids(b: ModelBuilder) -> dict[str, tuple[str, int]]:
    """gprMax's default ids of the sources and receivers: command name and 1-based order."""
    ids: dict[str, tuple[str, int]] = {}
    counts: dict[str, int] = {}
    names = {"hertzian": "hertzian_dipole", "magnetic": "magnetic_dipole", "voltage": "voltage_source"}
    for k, s in enumerate(b.model.sources):
        n = counts[s.kind] = counts.get(s.kind, 0) + 1
        ids[f"{names[s.kind]}_{n}"] = ("src", k)
    for k in range(len(b.model.receivers)):
        ids[f"rx_{k + 1}"] = ("rx", k)
    return ids


def _study_rows(path: Path, where: Where) -> list[dict[str, str]]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
            header = rows[0].keys() if rows else []
    except FileNotFoundError:
        raise where.error(f"study file '{path}' not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise where.error(f"cannot read study file '{path}' ({e})") from None
    if not rows:
        raise where.error(f"study file '{path}' has no cases")
    if tuple(header) != _STUDY_COLUMNS:
        raise where.error(f"study file '{path}': a GPR study needs the columns "
                          f"{','.join(_STUDY_COLUMNS)}, got {','.join(str(h) for h in header)}")
    return rows


def study(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#study: gpr file.csv``: one trace per case, giving absolute (x, y, z) metres of
    the listed sources and receivers. As in gprMax 4.0.1, a receiver a case does not list
    keeps its position and a source it does not list is off in that case."""
    v = c.count((2,), "kind file")
    if v[0].lower() != "gpr":
        raise c.error(f"only GPR acquisition studies ('gpr') are supported; '{v[0]}' studies "
                      f"drive ports or plane waves, {_OUT_OF_SCOPE}")
    base = Path(b.source).parent if b.source and not b.source.startswith("<") else Path(".")
    path = Path(v[1]) if Path(v[1]).is_absolute() else base / v[1]
    ids = _object_ids(b)
    cases: dict[str, tuple[list, list]] = {}
    for k, row in enumerate(_study_rows(path, c.where), 2):
        where = Where(f"{c.where.prefix}: {path}:{k}", c.where.suffix)
        if row["object_id"] not in ids:
            raise where.error(f"unknown object '{row['object_id']}' (known: {', '.join(ids)})")
        try:
            x, y, z = (float(row[n]) for n in _STUDY_COLUMNS[2:])
        except (TypeError, ValueError):
            raise where.error("x_m, y_m and z_m must be numbers") from None
        if not all(math.isfinite(t) for t in (x, y, z)):
            raise where.error("positions must be finite (use z_m = 0 in a TM model)")
        gv.check_z_node(b, c, z, "study position")
        what, idx = ids[row["object_id"]]
        b.check_point(x, y, "study position", where)
        pos = cases.setdefault(row["case_id"], ([None] * len(b.model.sources),
                                                [(r.x, r.y) for r in b.model.receivers]))
        pos[0 if what == "src" else 1][idx] = (x, y)
    b.model.trace_positions = [(tuple(s), tuple(r)) for s, r in cases.values()]


def surface_water(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#add_surface_water: x0 y0 z0 x1 y1 z1 depth fractal_box_id``: fill the valleys of
    a rough face up to ``depth`` (a coordinate along the face's normal, m) with water."""
    v = c.count((8,), "x0 y0 z0 x1 y1 z1 depth fractal_box_id")
    x0, y0, z0, x1, y1, z1 = gv.surface_range(b, c, v[:6])
    gv.check_z_span(b, c, z0, z1, "surface water")
    b.add_surface_water(x0, y0, x1, y1, c.finite(v[6], "water depth"), v[7], c.where)


def grass(b: ModelBuilder, c: gv.Cmd) -> None:
    """``#add_grass: x0 y0 z0 x1 y1 z1 D lower upper blades fractal_box_id [seed]``: blades
    of grass on the x+ or y+ face of a fractal box, their tips between the ``lower`` and
    ``upper`` heights (coordinates along the face's normal, m), roots into the box. acgpr
    draws its own blades with gprMax 4.0.1's measured distributions (the builder's
    ``_plan_grass``; docs/gprmax_commands.md says what matches)."""
    v = c.count((11, 12), "x0 y0 z0 x1 y1 z1 D lower upper n_blades fractal_box_id [seed]")
    x0, y0, z0, x1, y1, z1 = gv.surface_range(b, c, v[:6])
    gv.check_z_span(b, c, z0, z1, "grass")
    dim, lo, hi = (c.finite(t, w) for t, w in zip(v[6:9], ("fractal dimension", "lower height limit",
                                                           "upper height limit")))
    blades = c.integer(v[9], "number of blades")
    seed = c.integer(v[11], "seed") if len(v) == 12 else None
    b.add_grass(x0, y0, x1, y1, dim, (lo, hi), blades, v[10], seed, c.where)


SINGLE_HANDLERS = {"#time_step_stability_factor": stability_factor,
                   "#pml_formulation": pml_formulation}
MULTI_HANDLERS = {"#add_dispersion_lorentz": lorentz, "#add_dispersion_drude": drude,
                  "#material_range": material_range, "#material_list": material_list,
                  "#excitation_file": excitation_file, "#magnetic_dipole": magnetic_dipole,
                  "#voltage_source": voltage_source, "#rx_array": rx_array, "#pml_cfs": pml_cfs}
GEOMETRY_HANDLERS = {"#triangle": triangle, "#cylindrical_sector": cylindrical_sector,
                     "#edge": edge, "#plate": plate, "#add_surface_water": surface_water,
                     "#add_grass": grass}
