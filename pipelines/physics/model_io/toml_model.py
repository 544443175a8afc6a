"""acgpr's native TOML form of a 2-D TMz model (read with :mod:`tomllib`).

One table (or array entry) per thing, mirroring the gprMax commands; SI units (metres,
seconds, S/m, Hz)::

    title = "A-scan of a PEC cylinder"
    domain = [0.24, 0.21]          # metres, x and y        (#domain, without z)
    cell = [0.002, 0.002]          # metres                 (#dx_dy_dz, without z)
    time_window = 3e-9             # seconds; or  iterations = 637  (#time_window)
    pml_cells = 10                 # optional, default 10
    src_step = [0.002, 0.0]        # optional, metres per trace (#src_steps)
    rx_step = [0.002, 0.0]         # optional (#rx_steps)

    [[material]]                   # #material (+ #add_dispersion_debye)
    name = "half_space"
    eps_r = 6.0                    # default 1
    sigma = 0.0                    # S/m, default 0
    debye = [[2.5, 1e-10]]         # optional: [delta_eps, tau] per pole
    pec = false                    # optional

    [[soil]]                       # #soil_peplinski
    name = "loam"
    sand = 0.5
    clay = 0.5
    bulk_density = 2.0             # g/cm^3
    sand_density = 2.66            # g/cm^3
    water = [0.001, 0.25]          # volumetric water fraction range

    [[waveform]]                   # #waveform
    name = "pulse"
    kind = "ricker"
    amplitude = 1.0                # default 1
    frequency = 1.5e9

    [[source]]                     # #hertzian_dipole (z-polarised)
    x = 0.1
    y = 0.17
    waveform = "pulse"

    [[receiver]]                   # #rx
    x = 0.14
    y = 0.17

    # Geometry: ONE array, laid down in file order (a later entry overrides an earlier one).
    [[geometry]]
    type = "box"                   # #box
    x0 = 0.0
    y0 = 0.0
    x1 = 0.24
    y1 = 0.17
    material = "half_space"
    smoothing = true               # optional, default true

    [[geometry]]
    type = "cylinder"              # #cylinder (along z)
    cx = 0.12
    cy = 0.08
    radius = 0.01
    material = "pec"
    smoothing = true               # optional, default true

    [[geometry]]
    type = "fractal_box"           # #fractal_box
    id = "soil_box"
    x0 = 0.0
    y0 = 0.0
    x1 = 0.24
    y1 = 0.17
    dimension = 1.5
    weights = [1.0, 1.0, 1.0]      # optional, default [1, 1, 1]  (wx, wy, wz)
    n_materials = 20
    soil = "loam"                  # or  material = "name"  with n_materials = 1
    seed = 42                      # optional (absent: a new field every read)
    smoothing = false              # optional, default false (as gprMax)

    [[geometry]]
    type = "surface_roughness"     # #add_surface_roughness (not an object by itself)
    fractal_box = "soil_box"
    x0 = 0.0                       # a line on an outer face of the box (here its top)
    y0 = 0.17
    x1 = 0.24
    y1 = 0.17
    dimension = 1.5
    weights = [1.0, 1.0]           # optional, default [1, 1]
    limits = [0.16, 0.18]          # metres along the face's normal
    seed = 7                       # optional

Unknown keys are errors that name the key and the table.
"""

from __future__ import annotations

import math
import tomllib
from typing import Any, Optional

from pipelines.physics.model import (
    Box,
    Cylinder,
    DebyePole,
    Material,
    Model,
    ModelError,
)

from .builder import ModelBuilder, Where

_TOP_KEYS = ("title", "domain", "cell", "time_window", "iterations", "pml_cells", "src_step",
             "rx_step", "material", "soil", "waveform", "source", "receiver", "geometry")
_TABLE_KEYS = {
    "material": ("name", "eps_r", "sigma", "debye", "pec"),
    "soil": ("name", "sand", "clay", "bulk_density", "sand_density", "water"),
    "waveform": ("name", "kind", "amplitude", "frequency"),
    "source": ("x", "y", "waveform", "polarisation"),
    "receiver": ("x", "y"),
}
_GEOMETRY_KEYS = {
    "box": ("type", "x0", "y0", "x1", "y1", "material", "smoothing"),
    "cylinder": ("type", "cx", "cy", "radius", "material", "smoothing"),
    "fractal_box": ("type", "id", "x0", "y0", "x1", "y1", "dimension", "weights",
                    "n_materials", "soil", "material", "seed", "smoothing"),
    "surface_roughness": ("type", "fractal_box", "x0", "y0", "x1", "y1", "dimension",
                          "weights", "limits", "seed"),
}
_MISSING = object()


# --------------------------------------------------------------------------- typed access


class _Table:
    """A TOML table with typed getters whose errors name the table and key."""

    def __init__(self, data: Any, where: Where, allowed: tuple[str, ...]):
        if not isinstance(data, dict):
            raise where.error(f"expected a table, got {type(data).__name__}")
        self.data = data
        self.where = where
        for key in data:
            if key not in allowed:
                raise where.error(f"unknown key '{key}' (allowed: {', '.join(allowed)})")

    def _raw(self, key: str, default: Any) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise self.where.error(f"missing key '{key}'")
        return default

    def has(self, key: str) -> bool:
        return key in self.data

    def num(self, key: str, default: Any = _MISSING) -> float:
        v = self._raw(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.where.error(f"'{key}' must be a number, got {v!r}")
        v = _float(v, key, self.where)
        if math.isnan(v):
            raise self.where.error(f"'{key}' must be a number, got nan")
        return v

    def integer(self, key: str, default: Any = _MISSING) -> int:
        v = self._raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.where.error(f"'{key}' must be an integer, got {v!r}")
        return v

    def opt_integer(self, key: str) -> Optional[int]:
        return self.integer(key) if key in self.data else None

    def string(self, key: str, default: Any = _MISSING) -> str:
        v = self._raw(key, default)
        if not isinstance(v, str):
            raise self.where.error(f"'{key}' must be a string, got {v!r}")
        return v

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        v = self._raw(key, default)
        if not isinstance(v, bool):
            raise self.where.error(f"'{key}' must be true or false, got {v!r}")
        return v

    def numbers(self, key: str, n: int, default: Any = _MISSING) -> tuple[float, ...]:
        v = self._raw(key, default)
        if (not isinstance(v, (list, tuple)) or len(v) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            raise self.where.error(f"'{key}' must be an array of {n} numbers, got {v!r}")
        out = tuple(_float(x, key, self.where) for x in v)
        if any(math.isnan(x) for x in out):
            raise self.where.error(f"'{key}' must be an array of {n} numbers, got {v!r}")
        return out

    def array_of_tables(self, key: str) -> list:
        v = self.data.get(key, [])
        if not isinstance(v, list):
            raise self.where.error(f"'{key}' must be an array of tables ([[{key}]]), got {v!r}")
        return v


def _float(v, key: str, where: Where) -> float:
    try:
        return float(v)
    except OverflowError:  # a TOML integer beyond the float range
        raise where.error(f"'{key}' must be a number within +-1.8e308, got an integer of "
                          f"{len(str(abs(v)))} digits") from None


def _entry_where(source: str, table: str, i: int, data: Any, label: str = "name") -> Where:
    tag = ""
    if isinstance(data, dict) and isinstance(data.get(label), str):
        tag = f" '{data[label]}'"
    return Where(f"{source}: [[{table}]] #{i}{tag}")


# --------------------------------------------------------------------------- reader


def parse_toml(text: str, source: str = "<string>", max_memory: Optional[int] = None) -> Model:
    """Parse acgpr's TOML model form into a :class:`Model`.

    max_memory: bytes that realising fractal boxes may use (None: the default share of the
    available memory, :func:`pipelines.physics.resources.memory_limit`)."""
    data = _load_toml(text, source)
    top = _Table(data, Where(f"{source}: top level"), _TOP_KEYS)
    b = ModelBuilder(source, max_memory)
    _read_grid(top, b, source)
    _read_run_settings(top, b, source)
    _read_entries(top, b, source)
    _read_geometry(top, b, source)
    return b.finish()


def _load_toml(text: str, source: str) -> dict:
    """The TOML document of ``text``; ModelError naming ``source`` when it is not TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ModelError(f"{source}: invalid TOML: {e}") from None


def _key_where(source: str, key: str) -> Where:
    """Where a top-level key's errors point: ``source: key 'key'``."""
    return Where(f"{source}: key '{key}'")


def _read_grid(top: _Table, b: ModelBuilder, source: str) -> None:
    """The required ``domain`` and ``cell`` (metres, x and y) into ``b``."""
    data = top.data
    for key in ("domain", "cell"):
        if key not in data:
            raise ModelError(f"{source}: missing required key '{key}' "
                             "(a model needs domain, cell and time_window)")
    domain = _Table({"domain": data["domain"]}, _key_where(source, "domain"), ("domain",)).numbers("domain", 2)
    cell = _Table({"cell": data["cell"]}, _key_where(source, "cell"), ("cell",)).numbers("cell", 2)
    b.set_grid(domain, cell, _key_where(source, "domain"), _key_where(source, "cell"))


def _read_run_settings(top: _Table, b: ModelBuilder, source: str) -> None:
    """The time window (exactly one of ``time_window`` in seconds or ``iterations``) and the
    optional ``title``, ``pml_cells``, ``src_step`` and ``rx_step`` (metres per trace) into ``b``."""
    data = top.data
    has_t, has_i = "time_window" in data, "iterations" in data
    if has_t == has_i:
        raise ModelError(f"{source}: give exactly one of 'time_window' (seconds) or 'iterations'")
    if has_t:
        b.set_time_window(_key_where(source, "time_window"), seconds=top.num("time_window"))
    else:
        b.set_time_window(_key_where(source, "iterations"), iterations=top.integer("iterations"))
    if "title" in data:
        b.set_title(top.string("title"))
    if "pml_cells" in data:
        b.set_pml(top.integer("pml_cells"), _key_where(source, "pml_cells"))
    for key, which in (("src_step", "src"), ("rx_step", "rx")):
        if key in data:
            b.set_step(which, top.numbers(key, 2), _key_where(source, key))


def _read_entries(top: _Table, b: ModelBuilder, source: str) -> None:
    """The ``[[material]]``, ``[[soil]]``, ``[[waveform]]``, ``[[source]]`` and ``[[receiver]]``
    arrays, in that order, into ``b``."""
    for i, d in enumerate(top.array_of_tables("material"), 1):
        _read_material(d, _entry_where(source, "material", i, d), b)
    for i, d in enumerate(top.array_of_tables("soil"), 1):
        _read_soil(d, _entry_where(source, "soil", i, d), b)
    for i, d in enumerate(top.array_of_tables("waveform"), 1):
        _read_waveform(d, _entry_where(source, "waveform", i, d), b)
    for i, d in enumerate(top.array_of_tables("source"), 1):
        _read_source(d, _entry_where(source, "source", i, None), b)  # a source has no name
    for i, d in enumerate(top.array_of_tables("receiver"), 1):
        _read_receiver(d, _entry_where(source, "receiver", i, d), b)


def _read_material(d: Any, w: Where, b: ModelBuilder) -> None:
    """One ``[[material]]`` table (eps_r default 1, sigma in S/m default 0, Debye poles, pec)."""
    t = _Table(d, w, _TABLE_KEYS["material"])
    poles = _debye_poles(t, w) if t.has("debye") else []
    b.add_material(Material(t.string("name"), t.num("eps_r", 1.0), t.num("sigma", 0.0),
                            tuple(poles), t.boolean("pec", False)), w)


def _debye_poles(t: _Table, w: Where) -> list[DebyePole]:
    """The poles of a material's ``debye`` array, one ``[delta_eps, tau (s)]`` pair each."""
    raw = t.data["debye"]
    if not isinstance(raw, list):
        raise w.error(f"'debye' must be an array of [delta_eps, tau] pairs, got {raw!r}")
    return [DebyePole(*_Table({"debye": p}, w, ("debye",)).numbers("debye", 2)) for p in raw]


def _read_soil(d: Any, w: Where, b: ModelBuilder) -> None:
    """One ``[[soil]]`` table (Peplinski soil: fractions, densities in g/cm^3, water range)."""
    t = _Table(d, w, _TABLE_KEYS["soil"])
    lo, hi = t.numbers("water", 2)
    b.add_soil(t.string("name"), t.num("sand"), t.num("clay"), t.num("bulk_density"),
               t.num("sand_density"), lo, hi, w)


def _read_waveform(d: Any, w: Where, b: ModelBuilder) -> None:
    """One ``[[waveform]]`` table (amplitude default 1, frequency in Hz)."""
    t = _Table(d, w, _TABLE_KEYS["waveform"])
    b.add_waveform(t.string("kind"), t.num("amplitude", 1.0), t.num("frequency"),
                   t.string("name"), w)


def _read_source(d: Any, w: Where, b: ModelBuilder) -> None:
    """One ``[[source]]`` table: a z-polarised Hertzian dipole at (x, y) metres."""
    t = _Table(d, w, _TABLE_KEYS["source"])
    pol = t.string("polarisation", "z")
    if pol.lower() != "z":
        raise w.error(f"only z-polarised sources are possible in a 2-D TMz model, got '{pol}'")
    b.add_source(t.num("x"), t.num("y"), t.string("waveform"), w)


def _read_receiver(d: Any, w: Where, b: ModelBuilder) -> None:
    """One ``[[receiver]]`` table at (x, y) metres."""
    t = _Table(d, w, _TABLE_KEYS["receiver"])
    b.add_receiver(t.num("x"), t.num("y"), w)


def _read_geometry(top: _Table, b: ModelBuilder, source: str) -> None:
    """The ``[[geometry]]`` array into ``b``, in file order (a later entry overrides an earlier one)."""
    for i, d in enumerate(top.array_of_tables("geometry"), 1):
        kind = d.get("type") if isinstance(d, dict) else None
        w = Where(f"{source}: [[geometry]] #{i}" + (f" ({kind})" if isinstance(kind, str) else ""))
        if not isinstance(kind, str) or kind not in _GEOMETRY_KEYS:
            raise w.error(f"'type' must be one of {', '.join(_GEOMETRY_KEYS)}, got {kind!r}")
        _GEOMETRY_READERS[kind](_Table(d, w, _GEOMETRY_KEYS[kind]), w, b)


def _read_box(t: _Table, w: Where, b: ModelBuilder) -> None:
    """A ``box`` entry: corners (x0, y0), (x1, y1) in metres."""
    b.add_box(t.num("x0"), t.num("y0"), t.num("x1"), t.num("y1"), t.string("material"),
              t.boolean("smoothing", True), w)


def _read_cylinder(t: _Table, w: Where, b: ModelBuilder) -> None:
    """A ``cylinder`` entry: centre (cx, cy) and radius in metres."""
    b.add_cylinder(t.num("cx"), t.num("cy"), t.num("radius"), t.string("material"),
                   t.boolean("smoothing", True), w)


def _read_fractal_box(t: _Table, w: Where, b: ModelBuilder) -> None:
    """A ``fractal_box`` entry: a box of a soil's (or one material's) fractal mixture."""
    if t.has("soil") == t.has("material"):
        raise w.error("give exactly one of 'soil' or 'material'")
    mix = t.string("soil") if t.has("soil") else t.string("material")
    n = t.integer("n_materials", _MISSING if t.has("soil") else 1)
    b.add_fractal_box(t.num("x0"), t.num("y0"), t.num("x1"), t.num("y1"),
                      t.num("dimension"), t.numbers("weights", 3, (1.0, 1.0, 1.0)),  # type: ignore[arg-type]
                      n, mix, t.string("id"), t.opt_integer("seed"),
                      t.boolean("smoothing", False), w)


def _read_surface_roughness(t: _Table, w: Where, b: ModelBuilder) -> None:
    """A ``surface_roughness`` entry: a rough line on an outer face of a fractal box."""
    b.add_surface_roughness(t.num("x0"), t.num("y0"), t.num("x1"), t.num("y1"),
                            t.num("dimension"), t.numbers("weights", 2, (1.0, 1.0)),  # type: ignore[arg-type]
                            t.numbers("limits", 2), t.string("fractal_box"),  # type: ignore[arg-type]
                            t.opt_integer("seed"), w)


#: the reader of each geometry ``type`` (the keys of :data:`_GEOMETRY_KEYS`)
_GEOMETRY_READERS = {"box": _read_box, "cylinder": _read_cylinder, "fractal_box": _read_fractal_box,
                     "surface_roughness": _read_surface_roughness}


# --------------------------------------------------------------------------- writer


def _s(text: str) -> str:
    out = ['"']
    for ch in text:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _f(v: float) -> str:
    return repr(float(v))


def _pair(p) -> str:
    return f"[{_f(p[0])}, {_f(p[1])}]"


def write_toml(model: Model) -> str:
    """The TOML text of ``model``; :func:`parse_toml` reads it back to an equal model.

    Raises ModelError for geometry that has no TOML form (Mask, MaterialMap: a realised
    fractal box cannot be written back as its recipe).
    """
    for k, g in enumerate(model.geometry, 1):
        if not isinstance(g, (Box, Cylinder)):
            raise ModelError(f"geometry object {k} ({type(g).__name__}) cannot be written to TOML")
    lines = [
        f"title = {_s(model.title)}",
        f"domain = {_pair(model.domain)}",
        f"cell = {_pair(model.cell)}",
        f"time_window = {_f(model.time_window)}",
        f"pml_cells = {int(model.pml_cells)}",
        f"src_step = {_pair(model.src_step)}",
        f"rx_step = {_pair(model.rx_step)}",
    ]
    for m in model.materials.values():
        lines += ["", "[[material]]", f"name = {_s(m.name)}", f"eps_r = {_f(m.eps_r)}",
                  f"sigma = {_f(m.sigma)}"]
        if m.poles:
            lines.append("debye = [" + ", ".join(f"[{_f(p.delta_eps)}, {_f(p.tau)}]"
                                                 for p in m.poles) + "]")
        if m.pec:
            lines.append("pec = true")
    for wf in model.waveforms.values():
        lines += ["", "[[waveform]]", f"name = {_s(wf.name)}", f"kind = {_s(wf.kind)}",
                  f"amplitude = {_f(wf.amplitude)}", f"frequency = {_f(wf.frequency)}"]
    for src in model.sources:
        lines += ["", "[[source]]", f"x = {_f(src.x)}", f"y = {_f(src.y)}",
                  f"waveform = {_s(src.waveform)}"]
    for rx in model.receivers:
        lines += ["", "[[receiver]]", f"x = {_f(rx.x)}", f"y = {_f(rx.y)}"]
    for g in model.geometry:
        if isinstance(g, Box):
            lines += ["", "[[geometry]]", 'type = "box"', f"x0 = {_f(g.x0)}", f"y0 = {_f(g.y0)}",
                      f"x1 = {_f(g.x1)}", f"y1 = {_f(g.y1)}", f"material = {_s(g.material)}",
                      f"smoothing = {'true' if g.smoothing else 'false'}"]
        else:
            lines += ["", "[[geometry]]", 'type = "cylinder"', f"cx = {_f(g.cx)}",
                      f"cy = {_f(g.cy)}", f"radius = {_f(g.radius)}",
                      f"material = {_s(g.material)}",
                      f"smoothing = {'true' if g.smoothing else 'false'}"]
    return "\n".join(lines) + "\n"
