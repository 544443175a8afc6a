"""Reader for gprMax 4.0.1 ``.in`` model files (2-D TMz subset).

The file is *parsed*, never executed: ``#python:`` blocks and ``#include_file`` are
refused. Commands are read the way gprMax reads them:

* a line starting with ``##`` is a comment, blank lines are skipped, and any other line
  that does not start with ``#`` is ignored;
* a command is ``#name: values``; the first ``:`` ends the name and at least one space
  must follow it (``#title:`` takes the rest of the line verbatim);
* single-use commands (#domain, #domain_mode, #dx_dy_dz, #time_window, #title,
  #pml_cells, #src_steps, #rx_steps) may appear once; the others any number of times;
* as in gprMax, the order of the non-geometry commands in the file does not matter
  (a #material may follow the #box that uses it); geometry objects are laid down in
  file order, a later object overriding an earlier one;
* commands that only choose gprMax's extra outputs or its run settings (#geometry_view,
  #geometry_objects_write, #snapshot, #output_dir, #num_threads, #omp_threads and gprMax
  3's #messages) do not change the simulated fields: they are skipped with one
  :class:`ModelFileWarning` per command name. gprMax 4.0.1 commands acgpr refuses
  (:data:`.gprmax_extra.REFUSED_COMMANDS`: ports, plane waves, 3-D solids, ...) are an
  error giving the reason; any other unknown name is an "unsupported command" error.
* the gprMax 4.0.1 commands beyond the classic GPR subset (shapes, Lorentz / Drude poles,
  material lists and ranges, voltage and magnetic sources, excitation files, receiver
  arrays, PML options, #study) are read by :mod:`.gprmax_extra`; docs/gprmax_commands.md
  lists every command and what acgpr does with it.

Two forms of a 2-D TMz model are read, and give the same :class:`Model`:

* the legacy form: a #domain one cell thick in z (``#domain: 0.24 0.21 0.002`` with
  dz = 0.002), no #domain_mode (or ``#domain_mode: 3D``, which gprMax also runs as 2-D
  TMz when z is one cell thick);
* the gprMax 4 form: ``#domain_mode: TM`` (TM, TE or 3D, any case) and ``inf`` as the
  z size of #domain, which then stands for one cell (``inf`` there without
  #domain_mode means TM too). ``TE``, and ``inf`` on x or y (a model invariant along
  x or y), are refused: acgpr simulates 2-D TMz only.

In a coordinate, ``inf`` (either sign) is resolved as gprMax resolves it: the lower
corner of a range (#box, #cylinder, #fractal_box, #add_surface_roughness) goes to 0 and
the upper corner to the domain's extent on that axis (dz in z); a single point
(#hertzian_dipole, #rx) goes to 0 for ``-inf`` and to the extent for ``inf`` in x and
y, and to z = 0 in z; a rough surface's flat axis, when given as ``inf``, is resolved
like a single point.

Coordinates stay in metres in the resulting :class:`~pipelines.physics.model.Model`;
the checks here use gprMax's rule for turning a coordinate into a cell index (nearest
index, exact halves rounded down) and call a point "outside the domain" when that index
is < 0 or > the number of cells.

The values are handed command by command to :class:`.builder.ModelBuilder` (the checks shared
with the TOML reader); each command has its own handler (:data:`MULTI_HANDLERS`,
:data:`GEOMETRY_HANDLERS`).
"""

from __future__ import annotations

import math
import warnings
from typing import Optional


from pipelines.physics.cells import round_half_down
from pipelines.physics.model import DebyePole, Material, Model, ModelError

from .builder import ModelBuilder, Where, finite_value
from .gprmax_values import (Cmd, ModelFileWarning, box_range, check_z_node, check_z_range, check_z_span, coords,
                            resolve_point, start_stop, surface_range)

SINGLE_COMMANDS = ("#title", "#domain", "#domain_mode", "#dx_dy_dz", "#time_window",
                   "#pml_cells", "#src_steps", "#rx_steps", "#time_step_stability_factor",
                   "#pml_formulation", "#study")
MULTI_COMMANDS = ("#material", "#add_dispersion_debye", "#soil_peplinski", "#waveform",
                  "#hertzian_dipole", "#rx", "#add_dispersion_lorentz", "#add_dispersion_drude",
                  "#material_range", "#material_list", "#excitation_file", "#magnetic_dipole",
                  "#voltage_source", "#rx_array", "#pml_cfs")
GEOMETRY_COMMANDS = ("#box", "#cylinder", "#fractal_box", "#add_surface_roughness", "#triangle",
                     "#cylindrical_sector", "#edge", "#plate", "#add_surface_water", "#add_grass")
SUPPORTED_COMMANDS = SINGLE_COMMANDS + MULTI_COMMANDS + GEOMETRY_COMMANDS
REQUIRED_COMMANDS = ("#domain", "#dx_dy_dz", "#time_window")

_TRACES_ONLY = "acgpr writes receiver traces only"
_RUN_SETTING = "a gprMax run setting that does not change the simulated fields"
# Commands that change no field value: skipped, with a ModelFileWarning naming the lines.
IGNORED_COMMANDS = {
    "#geometry_view": _TRACES_ONLY,
    "#geometry_objects_write": _TRACES_ONLY,
    "#snapshot": _TRACES_ONLY,
    "#output_dir": _TRACES_ONLY,
    "#num_threads": _RUN_SETTING,
    "#omp_threads": _RUN_SETTING,
    "#messages": _RUN_SETTING + " (gprMax 3)",
}
DOMAIN_MODES = ("TM", "TE", "3D")

_NEVER_EXECUTED = "acgpr parses model files and never executes them"


# --------------------------------------------------------------------------- .in reader


def _scan(text: str, source: str) -> tuple[list[Cmd], dict[str, list[int]]]:
    """The commands of ``text``, and the line numbers of each ignored command name."""
    cmds = []
    ignored: dict[str, list[int]] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.rstrip()
        if raw.startswith("##") or not line or not line.startswith("#"):
            continue
        head = line.split(":", 1)[0].strip()
        if head in ("#python", "#end_python"):
            raise ModelError(f"{source}:{lineno}: '#python' blocks are not supported: "
                             f"{_NEVER_EXECUTED}: '{line}'")
        if head == "#include_file":
            raise ModelError(f"{source}:{lineno}: '#include_file' is not supported: {_NEVER_EXECUTED} "
                             f"and reads no other files: '{line}'")
        where_line = Where(f"{source}:{lineno}", f": '{line}'")
        if ":" not in line:
            raise where_line.error(f"expected '#command: values' (no ':' after '{head}')")
        name, params = line.split(":", 1)
        why = _refusal(name)
        if why is not None:
            raise where_line.error(f"'{name}' is not supported: {why}")
        if name not in SUPPORTED_COMMANDS and name not in IGNORED_COMMANDS:
            raise where_line.error(f"unsupported command '{name}' "
                                   f"(supported: {', '.join(SUPPORTED_COMMANDS)})")
        if params.strip() and not params[0].isspace():
            raise Where(f"{source}:{lineno}: {name}", f": '{line}'").error(
                "there must be a space between ':' and the values")
        if name in IGNORED_COMMANDS:
            ignored.setdefault(name, []).append(lineno)
            continue
        cmds.append(Cmd(lineno, line, name, params.strip(),
                         Where(f"{source}:{lineno}: {name}", f": '{line}'")))
    return cmds, ignored


def _refusal(name: str) -> Optional[str]:
    from .gprmax_extra import refusal

    return refusal(name)


def _warn_ignored(ignored: dict[str, list[int]], source: str) -> None:
    for name, lines in ignored.items():
        warnings.warn(f"{source}:{', '.join(str(k) for k in lines)}: '{name}' ignored: "
                      f"{IGNORED_COMMANDS[name]}", ModelFileWarning, stacklevel=3)


def parse_gprmax(text: str, source: str = "<string>", max_memory: Optional[int] = None) -> Model:
    """Parse the text of a gprMax ``.in`` file into a :class:`Model` (never executes it).

    Each ignored output-only command name gives one :class:`ModelFileWarning`. max_memory:
    bytes that realising fractal boxes may use (None: the default share of the available
    memory, :func:`pipelines.physics.resources.memory_limit`)."""
    cmds, ignored = _scan(text, source)
    _warn_ignored(ignored, source)
    single: dict[str, Cmd] = {}
    multi: dict[str, list[Cmd]] = {name: [] for name in MULTI_COMMANDS}
    geometry: list[Cmd] = []
    for c in cmds:
        if c.name in SINGLE_COMMANDS:
            if c.name in single:
                raise c.error(f"may appear only once (first given on line {single[c.name].lineno})")
            single[c.name] = c
        elif c.name in MULTI_COMMANDS:
            multi[c.name].append(c)
        else:
            geometry.append(c)
    missing = [name for name in REQUIRED_COMMANDS if name not in single]
    if missing:
        raise ModelError(f"{source}: missing required command(s) {', '.join(missing)} "
                         f"(a model needs {', '.join(REQUIRED_COMMANDS)})")

    from . import gprmax_extra as gx

    b = ModelBuilder(source, max_memory)
    _grid(b, single["#domain"], single["#dx_dy_dz"], single.get("#domain_mode"))
    for name, handler in gx.SINGLE_HANDLERS.items():  # before the time window (dt)
        if name in single:
            handler(b, single[name])
    _time_window(b, single["#time_window"])
    if "#title" in single:
        b.set_title(single["#title"].params)
    if "#pml_cells" in single:
        _pml(b, single["#pml_cells"])
    for name, which in (("#src_steps", "src"), ("#rx_steps", "rx")):
        if name in single:
            _step(b, single[name], which)
    handlers = {**MULTI_HANDLERS, **gx.MULTI_HANDLERS}
    for name in MULTI_ORDER:  # materials before the poles and soils that use them, sources last
        for c in multi[name]:
            handlers[name](b, c)
    if "#study" in single:
        gx.study(b, single["#study"])
    shapes = {**GEOMETRY_HANDLERS, **gx.GEOMETRY_HANDLERS}
    for c in geometry:  # in file order: a later object overrides an earlier one
        shapes[c.name](b, c)
    return b.finish()


def _domain_mode(cm: Optional[Cmd]) -> Optional[str]:
    """The #domain_mode given (``TM`` or ``3D``), or None; TE and others are refused."""
    if cm is None:
        return None
    v = cm.count((1,), "the mode: TM, TE or 3D")
    mode = v[0].upper()
    if mode not in DOMAIN_MODES:
        raise cm.error(f"the domain mode must be 'TM', 'TE' or '3D', got '{v[0]}'")
    if mode == "TE":
        raise cm.error("2-D TE models are not supported: acgpr simulates 2-D TMz models only "
                       "(use '#domain_mode: TM' with 'inf' as the z size of #domain)")
    return mode


def _grid(b: ModelBuilder, cd: Cmd, cc: Cmd, cm: Optional[Cmd] = None) -> None:
    mode = _domain_mode(cm)
    dv = cd.count((3,), "x y z size in metres")
    cv = cc.count((3,), "dx dy dz in metres")
    sizes = [cd.num(t, f"domain size in {k}") for t, k in zip(dv, "xyz")]
    dx, dy, dz = (cc.finite(t, f"d{k}") for t, k in zip(cv, "xyz"))
    if dz <= 0:
        raise cc.error(f"cell size dz must be positive, got {dz:g}")
    inf_axes = ["xyz"[k] for k, s in enumerate(sizes) if math.isinf(s)]
    mode_line = f" (#domain_mode on line {cm.lineno})" if cm is not None else ""
    if len(inf_axes) > 1:
        raise cd.error(f"'inf' may stand for the size of one axis only (the invariant axis of "
                       f"a 2-D model), got it for {', '.join(inf_axes)}")
    if inf_axes and inf_axes[0] != "z":
        k = inf_axes[0]
        raise cd.error(f"'inf' as the {k} size makes a 2-D model invariant along {k}: acgpr "
                       f"supports 2-D TMz models only (put 'inf' as the z size)")
    if inf_axes and mode == "3D":
        raise cd.error(f"'inf' as the z size needs '#domain_mode: TM', not 3D{mode_line}")
    if not inf_axes and mode == "TM":
        raise cd.error(f"with '#domain_mode: TM'{mode_line} the z size of the domain must be "
                       f"'inf' (one cell), got {sizes[2]:g}")
    lx, ly = (finite_value(s, f"domain size in {k}", cd.where) for s, k in zip(sizes[:2], "xy"))
    lz = dz if inf_axes else sizes[2]  # TM: 'inf' stands for one cell
    if lz <= 0:
        raise cd.error(f"domain size in z must be positive, got {lz:g}")
    b.set_grid((lx, ly), (dx, dy), cd.where, cc.where)
    if round_half_down(lz / dz) != 1:
        raise cd.error(f"only 2-D TMz models (one cell in z) are supported; this domain is "
                       f"{round_half_down(lz / dz)} cells of {dz:g} m in z")
    b.dz = dz


def _time_window(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((1,), "seconds, or a whole number of iterations")
    token = v[0].lower()
    try:
        iterations = int(token)  # gprMax: an integer is a number of iterations
    except ValueError:
        b.set_time_window(c.where, seconds=c.num(token, "time window"))
    else:
        b.set_time_window(c.where, iterations=iterations)


def _pml(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((1, 6), "cells, or x0 y0 z0 xmax ymax zmax cells")
    cells = [c.integer(t, "PML cells") for t in v]
    if len(cells) == 6:
        in_plane = {cells[0], cells[1], cells[3], cells[4]}
        if len(in_plane) != 1:
            raise c.error("different PML thicknesses on the four in-plane sides are not "
                          "supported (x0, y0, xmax, ymax must be equal)")
    b.set_pml(cells[0], c.where)


# --------------------------------------------------------------------------- command handlers
# Each takes the builder and one command, reads its values and calls the builder.


def _step(b: ModelBuilder, c: Cmd, which: str) -> None:
    v = c.count((3,), "x y z step in metres")
    sx, sy, sz = (c.finite(t, k) for t, k in zip(v, "xyz"))
    if sz != 0:
        raise c.error("cannot step along z in a 2-D TMz model (z step must be 0)")
    b.set_step(which, (sx, sy), c.where)


def _material(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((5,), "eps_r sigma mu_r sigma* name")
    eps_r, sigma, mu_r, sigma_m = (c.num(t, w) for t, w in zip(v[:4], ("eps_r", "sigma", "mu_r", "sigma*")))
    if mu_r != 1 or sigma_m != 0:
        raise c.error("magnetic materials are not supported (mu_r must be 1 and sigma* 0)")
    b.add_material(Material(v[4], eps_r, sigma), c.where)


def _soil_peplinski(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((7,), "sand clay bulk_density sand_density mv_lo mv_hi name")
    nums = [c.finite(t, w) for t, w in zip(v[:6], ("sand fraction", "clay fraction", "bulk density",
                                                     "sand density", "lower water fraction",
                                                     "upper water fraction"))]
    b.add_soil(v[6], *nums, c.where)


def _debye(b: ModelBuilder, c: Cmd) -> None:
    v = c.values
    if not v:
        raise c.error("expected the number of poles, delta_eps tau per pole, then material names")
    n = c.integer(v[0], "number of poles")
    if n <= 0 or len(v) < 2 + 2 * n:
        raise c.error(f"expected a positive number of poles, then delta_eps and tau for "
                      f"each pole, then at least one material name ({2 + 2 * max(n, 1)} or "
                      f"more values), got {len(v)}")
    poles = [DebyePole(c.finite(v[1 + 2 * k], f"pole {k + 1} delta_eps"),
                       c.finite(v[2 + 2 * k], f"pole {k + 1} tau")) for k in range(n)]
    b.add_debye(poles, v[1 + 2 * n:], c.where)


def _waveform(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((4,), "kind amplitude frequency name")
    b.add_waveform(v[0], c.finite(v[1], "amplitude"), c.finite(v[2], "frequency"), v[3], c.where)


def _hertzian_dipole(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((5, 7), "polarisation x y z waveform [start stop]")
    if v[0].lower() != "z":
        raise c.error(f"only z-polarised sources are possible in a 2-D TMz model, got '{v[0]}'")
    x, y, z = resolve_point(b, coords(c, v[1:4], "xyz"), None)
    check_z_node(b, c, z, "source")
    if len(v) == 7:
        start_stop(b, c, v[5:7])
    b.add_source(x, y, v[4], c.where)


def _rx(b: ModelBuilder, c: Cmd) -> None:
    v = c.values
    if len(v) != 3 and len(v) < 5:
        raise c.error(f"expected 3 values (x y z) or at least 5 (x y z id outputs...), got {len(v)}")
    x, y, z = resolve_point(b, coords(c, v[:3], "xyz"), None)
    check_z_range(b, c, z, "receiver")
    b.add_receiver(x, y, c.where)


def _box(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((7, 8), "x0 y0 z0 x1 y1 z1 material [y|n]")
    x0, y0, z0, x1, y1, z1 = box_range(b, c, v[:6], ("x0", "y0", "z0", "x1", "y1", "z1"))
    check_z_span(b, c, z0, z1, "box")
    smoothing = c.flag(v[7]) if len(v) == 8 else True
    b.add_box(x0, y0, x1, y1, v[6], smoothing, c.where)


def _cylinder(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((8, 9), "x1 y1 z1 x2 y2 z2 radius material [y|n]")
    x1, y1, z1, x2, y2, z2 = box_range(b, c, v[:6], ("x1", "y1", "z1", "x2", "y2", "z2"))
    r = c.finite(v[6], "radius")
    if b.cell_of(x1, 0) != b.cell_of(x2, 0) or b.cell_of(y1, 1) != b.cell_of(y2, 1):
        raise c.error("in a 2-D model a cylinder must run along z (x1 == x2 and y1 == y2)")
    check_z_span(b, c, min(z1, z2), max(z1, z2), "cylinder")
    smoothing = c.flag(v[8]) if len(v) == 9 else True
    b.add_cylinder(x1, y1, r, v[7], smoothing, c.where)


def _fractal_box(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((13, 14, 15), "x0 y0 z0 x1 y1 z1 D wx wy wz n_materials soil_or_material id [seed] [y|n]")
    x0, y0, z0, x1, y1, z1 = box_range(b, c, v[:6], ("x0", "y0", "z0", "x1", "y1", "z1"))
    dim, wx, wy, wz = (c.finite(t, w) for t, w in zip(v[6:10], ("fractal dimension", "wx", "wy", "wz")))
    n = round_half_down(c.finite(v[10], "number of materials"))
    check_z_span(b, c, z0, z1, "fractal box")
    seed = c.integer(v[13], "seed") if len(v) >= 14 else None
    smoothing = c.flag(v[14]) if len(v) == 15 else False
    b.add_fractal_box(x0, y0, x1, y1, dim, (wx, wy, wz), n, v[11], v[12], seed, smoothing, c.where)


def _surface_roughness(b: ModelBuilder, c: Cmd) -> None:
    v = c.count((12, 13), "x0 y0 z0 x1 y1 z1 D w1 w2 lower upper fractal_box_id [seed]")
    x0, y0, z0, x1, y1, z1 = surface_range(b, c, v[:6])
    dim, w1, w2, lo, hi = (c.finite(t, w) for t, w in
                           zip(v[6:11], ("fractal dimension", "w1", "w2", "lower limit", "upper limit")))
    check_z_span(b, c, z0, z1, "rough surface")
    seed = c.integer(v[12], "seed") if len(v) == 13 else None
    b.add_surface_roughness(x0, y0, x1, y1, dim, (w1, w2), (lo, hi), v[11], seed, c.where)


MULTI_HANDLERS = {"#material": _material, "#soil_peplinski": _soil_peplinski, "#add_dispersion_debye": _debye,
                  "#waveform": _waveform, "#hertzian_dipole": _hertzian_dipole, "#rx": _rx}
#: The order the multi-use commands are applied in, whatever their order in the file.
MULTI_ORDER = ("#material", "#soil_peplinski", "#add_dispersion_debye", "#add_dispersion_lorentz",
               "#add_dispersion_drude", "#material_range", "#material_list", "#waveform",
               "#excitation_file", "#hertzian_dipole", "#magnetic_dipole", "#voltage_source",
               "#rx", "#rx_array", "#pml_cfs")
GEOMETRY_HANDLERS = {"#box": _box, "#cylinder": _cylinder, "#fractal_box": _fractal_box,
                     "#add_surface_roughness": _surface_roughness}
