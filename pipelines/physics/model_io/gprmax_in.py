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
  :class:`ModelFileWarning` per command name. Any other gprMax command acgpr does not
  model is an "unsupported command" error.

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

:class:`ModelBuilder` holds the checks shared with the TOML reader
(:mod:`pipelines.physics.model_io.toml_model`), including the realisation of fractal
boxes and rough surfaces into :class:`~pipelines.physics.model.MaterialMap` objects.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from pipelines.physics.model import (
    BUILTIN_MATERIALS,
    WAVEFORM_KINDS,
    Box,
    Cylinder,
    DebyePole,
    Material,
    MaterialMap,
    Model,
    ModelError,
    Receiver,
    Source,
    Waveform,
)

C0 = 299792458.0

SINGLE_COMMANDS = ("#title", "#domain", "#domain_mode", "#dx_dy_dz", "#time_window",
                   "#pml_cells", "#src_steps", "#rx_steps")
MULTI_COMMANDS = ("#material", "#add_dispersion_debye", "#soil_peplinski", "#waveform",
                  "#hertzian_dipole", "#rx")
GEOMETRY_COMMANDS = ("#box", "#cylinder", "#fractal_box", "#add_surface_roughness")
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


# --------------------------------------------------------------------------- helpers


class ModelFileWarning(UserWarning):
    """A model file command that acgpr reads but skips (it does not change the fields)."""


def round_half_down(value: float) -> int:
    """Nearest integer, exact halves rounded towards zero (gprMax's rule for coordinates,
    decimal ROUND_HALF_DOWN: 2.5 -> 2, -0.5 -> 0)."""
    a = abs(value)
    f = math.floor(a)
    r = int(f) + 1 if a - f > 0.5 else int(f)
    return -r if value < 0 else r


def cfl_dt(dx: float, dy: float) -> float:
    """The 2-D TMz time step at the CFL limit."""
    return 1.0 / (C0 * math.sqrt(1.0 / dx**2 + 1.0 / dy**2))


@dataclass(frozen=True)
class Where:
    """Where an item came from, for error messages: ``prefix: message suffix``."""

    prefix: str
    suffix: str = ""

    def error(self, message: str) -> ModelError:
        return ModelError(f"{self.prefix}: {message}{self.suffix}")


@dataclass
class _Soil:
    name: str
    params: tuple[float, float, float, float, float, float]  # sand clay rho_b rho_s mv_lo mv_hi
    where: Where


@dataclass
class _Surface:
    """A pending #add_surface_roughness, attached to a fractal box by id."""

    p0: tuple[int, int]  # cells (x, y)
    p1: tuple[int, int]
    dimension: float
    weights: tuple[float, float]
    limits: tuple[float, float]  # metres along the surface normal
    box_id: str
    seed: Optional[int]
    where: Where


@dataclass
class _FractalBox:
    start: tuple[int, int]  # cells
    stop: tuple[int, int]
    dimension: float
    weights: tuple[float, float, float]
    n: int
    materials: tuple[str, ...]
    use_material: bool  # a plain material (n == 1) instead of a soil
    box_id: str
    seed: Optional[int]
    smoothing: bool
    where: Where
    surfaces: list[_Surface] = field(default_factory=list)
    slot: int = -1  # index in model.geometry


def _finite(value: float, what: str, where: Where) -> float:
    if not math.isfinite(value):
        raise where.error(f"{what} must be a finite number, got {value!r}")
    return value


# --------------------------------------------------------------------------- builder


class ModelBuilder:
    """Checks and assembles a :class:`Model`; the readers feed it in a fixed order.

    Call :meth:`set_grid` first, then :meth:`set_time_window`, the other settings,
    materials, soils, dispersion, waveforms, sources, receivers, geometry (in file
    order) and finally :meth:`finish`.
    """

    def __init__(self, source: str):
        self.source = source
        self.model: Optional[Model] = None
        self.n: tuple[int, int] = (0, 0)
        self.soils: dict[str, _Soil] = {}
        self.fractal_boxes: dict[str, _FractalBox] = {}
        self.surfaces: list[_Surface] = []
        self.dz = 0.0  # the z cell of a .in file (the TOML form is purely 2-D)

    # ---- grid and settings

    def set_grid(self, domain: tuple[float, float], cell: tuple[float, float],
                 where_domain: Where, where_cell: Where) -> None:
        for k, d in zip("xy", cell):
            _finite(d, f"cell size d{k}", where_cell)
            if d <= 0:
                raise where_cell.error(f"cell size d{k} must be positive, got {d:g}")
        for k, length in zip("xy", domain):
            _finite(length, f"domain size in {k}", where_domain)
            if length <= 0:
                raise where_domain.error(f"domain size in {k} must be positive, got {length:g}")
        n = tuple(round_half_down(length / d) for length, d in zip(domain, cell))
        for k, nk, d in zip("xy", n, cell):
            if nk < 1:
                raise where_domain.error(f"the domain is smaller than one cell ({d:g} m) in {k}")
        # Keep the given lengths unless Python's round() (used by Model.shape) would
        # disagree with gprMax's half-down rounding; then store the snapped length.
        dom = tuple(length if round(length / d) == nk else nk * d
                    for length, d, nk in zip(domain, cell, n))
        self.n = (int(n[0]), int(n[1]))
        self.model = Model(domain=(float(dom[0]), float(dom[1])),
                           cell=(float(cell[0]), float(cell[1])), time_window=0.0)

    @property
    def dt(self) -> float:
        return cfl_dt(*self.model.cell)

    def set_time_window(self, where: Where, seconds: Optional[float] = None,
                        iterations: Optional[int] = None) -> None:
        dt = self.dt
        if iterations is not None:
            if iterations <= 0:
                raise where.error(f"the number of iterations must be positive, got {iterations}")
            if iterations == 1:
                raise where.error("a time window of 1 iteration (0 s) is shorter than one "
                                  f"time step ({dt:g} s at the CFL limit)")
            # gprMax: time window = (iterations - 1) * dt; keep ceil(T / dt) + 1 == iterations.
            seconds = (iterations - 1) * dt
            while seconds > 0 and math.ceil(seconds / dt) + 1 > iterations:
                seconds = math.nextafter(seconds, 0.0)
        assert seconds is not None
        _finite(seconds, "time window", where)
        if seconds <= 0:
            raise where.error(f"time window must be positive, got {seconds:g} s")
        if seconds < dt:
            raise where.error(f"time window {seconds:g} s is shorter than one time step "
                              f"({dt:g} s at the CFL limit)")
        self.model.time_window = float(seconds)

    def set_title(self, title: str) -> None:
        self.model.title = title

    def set_pml(self, cells: int, where: Where) -> None:
        if cells < 0:
            raise where.error(f"PML thickness must be zero or more cells, got {cells}")
        for k, nk in zip("xy", self.n):
            if 2 * cells >= nk:
                raise where.error(f"PML of {cells} cells on both sides does not fit the "
                                  f"{nk} cells of the domain in {k}")
        self.model.pml_cells = int(cells)

    def set_step(self, which: str, step: tuple[float, float], where: Where) -> None:
        for k, s in zip("xy", step):
            _finite(s, f"step in {k}", where)
        if which == "src":
            self.model.src_step = (float(step[0]), float(step[1]))
        else:
            self.model.rx_step = (float(step[0]), float(step[1]))

    # ---- points

    def cell_of(self, value: float, axis: int) -> int:
        return round_half_down(value / self.model.cell[axis])

    def check_point(self, x: float, y: float, what: str, where: Where) -> tuple[int, int]:
        """Cell indices of (x, y); raises when outside the domain (index < 0 or > n)."""
        cells = []
        for axis, (k, v) in enumerate(zip("xy", (x, y))):
            _finite(v, f"{what} {k}", where)
            i = self.cell_of(v, axis)
            if i < 0 or i > self.n[axis]:
                raise where.error(
                    f"{what} is outside the domain: {k} = {v:g} m is not within "
                    f"0 .. {self.model.domain[axis]:g} m")
            cells.append(i)
        return cells[0], cells[1]

    # ---- materials

    def add_material(self, material: Material, where: Where) -> None:
        name = material.name
        if not name:
            raise where.error("a material needs a name")
        if name in BUILTIN_MATERIALS:
            raise where.error(f"material '{name}' is built in and cannot be redefined")
        if name in self.model.materials:
            raise where.error(f"material '{name}' is defined more than once")
        if "+" in name:
            raise where.error(f"material name '{name}' must not contain '+' (use '_')")
        if not material.pec:
            _finite(material.eps_r, "relative permittivity", where)
            if material.eps_r < 1:
                raise where.error(f"relative permittivity must be 1 or more, got {material.eps_r:g}")
            if math.isnan(material.sigma) or material.sigma < 0:
                raise where.error(f"conductivity must be zero or positive, got {material.sigma:g}")
            if math.isinf(material.sigma):
                # gprMax: an infinite conductivity is a perfect electric conductor.
                material = Material(name, pec=True)
        self._check_poles(material.poles, where)
        self.model.materials[name] = material

    @staticmethod
    def _check_poles(poles: Sequence[DebyePole], where: Where) -> None:
        for k, p in enumerate(poles, 1):
            if not math.isfinite(p.delta_eps) or p.delta_eps <= 0:
                raise where.error(f"Debye pole {k}: delta_eps must be finite and positive, "
                                  f"got {p.delta_eps:g}")
            if not math.isfinite(p.tau) or p.tau <= 0:
                raise where.error(f"Debye pole {k}: tau must be finite and positive, got {p.tau:g}")

    def add_debye(self, poles: Sequence[DebyePole], names: Sequence[str], where: Where) -> None:
        """gprMax semantics: the material's Debye poles become exactly ``poles``."""
        self._check_poles(poles, where)
        for name in names:
            if name in BUILTIN_MATERIALS:
                raise where.error(f"cannot add dispersion to the built-in material '{name}'")
            if name not in self.model.materials:
                raise where.error(f"unknown material '{name}' (known: {self._known_materials()})")
            m = self.model.materials[name]
            if m.pec:
                raise where.error(f"cannot add dispersion to the PEC material '{name}'")
            self.model.materials[name] = Material(m.name, m.eps_r, m.sigma, tuple(poles))

    def _known_materials(self) -> str:
        return ", ".join(sorted(set(self.model.materials) | set(BUILTIN_MATERIALS)))

    def require_material(self, name: str, where: Where) -> None:
        try:
            self.model.material(name)
        except ModelError as e:
            raise where.error(str(e)) from None

    # ---- soils

    def add_soil(self, name: str, sand: float, clay: float, bulk_density: float,
                 sand_density: float, mv_lo: float, mv_hi: float, where: Where) -> None:
        if name in self.soils:
            raise where.error(f"soil '{name}' is defined more than once")
        params = (sand, clay, bulk_density, sand_density, mv_lo, mv_hi)
        for what, v in zip(("sand fraction", "clay fraction", "bulk density", "sand density",
                            "lower water fraction", "upper water fraction"), params):
            _finite(v, what, where)
        from pipelines.physics.peplinski import peplinski_materials
        try:  # check the parameters now, so the error names this soil's line
            peplinski_materials(name, *params, 1)
        except ModelError as e:
            raise where.error(str(e)) from None
        self.soils[name] = _Soil(name, params, where)

    # ---- waveforms, sources, receivers

    def add_waveform(self, kind: str, amplitude: float, frequency: float, name: str,
                     where: Where) -> None:
        kind = kind.lower()
        if kind not in WAVEFORM_KINDS:
            raise where.error(f"unsupported waveform kind '{kind}' "
                              f"(supported: {', '.join(WAVEFORM_KINDS)})")
        _finite(amplitude, "amplitude", where)
        _finite(frequency, "frequency", where)
        if frequency <= 0:
            raise where.error(f"frequency must be positive, got {frequency:g} Hz")
        if name in self.model.waveforms:
            raise where.error(f"waveform '{name}' is defined more than once")
        self.model.waveforms[name] = Waveform(kind, float(amplitude), float(frequency), name)  # type: ignore[arg-type]

    def add_source(self, x: float, y: float, waveform: str, where: Where) -> None:
        self.check_point(x, y, "source", where)
        if waveform not in self.model.waveforms:
            known = ", ".join(sorted(self.model.waveforms)) or "none"
            raise where.error(f"waveform '{waveform}' is not defined (defined: {known})")
        self.model.sources.append(Source(float(x), float(y), waveform))

    def add_receiver(self, x: float, y: float, where: Where) -> None:
        self.check_point(x, y, "receiver", where)
        self.model.receivers.append(Receiver(float(x), float(y)))

    # ---- geometry

    def add_box(self, x0: float, y0: float, x1: float, y1: float, material: str,
                smoothing: bool, where: Where) -> None:
        c0 = self.check_point(x0, y0, "box lower corner", where)
        c1 = self.check_point(x1, y1, "box upper corner", where)
        self._check_extent(c0, c1, "box", where)
        self.require_material(material, where)
        self.model.geometry.append(Box(float(x0), float(y0), float(x1), float(y1),
                                       material, bool(smoothing)))

    @staticmethod
    def _check_extent(c0: tuple[int, int], c1: tuple[int, int], what: str, where: Where) -> None:
        for k, a, b in zip("xy", c0, c1):
            if b < a:
                raise where.error(f"{what}: the lower {k} coordinate is above the upper one")
            if b == a:
                raise where.error(f"{what} has no cells in {k} (its {k} coordinates "
                                  "round to the same grid line)")

    def add_cylinder(self, cx: float, cy: float, radius: float, material: str,
                     smoothing: bool, where: Where) -> None:
        self.check_point(cx, cy, "cylinder centre", where)
        _finite(radius, "radius", where)
        if radius <= 0:
            raise where.error(f"cylinder radius must be positive, got {radius:g}")
        self.require_material(material, where)
        self.model.geometry.append(Cylinder(float(cx), float(cy), float(radius), material,
                                            bool(smoothing)))

    def add_fractal_box(self, x0: float, y0: float, x1: float, y1: float, dimension: float,
                        weights: tuple[float, float, float], n: int, mix: str, box_id: str,
                        seed: Optional[int], smoothing: bool, where: Where) -> None:
        c0 = self.check_point(x0, y0, "fractal box lower corner", where)
        c1 = self.check_point(x1, y1, "fractal box upper corner", where)
        self._check_extent(c0, c1, "fractal box", where)
        _finite(dimension, "fractal dimension", where)
        if dimension < 0:
            raise where.error(f"fractal dimension must be zero or positive, got {dimension:g}")
        for k, w in zip("xyz", weights):
            _finite(w, f"weighting in {k}", where)
            if w < 0:
                raise where.error(f"weighting in {k} must be zero or positive, got {w:g}")
        if n < 1:
            raise where.error(f"the number of materials must be positive, got {n}")
        if box_id in self.fractal_boxes:
            raise where.error(f"fractal box id '{box_id}' is used more than once")
        if mix in self.soils:
            if n == 1:
                raise where.error(f"a fractal box of soil '{mix}' needs more than one material")
            materials = self._soil_materials(self.soils[mix], n, where)
            use_material = False
        elif mix in self.model.materials or mix in BUILTIN_MATERIALS:
            if n != 1:
                raise where.error(f"'{mix}' is a material, not a soil: the number of "
                                  f"materials must be 1, got {n}")
            materials = (mix,)
            use_material = True
        else:
            soils = ", ".join(sorted(self.soils)) or "none"
            raise where.error(f"unknown soil or material '{mix}' (soils: {soils}; "
                              f"materials: {self._known_materials()})")
        fb = _FractalBox(c0, c1, float(dimension), tuple(float(w) for w in weights), int(n),
                         materials, use_material, box_id, seed, bool(smoothing), where)
        fb.slot = len(self.model.geometry)
        self.fractal_boxes[box_id] = fb
        self.model.geometry.append(None)  # type: ignore[arg-type]  # filled by finish()

    def _soil_materials(self, soil: _Soil, n: int, where: Where) -> tuple[str, ...]:
        from pipelines.physics.peplinski import peplinski_materials
        try:
            mats = peplinski_materials(soil.name, *soil.params, n)
        except ModelError as e:
            raise where.error(str(e)) from None

        def clash(ms: list[Material]) -> bool:
            return any(m.name in BUILTIN_MATERIALS or
                       (m.name in self.model.materials and self.model.materials[m.name] != m)
                       for m in ms)

        if clash(mats):  # the same soil binned differently elsewhere: distinct names
            mats = [Material(f"{soil.name}_{n}bins_{k}", m.eps_r, m.sigma, m.poles)
                    for k, m in enumerate(mats)]
            if clash(mats):
                raise where.error(f"the materials of soil '{soil.name}' clash with materials "
                                  "of the same names")
        for m in mats:
            self.model.materials[m.name] = m
        return tuple(m.name for m in mats)

    def add_surface_roughness(self, x0: float, y0: float, x1: float, y1: float,
                              dimension: float, weights: tuple[float, float],
                              limits: tuple[float, float], box_id: str, seed: Optional[int],
                              where: Where) -> None:
        c0 = self.check_point(x0, y0, "rough surface start", where)
        c1 = self.check_point(x1, y1, "rough surface end", where)
        _finite(dimension, "fractal dimension", where)
        if dimension < 0:
            raise where.error(f"fractal dimension must be zero or positive, got {dimension:g}")
        for k, w in enumerate(weights, 1):
            _finite(w, f"weighting {k}", where)
            if w < 0:
                raise where.error(f"weighting {k} must be zero or positive, got {w:g}")
        for k, v in zip(("lower", "upper"), limits):
            _finite(v, f"{k} limit", where)
        flat = [a == b for a, b in zip(c0, c1)]
        if flat.count(True) != 1:
            raise where.error("a rough surface must be a line along x or y: exactly one of "
                              "x0 == x1 or y0 == y1 (in cells)")
        if any(b < a for a, b in zip(c0, c1)):
            raise where.error("the rough surface's start must not lie above its end")
        self.surfaces.append(_Surface(c0, c1, float(dimension), tuple(weights), tuple(limits),
                                      box_id, seed, where))

    # ---- finish

    def finish(self) -> Model:
        for s in self.surfaces:
            if s.box_id not in self.fractal_boxes:
                known = ", ".join(sorted(self.fractal_boxes)) or "none"
                raise s.where.error(f"no fractal box with id '{s.box_id}' (fractal boxes: {known})")
            self.fractal_boxes[s.box_id].surfaces.append(s)
        for fb in self.fractal_boxes.values():
            self.model.geometry[fb.slot] = self._realise(fb)
        return self.model

    def _realise(self, fb: _FractalBox) -> MaterialMap:
        """The cells of a fractal box and its rough surfaces, as gprMax builds them."""
        start, stop = list(fb.start), list(fb.stop)
        faces: dict[str, _Surface] = {}
        plans = []
        for s in fb.surfaces:
            axis = 0 if s.p0[0] == s.p1[0] else 1  # the surface's normal
            along = 1 - axis
            k = "xy"[axis]
            if s.p0[axis] == fb.start[axis]:
                face = f"{k}minus"
            elif s.p0[axis] == fb.stop[axis]:
                face = f"{k}plus"
            else:
                raise s.where.error(f"a rough surface must lie on an outer face of fractal box "
                                    f"'{fb.box_id}' ({k} = {fb.start[axis] * self.model.cell[axis]:g} "
                                    f"or {fb.stop[axis] * self.model.cell[axis]:g} m)")
            if face in faces:
                raise s.where.error(f"fractal box '{fb.box_id}' already has a rough surface "
                                    f"on its {face} face")
            faces[face] = s
            lo = self.cell_of(s.limits[0], axis)
            hi = self.cell_of(s.limits[1], axis)
            if s.p0[along] < fb.start[along] or s.p1[along] > fb.stop[along]:
                raise s.where.error(f"the rough surface extends beyond fractal box '{fb.box_id}' "
                                    f"in {'xy'[along]}")
            if face.endswith("plus"):
                if lo < fb.start[axis]:
                    raise s.where.error(f"the lower limit {s.limits[0]:g} m lies below fractal box "
                                        f"'{fb.box_id}' in {k}")
                outer = hi
            else:
                if hi > fb.stop[axis]:
                    raise s.where.error(f"the upper limit {s.limits[1]:g} m lies above fractal box "
                                        f"'{fb.box_id}' in {k}")
                outer = lo
            if outer < 0 or outer > self.n[axis]:
                raise s.where.error(f"the rough surface's limit reaches outside the domain in {k}")
            if hi < lo:
                raise s.where.error("the lower limit is above the upper limit")
            length = s.p1[along] - s.p0[along]
            if length < 2:
                raise s.where.error("a rough surface must be at least 2 cells long")
            from pipelines.physics.fractal import rough_surface_heights
            try:
                heights = rough_surface_heights(length, s.dimension, s.weights[0],
                                                (float(lo), float(hi)), s.seed,
                                                weight_out_of_plane=s.weights[1])
            except ModelError as e:
                raise s.where.error(str(e)) from None
            if face.endswith("plus"):
                stop[axis] = max(stop[axis], hi)
            else:
                start[axis] = min(start[axis], lo)
            plans.append((axis, along, face, lo, hi, s, heights))

        shape = (stop[0] - start[0], stop[1] - start[1])
        if fb.use_material:
            if not fb.surfaces:
                raise fb.where.error("a fractal box of one plain material without a rough "
                                     "surface is just a box: use #box")
            bins = np.zeros(shape, dtype=np.int64)
        else:
            from pipelines.physics.fractal import bin_field, fractal_field
            try:
                f = fractal_field(shape, fb.dimension, fb.weights[:2], fb.seed,
                                  weight_z=fb.weights[2])
                # gprMax bins its field after storing it in single precision.
                bins = bin_field(f.astype(np.float32), fb.n)
            except ModelError as e:
                raise fb.where.error(str(e)) from None

        inside = np.zeros(shape, dtype=bool)
        inside[fb.start[0] - start[0]:fb.stop[0] - start[0],
               fb.start[1] - start[1]:fb.stop[1] - start[1]] = True
        for axis, along, face, lo, hi, s, heights in plans:
            a0, a1 = max(lo, 0), min(hi, self.n[axis])
            j = np.arange(a0, a1)
            for i in range(s.p0[along], s.p1[along]):
                h = heights[i - s.p0[along]]
                keep = (j < h) if face.endswith("plus") else (j > h)
                if axis == 1:
                    inside[i - start[0], a0 - start[1]:a1 - start[1]] = keep
                else:
                    inside[a0 - start[0]:a1 - start[0], i - start[1]] = keep
        index = np.where(inside, bins, -1).astype(np.int64)
        dx, dy = self.model.cell
        return MaterialMap(start[0] * dx, start[1] * dy, stop[0] * dx, stop[1] * dy,
                           index, fb.materials, fb.smoothing)


# --------------------------------------------------------------------------- .in reader


@dataclass
class _Cmd:
    lineno: int
    text: str
    name: str
    params: str
    where: Where

    @property
    def values(self) -> list[str]:
        return self.params.split()

    def error(self, message: str) -> ModelError:
        return self.where.error(message)

    def count(self, allowed: Sequence[int], meaning: str) -> list[str]:
        vals = self.values
        if len(vals) not in allowed:
            if len(allowed) == 1:
                exp = str(allowed[0])
            else:
                exp = ", ".join(str(a) for a in allowed[:-1]) + f" or {allowed[-1]}"
            raise self.error(f"expected {exp} values, got {len(vals)} ({meaning})")
        return vals

    def num(self, token: str, what: str) -> float:
        try:
            v = float(token)
        except ValueError:
            raise self.error(f"{what}: expected a number, got '{token}'") from None
        if math.isnan(v):
            raise self.error(f"{what}: expected a number, got '{token}'")
        return v

    def finite(self, token: str, what: str) -> float:
        v = self.num(token, what)
        if math.isinf(v):
            raise self.error(f"{what}: must be finite, got '{token}'")
        return v

    def integer(self, token: str, what: str) -> int:
        try:
            return int(token)
        except ValueError:
            raise self.error(f"{what}: expected an integer, got '{token}'") from None

    def flag(self, token: str, what: str = "dielectric smoothing") -> bool:
        t = token.lower()
        if t not in ("y", "n"):
            raise self.error(f"{what}: expected 'y' or 'n', got '{token}'")
        return t == "y"


def _scan(text: str, source: str) -> tuple[list[_Cmd], dict[str, list[int]]]:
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
        if name not in SUPPORTED_COMMANDS and name not in IGNORED_COMMANDS:
            raise where_line.error(f"unsupported command '{name}' "
                                   f"(supported: {', '.join(SUPPORTED_COMMANDS)})")
        if params.strip() and not params[0].isspace():
            raise Where(f"{source}:{lineno}: {name}", f": '{line}'").error(
                "there must be a space between ':' and the values")
        if name in IGNORED_COMMANDS:
            ignored.setdefault(name, []).append(lineno)
            continue
        cmds.append(_Cmd(lineno, line, name, params.strip(),
                         Where(f"{source}:{lineno}: {name}", f": '{line}'")))
    return cmds, ignored


def _warn_ignored(ignored: dict[str, list[int]], source: str) -> None:
    for name, lines in ignored.items():
        warnings.warn(f"{source}:{', '.join(str(k) for k in lines)}: '{name}' ignored: "
                      f"{IGNORED_COMMANDS[name]}", ModelFileWarning, stacklevel=3)


def parse_gprmax(text: str, source: str = "<string>") -> Model:
    """Parse the text of a gprMax ``.in`` file into a :class:`Model` (never executes it).

    Each ignored output-only command name gives one :class:`ModelFileWarning`."""
    cmds, ignored = _scan(text, source)
    _warn_ignored(ignored, source)
    single: dict[str, _Cmd] = {}
    multi: dict[str, list[_Cmd]] = {name: [] for name in MULTI_COMMANDS}
    geometry: list[_Cmd] = []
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

    b = ModelBuilder(source)
    _grid(b, single["#domain"], single["#dx_dy_dz"], single.get("#domain_mode"))
    _time_window(b, single["#time_window"])
    if "#title" in single:
        b.set_title(single["#title"].params)
    if "#pml_cells" in single:
        _pml(b, single["#pml_cells"])
    for name, which in (("#src_steps", "src"), ("#rx_steps", "rx")):
        if name in single:
            c = single[name]
            v = c.count((3,), "x y z step in metres")
            sx, sy, sz = (c.finite(t, k) for t, k in zip(v, "xyz"))
            if sz != 0:
                raise c.error("cannot step along z in a 2-D TMz model (z step must be 0)")
            b.set_step(which, (sx, sy), c.where)

    for c in multi["#material"]:
        v = c.count((5,), "eps_r sigma mu_r sigma* name")
        eps_r, sigma, mu_r, sigma_m = (c.num(t, w) for t, w in
                                       zip(v[:4], ("eps_r", "sigma", "mu_r", "sigma*")))
        if mu_r != 1 or sigma_m != 0:
            raise c.error("magnetic materials are not supported (mu_r must be 1 and sigma* 0)")
        b.add_material(Material(v[4], eps_r, sigma), c.where)
    for c in multi["#soil_peplinski"]:
        v = c.count((7,), "sand clay bulk_density sand_density mv_lo mv_hi name")
        nums = [c.finite(t, w) for t, w in zip(v[:6], ("sand fraction", "clay fraction",
                                                         "bulk density", "sand density",
                                                         "lower water fraction",
                                                         "upper water fraction"))]
        b.add_soil(v[6], *nums, c.where)
    for c in multi["#add_dispersion_debye"]:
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
    for c in multi["#waveform"]:
        v = c.count((4,), "kind amplitude frequency name")
        b.add_waveform(v[0], c.finite(v[1], "amplitude"), c.finite(v[2], "frequency"), v[3],
                       c.where)
    for c in multi["#hertzian_dipole"]:
        v = c.count((5, 7), "polarisation x y z waveform [start stop]")
        if v[0].lower() != "z":
            raise c.error(f"only z-polarised sources are possible in a 2-D TMz model, got '{v[0]}'")
        x, y, z = _resolve(b, _coords(c, v[1:4], "xyz"), None)
        _check_z_node(b, c, z, "source")
        if len(v) == 7:
            start, stop = c.finite(v[5], "start"), c.finite(v[6], "stop")
            if start != 0 or stop < b.model.time_window:
                raise c.error("source start/stop times are not supported (only start 0 and "
                              "a stop at or after the end of the time window)")
        b.add_source(x, y, v[4], c.where)
    for c in multi["#rx"]:
        v = c.values
        if len(v) != 3 and len(v) < 5:
            raise c.error(f"expected 3 values (x y z) or at least 5 (x y z id outputs...), "
                          f"got {len(v)}")
        x, y, z = _resolve(b, _coords(c, v[:3], "xyz"), None)
        _check_z_range(b, c, z, "receiver")
        b.add_receiver(x, y, c.where)

    for c in geometry:
        if c.name == "#box":
            v = c.count((7, 8), "x0 y0 z0 x1 y1 z1 material [y|n]")
            x0, y0, z0, x1, y1, z1 = _range(b, c, v[:6], ("x0", "y0", "z0", "x1", "y1", "z1"))
            _check_z_span(b, c, z0, z1, "box")
            smoothing = c.flag(v[7]) if len(v) == 8 else True
            b.add_box(x0, y0, x1, y1, v[6], smoothing, c.where)
        elif c.name == "#cylinder":
            v = c.count((8, 9), "x1 y1 z1 x2 y2 z2 radius material [y|n]")
            x1, y1, z1, x2, y2, z2 = _range(b, c, v[:6], ("x1", "y1", "z1", "x2", "y2", "z2"))
            r = c.finite(v[6], "radius")
            if b.cell_of(x1, 0) != b.cell_of(x2, 0) or b.cell_of(y1, 1) != b.cell_of(y2, 1):
                raise c.error("in a 2-D model a cylinder must run along z (x1 == x2 and y1 == y2)")
            _check_z_span(b, c, min(z1, z2), max(z1, z2), "cylinder")
            smoothing = c.flag(v[8]) if len(v) == 9 else True
            b.add_cylinder(x1, y1, r, v[7], smoothing, c.where)
        elif c.name == "#fractal_box":
            v = c.count((13, 14, 15), "x0 y0 z0 x1 y1 z1 D wx wy wz n_materials "
                                      "soil_or_material id [seed] [y|n]")
            x0, y0, z0, x1, y1, z1 = _range(b, c, v[:6], ("x0", "y0", "z0", "x1", "y1", "z1"))
            dim, wx, wy, wz = (c.finite(t, w) for t, w in
                               zip(v[6:10], ("fractal dimension", "wx", "wy", "wz")))
            n = round_half_down(c.finite(v[10], "number of materials"))
            _check_z_span(b, c, z0, z1, "fractal box")
            seed = c.integer(v[13], "seed") if len(v) >= 14 else None
            smoothing = c.flag(v[14]) if len(v) == 15 else False
            b.add_fractal_box(x0, y0, x1, y1, dim, (wx, wy, wz), n, v[11], v[12], seed,
                              smoothing, c.where)
        else:  # #add_surface_roughness
            v = c.count((12, 13), "x0 y0 z0 x1 y1 z1 D w1 w2 lower upper fractal_box_id [seed]")
            x0, y0, z0, x1, y1, z1 = _surface_range(b, c, v[:6])
            dim, w1, w2, lo, hi = (c.finite(t, w) for t, w in
                                   zip(v[6:11], ("fractal dimension", "w1", "w2",
                                                 "lower limit", "upper limit")))
            _check_z_span(b, c, z0, z1, "rough surface")
            seed = c.integer(v[12], "seed") if len(v) == 13 else None
            b.add_surface_roughness(x0, y0, x1, y1, dim, (w1, w2), (lo, hi), v[11], seed,
                                    c.where)
    return b.finish()


def _domain_mode(cm: Optional[_Cmd]) -> Optional[str]:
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


def _grid(b: ModelBuilder, cd: _Cmd, cc: _Cmd, cm: Optional[_Cmd] = None) -> None:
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
    lx, ly = (_finite(s, f"domain size in {k}", cd.where) for s, k in zip(sizes[:2], "xy"))
    lz = dz if inf_axes else sizes[2]  # TM: 'inf' stands for one cell
    if lz <= 0:
        raise cd.error(f"domain size in z must be positive, got {lz:g}")
    b.set_grid((lx, ly), (dx, dy), cd.where, cc.where)
    if round_half_down(lz / dz) != 1:
        raise cd.error(f"only 2-D TMz models (one cell in z) are supported; this domain is "
                       f"{round_half_down(lz / dz)} cells of {dz:g} m in z")
    b.dz = dz


def _time_window(b: ModelBuilder, c: _Cmd) -> None:
    v = c.count((1,), "seconds, or a whole number of iterations")
    token = v[0].lower()
    try:
        iterations = int(token)  # gprMax: an integer is a number of iterations
    except ValueError:
        b.set_time_window(c.where, seconds=c.num(token, "time window"))
    else:
        b.set_time_window(c.where, iterations=iterations)


def _pml(b: ModelBuilder, c: _Cmd) -> None:
    v = c.count((1, 6), "cells, or x0 y0 z0 xmax ymax zmax cells")
    cells = [c.integer(t, "PML cells") for t in v]
    if len(cells) == 6:
        in_plane = {cells[0], cells[1], cells[3], cells[4]}
        if len(in_plane) != 1:
            raise c.error("different PML thicknesses on the four in-plane sides are not "
                          "supported (x0, y0, xmax, ymax must be equal)")
    b.set_pml(cells[0], c.where)


def _coords(c: _Cmd, tokens: Sequence[str], names: Sequence[str]) -> list[float]:
    """Numbers of a coordinate list; ``inf`` and ``-inf`` are kept, for :func:`_resolve`."""
    return [c.num(t, w) for t, w in zip(tokens, names)]


def _resolve(b: ModelBuilder, p: Sequence[float], role: Optional[str]) -> list[float]:
    """gprMax's meaning of ``inf`` in an (x, y, z) point of a 2-D TMz model.

    ``role`` is "lower" / "upper" for the corners of a range (``inf`` of either sign goes
    to 0 / the axis extent), None for a single point (``-inf`` -> 0, ``inf`` -> the
    extent, and z -> 0, the one layer of Ez nodes, whatever the sign)."""
    extent = (b.model.domain[0], b.model.domain[1], b.dz)
    out = []
    for axis, v in enumerate(p):
        if math.isinf(v):
            if role is None:
                v = 0.0 if axis == 2 or v < 0 else extent[axis]
            else:
                v = 0.0 if role == "lower" else extent[axis]
        out.append(float(v))
    return out


def _range(b: ModelBuilder, c: _Cmd, tokens: Sequence[str],
           names: Sequence[str]) -> list[float]:
    """x0 y0 z0 x1 y1 z1 of a range, ``inf`` resolved (lower corner first)."""
    p = _coords(c, tokens, names)
    return _resolve(b, p[:3], "lower") + _resolve(b, p[3:], "upper")


def _surface_range(b: ModelBuilder, c: _Cmd, tokens: Sequence[str]) -> list[float]:
    """The corners of a rough surface: as :func:`_range`, except on its flat axis.

    As gprMax does: the flat axis is the first whose two values are equal and not both
    ``inf``, else the first where both are ``inf``; if a value on it is ``inf`` it is
    resolved as in a single point, so the two ends stay level."""
    p = _coords(c, tokens, ("x0", "y0", "z0", "x1", "y1", "z1"))
    p0, p1 = p[:3], p[3:]
    both_inf = [math.isinf(a) and math.isinf(q) for a, q in zip(p0, p1)]
    flat = next((k for k in range(3) if p0[k] == p1[k] and not both_inf[k]), None)
    if flat is None:
        flat = next((k for k in range(3) if both_inf[k]), None)
    r0, r1 = _resolve(b, p0, "lower"), _resolve(b, p1, "upper")
    if flat is not None and (math.isinf(p0[flat]) or math.isinf(p1[flat])):
        r0[flat] = _resolve(b, p0, None)[flat]
        r1[flat] = _resolve(b, p1, None)[flat]
    return r0 + r1


def _check_z_range(b: ModelBuilder, c: _Cmd, z: float, what: str) -> int:
    k = round_half_down(z / b.dz)
    if k < 0 or k > 1:
        raise c.error(f"{what} is outside the domain: z = {z:g} m is not within "
                      f"0 .. {b.dz:g} m")
    return k


def _check_z_node(b: ModelBuilder, c: _Cmd, z: float, what: str) -> None:
    if _check_z_range(b, c, z, what) != 0:
        raise c.error(f"in a 2-D TMz model a {what} must lie at z = 0, got z = {z:g} m")


def _check_z_span(b: ModelBuilder, c: _Cmd, z0: float, z1: float, what: str) -> None:
    k0 = _check_z_range(b, c, z0, f"{what} (z0)")
    k1 = _check_z_range(b, c, z1, f"{what} (z1)")
    if k0 >= k1:
        raise c.error(f"{what} must span the one cell in z (z0 = 0, z1 = {b.dz:g} m), "
                      f"got z0 = {z0:g}, z1 = {z1:g}")
