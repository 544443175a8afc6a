"""The FDTD model description: what a gprMax input file or an acgpr TOML file holds.

Everything here is plain data in SI units (metres, seconds, S/m). A :class:`Model` is
built by a reader (:mod:`pipelines.physics.model_io`) or by code (scenes), and turned
into update coefficients by :mod:`pipelines.physics.grid`. Nothing here runs physics.

Geometry follows gprMax's rule "a later object overrides an earlier one": objects are
rasterised in list order onto the cell grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Union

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
class Material:
    """An isotropic, non-magnetic material.

    eps_r: relative permittivity (eps_inf for a dispersive material).
    sigma: static conductivity in S/m.
    poles: Debye poles (empty for a non-dispersive material).
    pec: perfect electric conductor (eps_r and sigma are then ignored).
    """

    name: str
    eps_r: float = 1.0
    sigma: float = 0.0
    poles: tuple[DebyePole, ...] = ()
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


@dataclass(frozen=True)
class Source:
    """A z-directed Hertzian dipole (a line current in 2-D) at (x, y) metres."""

    x: float
    y: float
    waveform: str
    polarisation: Literal["z"] = "z"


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


GeometryObject = Union[Box, Cylinder, Mask, MaterialMap]


@dataclass
class Model:
    """A complete 2-D TMz model.

    domain: (lx, ly) in metres; cell: (dx, dy) in metres; time_window in seconds.
    materials: user materials by name (``pec`` and ``free_space`` are always known).
    geometry: objects rasterised in order; the background is free space.
    src_step, rx_step: (dx, dy) metres moved per trace of a B-scan.
    pml_cells: CFS-PML thickness on each of the four sides, in cells.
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
