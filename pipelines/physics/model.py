"""The FDTD model description: what a gprMax input file or an acgpr TOML file holds.

Everything here is plain data in SI units (metres, seconds, S/m). A :class:`Model` is
built by a reader (:mod:`pipelines.physics.model_io`) or by code (scenes), and turned
into update coefficients by :mod:`pipelines.physics.grid`. Nothing here runs physics.

Geometry follows gprMax's rule "a later object overrides an earlier one": objects are
rasterised in list order onto the cell grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional, Union

import numpy as np

WaveformKind = Literal["ricker", "gaussian", "gaussiandot", "gaussiandotnorm", "gaussiandotdot",
                       "gaussiandotdotnorm", "gaussianprime", "gaussiandoubleprime"]
WAVEFORM_KINDS: tuple[str, ...] = WaveformKind.__args__  # type: ignore[attr-defined]

BUILTIN_MATERIALS = ("pec", "free_space")


class ModelError(ValueError):
    """A model that cannot be simulated; the message names the offending item."""


@dataclass(frozen=True)
class DebyePole:
    """One Debye relaxation term: delta_eps / (1 + j omega tau).

    delta_eps: relative permittivity step (eps_s - eps_inf contribution), dimensionless.
    tau: relaxation time in seconds (> 0).
    """

    delta_eps: float
    tau: float


@dataclass(frozen=True)
class LorentzPole:
    """One Lorentz pole pair (gprMax ``#add_dispersion_lorentz``).

    Susceptibility chi(t) = Re{-j gamma exp((-delta + j beta) t)} with W = 2 pi omega,
    beta = sqrt(W^2 - delta^2) and gamma = W^2 delta_eps / beta.
    delta_eps: permittivity step (dimensionless); omega: pole frequency in Hz; delta:
    damping in 1/s (used as given, as gprMax 4.0.1 does).
    """

    delta_eps: float
    omega: float
    delta: float

    @property
    def tau(self) -> tuple:
        """A key that groups equal poles (used to count distinct poles)."""
        return ("lorentz", self.omega, self.delta)


@dataclass(frozen=True)
class DrudePole:
    """One Drude pole (gprMax ``#add_dispersion_drude``).

    Susceptibility chi(t) = (W^2 / gamma) (1 - exp(-gamma t)), W = 2 pi omega_p;
    omega_p: plasma frequency in Hz; gamma: inverse relaxation time in 1/s (as given).
    """

    omega_p: float
    gamma: float

    @property
    def delta_eps(self) -> float:
        """No finite static step: 0 here (the resolution check uses eps_r alone)."""
        return 0.0

    @property
    def tau(self) -> tuple:
        return ("drude", self.omega_p, self.gamma)


Pole = Union[DebyePole, LorentzPole, DrudePole]


@dataclass(frozen=True)
class Material:
    """An isotropic, non-magnetic material.

    eps_r: relative permittivity (eps_inf for a dispersive material).
    sigma: static conductivity in S/m.
    poles: Debye (and, from gprMax files, Lorentz / Drude) poles; empty if non-dispersive.
    pec: perfect electric conductor (eps_r and sigma are then ignored).
    """

    name: str
    eps_r: float = 1.0
    sigma: float = 0.0
    poles: tuple[Pole, ...] = ()
    pec: bool = False

    @property
    def dispersive(self) -> bool:
        return bool(self.poles)


PEC = Material("pec", pec=True)
FREE_SPACE = Material("free_space", 1.0, 0.0)


@dataclass(frozen=True)
class Waveform:
    """A source time function; amplitude in A (Hertzian dipole current), frequency in Hz."""

    kind: WaveformKind
    amplitude: float
    frequency: float
    name: str


@dataclass(frozen=True, eq=False)
class ExcitationWaveform:
    """A source time function read from a gprMax ``#excitation_file`` column.

    values: amplitudes (A for a Hertzian or magnetic dipole, V for a voltage source);
    times: their sample times in seconds, or None for 0, dt, 2 dt, ... of the model;
    interpolation: scipy ``interp1d`` kind (``linear`` when not given); fill_value: its
    ``fill_value`` (None: scipy's default, which refuses times outside the samples).
    """

    name: str
    values: np.ndarray
    times: Optional[np.ndarray] = None
    interpolation: str = "linear"
    fill_value: Optional[object] = None
    kind: str = "user"
    frequency: float = 0.0


SourceKind = Literal["hertzian", "magnetic", "voltage"]


@dataclass(frozen=True)
class Source:
    """A source at (x, y) metres.

    kind ``hertzian``: a z-directed Hertzian dipole (a line current of the waveform's
    amperes in 2-D); ``magnetic``: a magnetic dipole on Hx or Hy (polarisation x or y);
    ``voltage``: a z-directed voltage source of ``resistance`` ohms on the Ez node (0: a
    hard source that sets Ez = -V / dz). start / stop: seconds the source is on (gprMax's
    optional f4 f5; None: the whole time window).
    """

    x: float
    y: float
    waveform: str
    polarisation: Literal["x", "y", "z"] = "z"
    kind: SourceKind = "hertzian"
    resistance: float = 0.0
    start: Optional[float] = None
    stop: Optional[float] = None

    @property
    def classic(self) -> bool:
        """The one source type the batched engines run: a Hertzian dipole always on."""
        return self.kind == "hertzian" and self.start is None and self.stop is None


@dataclass(frozen=True)
class Receiver:
    """A field probe at (x, y) metres; records Ez, Hx, Hy at the node of that cell."""

    x: float
    y: float


@dataclass(frozen=True)
class Box:
    """Axis-aligned rectangle [x0, x1] x [y0, y1] metres filled with one material."""

    x0: float
    y0: float
    x1: float
    y1: float
    material: str
    smoothing: bool = True


@dataclass(frozen=True)
class Cylinder:
    """Circular disc (a cylinder along z) centred at (cx, cy) metres with radius metres."""

    cx: float
    cy: float
    radius: float
    material: str
    smoothing: bool = True


@dataclass(frozen=True, eq=False)
class Mask:
    """Cells given by a boolean array of shape (nx, ny) take one material."""

    cells: np.ndarray
    material: str
    smoothing: bool = True


@dataclass(frozen=True, eq=False)
class MaterialMap:
    """Cells in the box [x0, x1] x [y0, y1] take materials by index.

    index: int array of shape (nx_box, ny_box) (cells of the box, x first), values index
    into ``materials``; a negative value leaves that cell unchanged. Used for fractal soils.
    """

    x0: float
    y0: float
    x1: float
    y1: float
    index: np.ndarray
    materials: tuple[str, ...]
    smoothing: bool = True


@dataclass(frozen=True)
class Triangle:
    """Triangular prism along z with apexes (x, y) metres; cells whose centres it holds."""

    points: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    material: str
    smoothing: bool = True


@dataclass(frozen=True)
class Sector:
    """Cylindrical sector along z: centre (cx, cy) m, radius m, from ``start`` degrees
    (0 = +x) anticlockwise through ``sweep`` degrees."""

    cx: float
    cy: float
    radius: float
    start: float
    sweep: float
    material: str
    smoothing: bool = True


@dataclass(frozen=True)
class NodeLine:
    """Ez nodes from (x0, y0) to (x1, y1) metres (a line along x or y, or one node)
    forced to a material: gprMax's z-directed ``#edge`` or a ``#plate`` normal to x or y."""

    x0: float
    y0: float
    x1: float
    y1: float
    material: str


GeometryObject = Union[Box, Cylinder, Mask, MaterialMap, Triangle, Sector, NodeLine]


@dataclass(frozen=True)
class PmlCfs:
    """One CFS term of the PML (gprMax ``#pml_cfs``): for each of alpha (S/m), kappa
    (dimensionless) and sigma (S/m) a (scaling, direction, min, max); sigma max None means
    gprMax's optimal value."""

    alpha: tuple[str, str, float, float]
    kappa: tuple[str, str, float, float]
    sigma: tuple[str, str, float, Optional[float]]


#: gprMax's default CFS term: alpha 0, kappa 1, sigma quartic up to its optimum.
DEFAULT_CFS = PmlCfs(("constant", "forward", 0.0, 0.0), ("constant", "forward", 1.0, 1.0),
                     ("quartic", "forward", 0.0, None))


@dataclass
class Model:
    """A complete 2-D TMz model.

    domain: (lx, ly) in metres; cell: (dx, dy) in metres; time_window in seconds.
    materials: user materials by name (``pec`` and ``free_space`` are always known).
    geometry: objects rasterised in order; the background is free space.
    src_step, rx_step: (dx, dy) metres moved per trace of a B-scan.
    pml_cells: CFS-PML thickness on each of the four sides, in cells.
    dt_factor: the time step is dt_factor times the CFL limit (gprMax
    ``#time_step_stability_factor``, in (0, 1]).
    pml_formulation: ``HORIPML`` (gprMax's default) or ``MRIPML``; pml_cfs: the CFS terms
    (empty: gprMax's default first-order term, :data:`DEFAULT_CFS`).
    trace_positions: per trace, the (x, y) metres of every source (None: off in that
    trace) and every receiver (gprMax ``#study``); None: the first trace's positions moved
    by src_step / rx_step.
    """

    domain: tuple[float, float]
    cell: tuple[float, float]
    time_window: float
    title: str = ""
    materials: dict[str, Material] = field(default_factory=dict)
    waveforms: dict[str, Waveform] = field(default_factory=dict)
    sources: list[Source] = field(default_factory=list)
    receivers: list[Receiver] = field(default_factory=list)
    geometry: list[GeometryObject] = field(default_factory=list)
    src_step: tuple[float, float] = (0.0, 0.0)
    rx_step: tuple[float, float] = (0.0, 0.0)
    pml_cells: int = 10
    dt_factor: float = 1.0
    pml_formulation: str = "HORIPML"
    pml_cfs: tuple[PmlCfs, ...] = ()
    trace_positions: Optional[list[tuple[tuple[Optional[tuple[float, float]], ...],
                                         tuple[tuple[float, float], ...]]]] = None

    @property
    def classic(self) -> bool:
        """True when the batched engines (native, torch) run this model: one always-on
        Hertzian dipole, one receiver, Debye poles only, the CFL time step, the default PML
        and no per-trace study; anything else runs on :mod:`.solver_extended`."""
        poles_ok = all(isinstance(p, DebyePole) for m in self.materials.values() for p in m.poles)
        shapes_ok = all(isinstance(g, (Box, Cylinder, Mask, MaterialMap)) for g in self.geometry)
        return (len(self.sources) == 1 and self.sources[0].classic and len(self.receivers) == 1
                and poles_ok and shapes_ok and self.dt_factor == 1.0 and not self.pml_cfs
                and self.trace_positions is None
                and not isinstance(self.waveforms.get(self.sources[0].waveform), ExcitationWaveform))

    def material(self, name: str) -> Material:
        """The material called ``name``; raises ModelError naming it when unknown."""
        if name in self.materials:
            return self.materials[name]
        if name == "pec":
            return PEC
        if name == "free_space":
            return FREE_SPACE
        known = ", ".join(sorted(set(self.materials) | set(BUILTIN_MATERIALS)))
        raise ModelError(f"unknown material '{name}' (known: {known})")

    @property
    def shape(self) -> tuple[int, int]:
        """Number of cells (nx, ny)."""
        return (cells_in(self.domain[0], self.cell[0]), cells_in(self.domain[1], self.cell[1]))


def cells_in(length: float, d: float) -> int:
    """Number of whole cells of size d in length, robust to float round-off (gprMax rounds)."""
    return int(round(length / d))
