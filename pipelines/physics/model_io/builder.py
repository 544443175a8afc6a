"""The format-neutral model builder behind both model-file readers: the gprMax ``.in`` parser
(:mod:`.gprmax_in`) and the TOML reader (:mod:`.toml_model`) describe a model command by command
to a :class:`ModelBuilder`, which checks every value where it enters (finite, in range, inside
the domain, of a known material; the ranges are listed in docs/robustness.md), names the file
and line or key (:class:`Where`) in every error, and realises fractal boxes and rough surfaces
into :class:`~pipelines.physics.model.MaterialMap` objects.

Coordinates stay in metres; a coordinate becomes a cell index by gprMax's rule (nearest
index, exact halves rounded down) and a point is "outside the domain" when that index is < 0
or > the number of cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from pipelines.physics.fractal import MAX_FRACTAL_DIMENSION, MAX_FRACTAL_WEIGHT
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
from pipelines.physics.cells import round_half_down
from pipelines.physics.grid import cfl_time_step
from pipelines.physics.peplinski import MAX_SOIL_MATERIALS
from pipelines.physics.resources import (
    FRACTAL_BYTES_PER_CELL,
    MAX_CELL,
    MAX_CELLS_PER_AXIS,
    MAX_ITERATIONS,
    MIN_CELL,
    format_bytes,
    memory_limit,
)

_NEVER_EXECUTED = "acgpr parses model files and never executes them"


# --------------------------------------------------------------------------- helpers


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
    water: list["_Water"] = field(default_factory=list)
    grass: list["_Grass"] = field(default_factory=list)
    slot: int = -1  # index in model.geometry


@dataclass
class _Water:
    """A pending #add_surface_water: the cells of a rough face below ``level`` (metres
    along the face's normal) that the surface left empty fill with water."""

    p0: tuple[int, int]  # cells (x, y)
    p1: tuple[int, int]
    level: float
    box_id: str
    where: Where


@dataclass
class _Grass:
    """A pending #add_grass: ``blades`` blades on an x+ or y+ face of a fractal box, their
    heights within ``limits`` (metres along the face's normal)."""

    p0: tuple[int, int]  # cells (x, y)
    p1: tuple[int, int]
    dimension: float
    limits: tuple[float, float]
    blades: int
    box_id: str
    seed: Optional[int]
    where: Where


#: The grass #add_grass uses unless the model defines a material named ``grass``: gprMax
#: 4.0.1's built-in grass, a single-pole Debye material (eps_s 18.5087, eps_inf 12.7174,
#: tau 10.793 ps, no conductivity), as its documentation and its material table give it.
GRASS = Material("grass", 12.7174, 0.0, (DebyePole(18.5087 - 12.7174, 1.0793e-11),))

#: Largest number of blades one #add_grass may ask for (each blade is a few numbers).
MAX_GRASS_BLADES = 10**7


def _water_at(celsius: float) -> Material:
    """Pure water as a single-pole Debye material at ``celsius`` degrees: eps_inf 4.9, the
    static permittivity of Klein and Swift (1977) and the relaxation time (s) of Stogryn
    (1971), both cubic fits in the temperature."""
    t = celsius
    eps_s = 88.045 - 0.4147 * t + 6.295e-4 * t**2 + 1.075e-5 * t**3
    tau = (1.1109e-10 - 3.824e-12 * t + 6.938e-14 * t**2 - 5.096e-16 * t**3) / (2 * math.pi)
    return Material("water", 4.9, 0.0, (DebyePole(eps_s - 4.9, tau),))


#: The water #add_surface_water uses unless the model defines a material named ``water``:
#: gprMax 4.0.1's built-in water is this model at 25 C (eps_s = 78.24, tau = 8.10 ps; its
#: documentation's 80.1 and 9.231 ps do not reproduce its fields, these do within 6e-6).
WATER = _water_at(25.0)


def finite_value(value: float, what: str, where: Where) -> float:
    if not math.isfinite(value):
        raise where.error(f"{what} must be a finite number, got {value!r}")
    return value


def _in_range(value: float, lo: float, hi: float, what: str, where: Where, unit: str = "",
              open_lo: bool = False) -> float:
    """``value`` if finite and within [lo, hi] (or (lo, hi]), else an error giving the range."""
    ok = math.isfinite(value) and (value > lo if open_lo else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if open_lo else "["
        raise where.error(f"{what} must lie in {bracket}{lo:g}, {hi:g}]{unit}, got {value:g}")
    return value


def _seed(seed: Optional[int], where: Where) -> Optional[int]:
    if seed is not None and not 0 <= seed <= MAX_SEED:
        raise where.error(f"seed must be an integer in [0, 2**64 - 1], got {seed}")
    return seed


#: Ranges of the numbers a model file gives (beyond them a value is a typo or an attack,
#: and the arithmetic downstream would overflow): relative permittivity and Debye steps,
#: waveform frequency (Hz) and amplitude (A), soil-material count, seeds. Grid sizes and
#: iterations are bounded in pipelines.physics.resources, soil densities in peplinski and
#: fractal dimensions and weights in fractal.
MAX_PERMITTIVITY = 1e6
MIN_FREQUENCY = 1.0
MAX_FREQUENCY = 1e15
MAX_AMPLITUDE = 1e30
MAX_SEED = 2**64 - 1


# --------------------------------------------------------------------------- builder


class ModelBuilder:
    """Checks and assembles a :class:`Model`; the readers feed it in a fixed order.

    Call :meth:`set_grid` first, then :meth:`set_time_window`, the other settings,
    materials, soils, dispersion, waveforms, sources, receivers, geometry (in file
    order) and finally :meth:`finish`.
    """

    def __init__(self, source: str, max_memory: Optional[int] = None):
        self.source = source
        self.max_memory = max_memory  # for realising fractal boxes (None: the default share)
        self.model: Optional[Model] = None
        self.n: tuple[int, int] = (0, 0)
        self.soils: dict[str, _Soil] = {}
        self.fractal_boxes: dict[str, _FractalBox] = {}
        self.surfaces: list[_Surface] = []
        self.waters: list[_Water] = []
        self.grasses: list[_Grass] = []
        self.dz = 0.0  # the z cell of a .in file (the TOML form is purely 2-D)
        self.material_sets: dict[str, tuple[str, ...]] = {}  # #material_list id -> names
        self.material_ranges: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {}

    # ---- grid and settings

    def set_grid(self, domain: tuple[float, float], cell: tuple[float, float],
                 where_domain: Where, where_cell: Where) -> None:
        for k, d in zip("xy", cell):
            finite_value(d, f"cell size d{k}", where_cell)
            if d <= 0:
                raise where_cell.error(f"cell size d{k} must be positive, got {d:g}")
            _in_range(d, MIN_CELL, MAX_CELL, f"cell size d{k}", where_cell, " m")
        for k, length in zip("xy", domain):
            finite_value(length, f"domain size in {k}", where_domain)
            if length <= 0:
                raise where_domain.error(f"domain size in {k} must be positive, got {length:g}")
        for k, length, d in zip("xy", domain, cell):
            if not length / d <= MAX_CELLS_PER_AXIS:
                raise where_domain.error(
                    f"the domain is {length / d:.3g} cells of {d:g} m in {k}; at most "
                    f"{MAX_CELLS_PER_AXIS:,} cells per axis are allowed")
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
        """The time step (s): the CFL limit times the model's stability factor."""
        dt = cfl_time_step(*self.model.cell)
        return dt if self.model.dt_factor == 1.0 else dt * self.model.dt_factor

    def set_time_window(self, where: Where, seconds: Optional[float] = None,
                        iterations: Optional[int] = None) -> None:
        dt = self.dt
        if iterations is not None:
            if iterations <= 0:
                raise where.error(f"the number of iterations must be positive, got {iterations}")
            if iterations > MAX_ITERATIONS:
                raise where.error(f"the number of iterations must lie in [2, {MAX_ITERATIONS:,}], "
                                  f"got {iterations:,}")
            if iterations == 1:
                raise where.error("a time window of 1 iteration (0 s) is shorter than one "
                                  f"time step ({dt:g} s at the CFL limit)")
            # gprMax: time window = (iterations - 1) * dt; keep ceil(T / dt) + 1 == iterations.
            seconds = (iterations - 1) * dt
            while seconds > 0 and math.ceil(seconds / dt) + 1 > iterations:
                seconds = math.nextafter(seconds, 0.0)
        assert seconds is not None
        finite_value(seconds, "time window", where)
        if seconds <= 0:
            raise where.error(f"time window must be positive, got {seconds:g} s")
        if seconds < dt:
            raise where.error(f"time window {seconds:g} s is shorter than one time step "
                              f"({dt:g} s at the CFL limit)")
        if not seconds / dt <= MAX_ITERATIONS - 1:
            raise where.error(f"time window {seconds:g} s is {seconds / dt:.3g} time steps of {dt:.4g} s; "
                              f"it must lie in ({dt:.4g}, {(MAX_ITERATIONS - 1) * dt:.4g}] s "
                              f"(at most {MAX_ITERATIONS:,} iterations)")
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
        for k, s, length in zip("xy", step, self.model.domain):
            _in_range(s, -length, length, f"step in {k}", where, " m (the domain's extent)")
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
            finite_value(v, f"{what} {k}", where)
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
            finite_value(material.eps_r, "relative permittivity", where)
            if material.eps_r < 1:
                raise where.error(f"relative permittivity must be 1 or more, got {material.eps_r:g}")
            _in_range(material.eps_r, 1, MAX_PERMITTIVITY, "relative permittivity", where)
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
            _in_range(p.delta_eps, 0, MAX_PERMITTIVITY, f"Debye pole {k}: delta_eps", where,
                      open_lo=True)
            if not math.isfinite(p.tau) or p.tau <= 0:
                raise where.error(f"Debye pole {k}: tau must be finite and positive, got {p.tau:g}")

    def _dispersive(self, name: str, where: Where) -> Material:
        """The user material ``name`` that dispersion is added to; an error naming it when it
        is built in, unknown or PEC."""
        if name in BUILTIN_MATERIALS:
            raise where.error(f"cannot add dispersion to the built-in material '{name}'")
        if name not in self.model.materials:
            raise where.error(f"unknown material '{name}' (known: {self._known_materials()})")
        m = self.model.materials[name]
        if m.pec:
            raise where.error(f"cannot add dispersion to the PEC material '{name}'")
        return m

    def add_debye(self, poles: Sequence[DebyePole], names: Sequence[str], where: Where) -> None:
        """gprMax semantics: the material's Debye poles become exactly ``poles``."""
        self._check_poles(poles, where)
        for name in names:
            m = self._dispersive(name, where)
            self.model.materials[name] = Material(m.name, m.eps_r, m.sigma, tuple(poles))

    def add_poles(self, poles: Sequence, names: Sequence[str], where: Where, kind: str) -> None:
        """Lorentz or Drude poles: they replace the material's poles of the same kind."""
        for name in names:
            m = self._dispersive(name, where)
            kept = tuple(p for p in m.poles if type(p) is not type(poles[0]))
            self.model.materials[name] = Material(m.name, m.eps_r, m.sigma, kept + tuple(poles))

    def add_material_list(self, list_id: str, names: Sequence[str], where: Where) -> None:
        """A #material_list: materials a fractal box distributes, by its bins in order."""
        if list_id in self.material_sets or list_id in self.material_ranges or list_id in self.soils:
            raise where.error(f"'{list_id}' is defined more than once")
        for name in names:
            self.require_material(name, where)
        self.material_sets[list_id] = tuple(names)

    def add_material_range(self, range_id: str, eps: tuple[float, float],
                           sigma: tuple[float, float], where: Where) -> None:
        """A #material_range: eps_r and sigma (S/m) from lower to upper over a fractal's bins."""
        if range_id in self.material_sets or range_id in self.material_ranges or range_id in self.soils:
            raise where.error(f"'{range_id}' is defined more than once")
        for v in eps:
            _in_range(v, 1, MAX_PERMITTIVITY, "relative permittivity", where)
        for v in sigma:
            if not v >= 0:
                raise where.error(f"conductivity must be zero or positive, got {v:g}")
        self.material_ranges[range_id] = (tuple(eps), tuple(sigma))

    def _set_materials(self, mix: str, n: int, where: Where) -> tuple[str, ...]:
        """The n materials of a #material_list or #material_range used by a fractal box
        (a range's material k has eps_r and sigma at the fraction (k + 1/2) / n of the way
        from the lower to the upper value)."""
        if mix in self.material_sets:
            names = self.material_sets[mix]
            if n != len(names):
                raise where.error(f"material list '{mix}' has {len(names)} materials; the "
                                  f"number of materials must be {len(names)}, got {n}")
            return names
        (e0, e1), (s0, s1) = self.material_ranges[mix]
        out = []
        for k in range(n):
            f = (k + 0.5) / n  # gprMax: bin k takes the value at the centre of its share
            m = Material(f"{mix}_{k}", e0 + f * (e1 - e0), s0 + f * (s1 - s0))
            if m.name in self.model.materials and self.model.materials[m.name] != m:
                raise where.error(f"material '{m.name}' of range '{mix}' is already defined")
            self.model.materials[m.name] = m
            out.append(m.name)
        return tuple(out)

    def require_waveform(self, name: str, where: Where) -> None:
        if name not in self.model.waveforms:
            known = ", ".join(sorted(self.model.waveforms)) or "none"
            raise where.error(f"waveform '{name}' is not defined (defined: {known})")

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
            finite_value(v, what, where)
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
        finite_value(amplitude, "amplitude", where)
        finite_value(frequency, "frequency", where)
        if frequency <= 0:
            raise where.error(f"frequency must be positive, got {frequency:g} Hz")
        _in_range(frequency, MIN_FREQUENCY, MAX_FREQUENCY, "frequency", where, " Hz")
        _in_range(amplitude, -MAX_AMPLITUDE, MAX_AMPLITUDE, "amplitude", where, " A")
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
        finite_value(radius, "radius", where)
        if radius <= 0:
            raise where.error(f"cylinder radius must be positive, got {radius:g}")
        _in_range(radius, 0, math.hypot(*self.model.domain), "cylinder radius", where,
                  " m (the domain's diagonal)", open_lo=True)
        self.require_material(material, where)
        self.model.geometry.append(Cylinder(float(cx), float(cy), float(radius), material,
                                            bool(smoothing)))

    def add_fractal_box(self, x0: float, y0: float, x1: float, y1: float, dimension: float,
                        weights: tuple[float, float, float], n: int, mix: str, box_id: str,
                        seed: Optional[int], smoothing: bool, where: Where) -> None:
        c0 = self.check_point(x0, y0, "fractal box lower corner", where)
        c1 = self.check_point(x1, y1, "fractal box upper corner", where)
        self._check_extent(c0, c1, "fractal box", where)
        finite_value(dimension, "fractal dimension", where)
        if dimension < 0:
            raise where.error(f"fractal dimension must be zero or positive, got {dimension:g}")
        _in_range(dimension, 0, MAX_FRACTAL_DIMENSION, "fractal dimension", where)
        for k, w in zip("xyz", weights):
            finite_value(w, f"weighting in {k}", where)
            if w < 0:
                raise where.error(f"weighting in {k} must be zero or positive, got {w:g}")
            _in_range(w, 0, MAX_FRACTAL_WEIGHT, f"weighting in {k}", where)
        if n < 1:
            raise where.error(f"the number of materials must be positive, got {n}")
        if n > MAX_SOIL_MATERIALS:
            raise where.error(f"the number of materials must lie in [1, {MAX_SOIL_MATERIALS:,}], got {n:,}")
        _seed(seed, where)
        if box_id in self.fractal_boxes:
            raise where.error(f"fractal box id '{box_id}' is used more than once")
        if mix in self.soils:
            if n == 1:
                raise where.error(f"a fractal box of soil '{mix}' needs more than one material")
            materials = self._soil_materials(self.soils[mix], n, where)
            use_material = False
        elif mix in self.material_sets or mix in self.material_ranges:
            materials = self._set_materials(mix, n, where)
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
        finite_value(dimension, "fractal dimension", where)
        if dimension < 0:
            raise where.error(f"fractal dimension must be zero or positive, got {dimension:g}")
        _in_range(dimension, 0, MAX_FRACTAL_DIMENSION, "fractal dimension", where)
        for k, w in enumerate(weights, 1):
            finite_value(w, f"weighting {k}", where)
            if w < 0:
                raise where.error(f"weighting {k} must be zero or positive, got {w:g}")
            _in_range(w, 0, MAX_FRACTAL_WEIGHT, f"weighting {k}", where)
        _seed(seed, where)
        for k, v in zip(("lower", "upper"), limits):
            finite_value(v, f"{k} limit", where)
        flat = [a == b for a, b in zip(c0, c1)]
        if flat.count(True) != 1:
            raise where.error("a rough surface must be a line along x or y: exactly one of "
                              "x0 == x1 or y0 == y1 (in cells)")
        if any(b < a for a, b in zip(c0, c1)):
            raise where.error("the rough surface's start must not lie above its end")
        self.surfaces.append(_Surface(c0, c1, float(dimension), tuple(weights), tuple(limits),
                                      box_id, seed, where))

    def add_surface_water(self, x0: float, y0: float, x1: float, y1: float, level: float,
                          box_id: str, where: Where) -> None:
        c0 = self.check_point(x0, y0, "surface water start", where)
        c1 = self.check_point(x1, y1, "surface water end", where)
        finite_value(level, "water depth", where)
        flat = [a == b for a, b in zip(c0, c1)]
        if flat.count(True) != 1 or any(b < a for a, b in zip(c0, c1)):
            raise where.error("surface water must lie on a face of its fractal box: a line "
                              "along x or y (exactly one of x0 == x1 or y0 == y1, start <= end)")
        self.waters.append(_Water(c0, c1, float(level), box_id, where))

    def add_grass(self, x0: float, y0: float, x1: float, y1: float, dimension: float,
                  limits: tuple[float, float], blades: int, box_id: str, seed: Optional[int],
                  where: Where) -> None:
        c0 = self.check_point(x0, y0, "grass surface start", where)
        c1 = self.check_point(x1, y1, "grass surface end", where)
        finite_value(dimension, "fractal dimension", where)
        if dimension < 0:
            raise where.error(f"fractal dimension must be zero or positive, got {dimension:g}")
        _in_range(dimension, 0, MAX_FRACTAL_DIMENSION, "fractal dimension", where)
        for k, v in zip(("lower", "upper"), limits):
            finite_value(v, f"{k} height limit", where)
        if limits[0] >= limits[1]:
            raise where.error(f"the lower height limit {limits[0]:g} m must lie below the upper "
                              f"limit {limits[1]:g} m")
        if blades < 0 or blades > MAX_GRASS_BLADES:
            raise where.error(f"the number of blades must lie in [0, {MAX_GRASS_BLADES:,}], "
                              f"got {blades:,}")
        _seed(seed, where)
        flat = [a == b for a, b in zip(c0, c1)]
        if flat.count(True) != 1:
            raise where.error("grass must lie on an x+ or y+ face of its fractal box: a line "
                              "along x or y, exactly one of x0 == x1 or y0 == y1 (in cells); "
                              "on a z face of a 2-D TMz model the blades would grow out of the plane")
        if any(b < a for a, b in zip(c0, c1)):
            raise where.error("the grass surface's start must not lie above its end")
        self.grasses.append(_Grass(c0, c1, float(dimension), (float(limits[0]), float(limits[1])),
                                   int(blades), box_id, seed, where))

    # ---- finish

    def _attach_grass(self) -> None:
        for g in self.grasses:
            if g.box_id not in self.fractal_boxes:
                known = ", ".join(sorted(self.fractal_boxes)) or "none"
                raise g.where.error(f"no fractal box with id '{g.box_id}' (fractal boxes: {known})")
            self.fractal_boxes[g.box_id].grass.append(g)
        if self.grasses and "grass" not in self.model.materials:
            self.model.materials["grass"] = GRASS

    def _attach_water(self) -> None:
        for w in self.waters:
            if w.box_id not in self.fractal_boxes:
                known = ", ".join(sorted(self.fractal_boxes)) or "none"
                raise w.where.error(f"no fractal box with id '{w.box_id}' (fractal boxes: {known})")
            self.fractal_boxes[w.box_id].water.append(w)
        if self.waters and "water" not in self.model.materials:
            self.model.materials["water"] = WATER

    def _flood(self, fb: _FractalBox, plans: list, start: list[int],
               index: np.ndarray) -> np.ndarray:
        """Index map (0: water, -1: unchanged) of the empty cells below each water level."""
        out = np.full(index.shape, -1, dtype=np.int64)
        for w in fb.water:
            axis = 0 if w.p0[0] == w.p1[0] else 1
            along = 1 - axis
            plan = next((p for p in plans if p[0] == axis and w.p0[axis] == p[5].p0[axis]), None)
            if plan is None:
                raise w.where.error(f"surface water needs a rough surface on that face of fractal "
                                    f"box '{fb.box_id}' (#add_surface_roughness)")
            face, lo, hi = plan[2], plan[3], plan[4]
            level = self.cell_of(w.level, axis)
            if not lo <= level <= hi:
                raise w.where.error(f"the water depth {w.level:g} m must lie within the rough "
                                    f"surface's limits ({lo * self.model.cell[axis]:g} .. "
                                    f"{hi * self.model.cell[axis]:g} m)")
            sel = np.zeros(index.shape, dtype=bool)
            n_idx = np.arange(index.shape[axis]) + start[axis]
            below = (n_idx < level) if face.endswith("plus") else (n_idx >= level)
            a_idx = np.arange(index.shape[along]) + start[along]
            span = (a_idx >= w.p0[along]) & (a_idx < w.p1[along])
            sel |= (below[:, None] & span[None, :]) if axis == 0 else (span[:, None] & below[None, :])
            out[sel & (index < 0)] = 0
        return out

    def finish(self) -> Model:
        self._attach_water()
        self._attach_grass()
        for s in self.surfaces:
            if s.box_id not in self.fractal_boxes:
                known = ", ".join(sorted(self.fractal_boxes)) or "none"
                raise s.where.error(f"no fractal box with id '{s.box_id}' (fractal boxes: {known})")
            self.fractal_boxes[s.box_id].surfaces.append(s)
        kept = 0
        realised = {}
        for fb in self.fractal_boxes.values():
            maps = self._realise(fb, kept)
            realised[fb.slot] = maps if isinstance(maps, list) else [maps]
            kept += sum(m.index.nbytes for m in realised[fb.slot])
        geometry = []
        for k, g in enumerate(self.model.geometry):
            geometry.extend(realised.get(k, [g]))
        self.model.geometry = geometry
        return self.model

    def _check_fractal_memory(self, fb: _FractalBox, shape: tuple[int, int], kept: int) -> None:
        """Refuse a fractal box whose field would not fit the memory the reader may use."""
        need = kept + FRACTAL_BYTES_PER_CELL * shape[0] * shape[1]
        limit, how = memory_limit(self.max_memory)
        if limit is not None and need > limit:
            raise fb.where.error(f"the fractal box of {shape[0]:,} x {shape[1]:,} cells needs "
                                 f"~{format_bytes(need)} to realise, may use {format_bytes(limit)} ({how})")

    def _plan_surface(self, fb: _FractalBox, s: _Surface, faces: dict, kept: int,
                      start: list[int], stop: list[int]) -> tuple:
        """Check one rough surface against its box and draw its heights (cells); widens
        ``start`` / ``stop`` to the cells it can reach."""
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
        self._check_surface_limits(fb, s, face, axis, lo, hi)
        length = s.p1[along] - s.p0[along]
        if length < 2:
            raise s.where.error("a rough surface must be at least 2 cells long")
        self._check_fractal_memory(fb, (length, 1), kept)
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
        return (axis, along, face, lo, hi, s, heights)

    def _check_surface_limits(self, fb: _FractalBox, s: _Surface, face: str, axis: int,
                              lo: int, hi: int) -> None:
        k = "xy"[axis]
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

    def _bins(self, fb: _FractalBox, shape: tuple[int, int]) -> np.ndarray:
        """Material index of every cell of the (widened) box: the binned fractal field."""
        if fb.use_material:
            if not fb.surfaces and not fb.grass:
                raise fb.where.error("a fractal box of one plain material without a rough "
                                     "surface is just a box: use #box")
            return np.zeros(shape, dtype=np.int64)
        from pipelines.physics.fractal import bin_field, fractal_field
        try:
            f = fractal_field(shape, fb.dimension, fb.weights[:2], fb.seed, weight_z=fb.weights[2])
            # gprMax bins its field after storing it in single precision.
            return bin_field(f.astype(np.float32), fb.n)
        except ModelError as e:
            raise fb.where.error(str(e)) from None

    def _carve(self, fb: _FractalBox, plans: list, start: list[int], shape: tuple[int, int]) -> np.ndarray:
        """Boolean: the cells of the widened box that the rough surfaces leave as soil."""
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
        return inside

    def _realise(self, fb: _FractalBox, kept: int = 0) -> MaterialMap:
        """The cells of a fractal box, its rough surfaces and surface water, as gprMax builds them."""
        start, stop = list(fb.start), list(fb.stop)
        faces: dict[str, _Surface] = {}
        plans = [self._plan_surface(fb, s, faces, kept, start, stop) for s in fb.surfaces]
        lawns = [self._plan_grass(fb, g, faces, kept, stop) for g in fb.grass]
        shape = (stop[0] - start[0], stop[1] - start[1])
        self._check_fractal_memory(fb, shape, kept)
        bins = self._bins(fb, shape)
        inside = self._carve(fb, plans, start, shape)
        index = np.where(inside, bins, -1).astype(np.int64)
        dx, dy = self.model.cell
        materials = fb.materials
        if fb.water:
            water = self._flood(fb, plans, start, index)
            index = np.where(water >= 0, len(materials), index)
            materials = materials + ("water",)
        if lawns:
            index = np.where(self._blades(lawns, start, shape), len(materials), index)
            materials = materials + ("grass",)
        return MaterialMap(start[0] * dx, start[1] * dy, stop[0] * dx, stop[1] * dy,
                           index, materials, fb.smoothing)

    def _plan_grass(self, fb: _FractalBox, g: _Grass, faces: dict, kept: int,
                    stop: list[int]) -> tuple:
        """Check one #add_grass against its box and draw its blades; widens ``stop`` to the
        upper height limit (gprMax then draws the box's soil over the widened box)."""
        axis = 0 if g.p0[0] == g.p1[0] else 1  # the face's normal
        along = 1 - axis
        k = "xy"[axis]
        cell = self.model.cell[axis]
        if g.p0[axis] == fb.stop[axis]:
            face = f"{k}plus"
        elif g.p0[axis] == fb.start[axis]:
            raise g.where.error(f"grass must lie on a face of fractal box '{fb.box_id}' in the "
                                f"positive axis direction (its {k}+ face at {k} = "
                                f"{fb.stop[axis] * cell:g} m), not its {k}- face")
        else:
            raise g.where.error(f"grass must lie on an outer face of fractal box '{fb.box_id}' "
                                f"({k} = {fb.stop[axis] * cell:g} m)")
        if face in faces:
            what = "grass" if isinstance(faces[face], _Grass) else "a rough surface"
            raise g.where.error(f"fractal box '{fb.box_id}' already has {what} on its {face} "
                                f"face (acgpr supports one surface command per face)")
        faces[face] = g
        if g.p0[along] < fb.start[along] or g.p1[along] > fb.stop[along]:
            raise g.where.error(f"the grass extends beyond fractal box '{fb.box_id}' in "
                                f"{'xy'[along]} ({fb.start[along] * self.model.cell[along]:g} .. "
                                f"{fb.stop[along] * self.model.cell[along]:g} m)")
        if g.p1[along] <= g.p0[along]:
            raise g.where.error("the grass surface must be at least one cell long")
        lo, hi = self.cell_of(g.limits[0], axis), self.cell_of(g.limits[1], axis)
        top = fb.stop[axis]
        if lo < top:
            raise g.where.error(f"the lower height limit {g.limits[0]:g} m lies below the grass "
                                f"surface ({k} = {top * cell:g} m): the limits are the heights "
                                f"the blades' tips reach, in metres along {k}")
        if hi > self.n[axis]:
            raise g.where.error(f"the upper height limit {g.limits[1]:g} m lies outside the "
                                f"domain in {k} ({self.n[axis] * cell:g} m)")
        if hi <= lo:
            raise g.where.error(f"the height limits {g.limits[0]:g} and {g.limits[1]:g} m lie "
                                f"in the same cell of {cell:g} m")
        self._check_fractal_memory(fb, (g.blades, 3), kept)
        try:
            rng = np.random.default_rng(g.seed)
        except (TypeError, ValueError) as e:
            raise g.where.error(f"seed: {e}") from None
        # acgpr's own draws, with gprMax 4.0.1's measured distributions (docs/gprmax_commands.md):
        # a uniform column of the face, a tip uniform in [lo, hi) cells, a root depth d with
        # P(d >= k) = 2**-k cells, cut at the box's far face.
        cols = rng.integers(g.p0[along], g.p1[along], size=g.blades)
        tips = rng.integers(lo, hi, size=g.blades)
        roots = np.minimum(rng.geometric(0.5, size=g.blades) - 1, top - fb.start[axis])
        stop[axis] = max(stop[axis], hi)
        return (axis, top, cols, tips, roots)

    @staticmethod
    def _blades(lawns: list, start: list[int], shape: tuple[int, int]) -> np.ndarray:
        """Boolean over the widened box: the cells the blades and their roots fill."""
        out = np.zeros(shape, dtype=bool)
        for axis, top, cols, tips, roots in lawns:
            along = 1 - axis
            # +1 where a blade's cells begin (the root's tip), -1 past its tip, summed along
            # the normal: the cells with a positive count lie in at least one blade.
            count = np.zeros((shape[along], shape[axis] + 1), dtype=np.int64)
            np.add.at(count, (cols - start[along], top - roots - start[axis]), 1)
            np.add.at(count, (cols - start[along], tips - start[axis]), -1)
            filled = np.cumsum(count, axis=1)[:, :-1] > 0
            out |= filled if axis == 1 else filled.T
        return out
