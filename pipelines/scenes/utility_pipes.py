"""A utilities pipe as it is built: steel, PVC or reinforced concrete, its wall, its fill and
a concrete pipe's rebar cage, painted onto any grid with sub-cell averaging (docs/design.md
section 4, "The utilities world"; the pipe-physics probe, :mod:`pipelines.probe`, builds its
scenes from the same pipes).

* metal (steel / ductile iron): a perfect conductor, a solid disc (its inside is shielded);
* pvc / concrete: a wall of ``eps_wall``, ``sigma_wall`` (S/m) and thickness ``wall`` round a
  bore of air, water (eps_r 80, 0.05 S/m) or water up to a free surface (``partial``);
* a concrete pipe's cage: longitudinal steel bars evenly round the wall's mid-radius, as the
  2-D cross-section cuts them (labelled concrete all the same).

The geometry is continuous, so a scene has one geometry at every frequency: each grid holds
the area-weighted mean of what each of its cells holds (:mod:`pipelines.physics.subcell`,
the exact effective medium for Ez along the axis), over whatever the scene put there before
(soil, fractal soil, pavement). Lengths in metres, sigma in S/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pipelines.config.world import concrete_wall
from pipelines.physics.grid import rasterise
from pipelines.physics.model import FREE_SPACE, PEC, Material, Model, ModelError
from pipelines.physics.subcell import Paint, averaged_map_over, disc, disc_below
from pipelines.scenes.surfaces import WATER
from pipelines.vocabulary import MATERIALS, UTILITY_FILLS

__all__ = ["AIR", "WATER", "Pipe", "cage_bars", "concrete_wall", "paint_pipe", "pipe_paints", "water_level"]

PipeMaterial = Literal["metal", "pvc", "concrete"]
Fill = Literal["air", "water", "partial"]
AIR = FREE_SPACE
#: Supersampling of a cell (points per side) when its fractions are counted.
N_SUB = 8


def water_level(fill: str, fill_level: float) -> float:
    """Water's share of a bore's height: 0 for air, 1 for water, ``fill_level`` partial."""
    return {"air": 0.0, "water": 1.0}.get(fill, fill_level)


def cage_bars(mid_diameter: float, spacing: float = 0.15) -> int:
    """Longitudinal bars round a wall of mean diameter ``mid_diameter`` (m), ``spacing`` (m)
    apart along the circumference, at least 4."""
    return max(4, round(math.pi * mid_diameter / spacing))


@dataclass(frozen=True)
class Pipe:
    """A buried pipe (axis out of the plane).

    material: metal (PEC), pvc or concrete (:data:`pipelines.vocabulary.MATERIALS`).
    outer_diameter (m). wall (m), eps_wall, sigma_wall (S/m): the wall of a pvc or concrete
    pipe (ignored for metal). fill: air, water or partial
    (:data:`pipelines.vocabulary.UTILITY_FILLS`), with fill_level the water's share of the
    bore's height (0..1; partial only). cage_bars: longitudinal steel bars of
    ``bar_diameter`` (m) evenly round the wall's mid-radius of a concrete pipe (0: none)."""

    material: PipeMaterial
    outer_diameter: float
    wall: float = 0.0
    eps_wall: float = 1.0
    sigma_wall: float = 0.0
    fill: Fill = "air"
    fill_level: float = 0.0
    cage_bars: int = 0
    bar_diameter: float = 0.012

    def __post_init__(self) -> None:
        if self.cage_bars and self.material != "concrete":
            raise ModelError(f"cage_bars: only a concrete pipe has a rebar cage (got '{self.material}')")
        if self.cage_bars < 0 or not (0 < self.bar_diameter < self.wall or not self.cage_bars):
            raise ModelError(f"cage_bars must be >= 0 and bar_diameter below the wall {self.wall:g} m "
                             f"(got {self.cage_bars}, {self.bar_diameter})")
        if self.material not in MATERIALS:
            raise ModelError(f"pipe material must be one of {', '.join(MATERIALS)} (got '{self.material}')")
        if self.fill not in UTILITY_FILLS:
            raise ModelError(f"pipe fill must be one of {', '.join(UTILITY_FILLS)} (got '{self.fill}')")
        if not (math.isfinite(self.outer_diameter) and self.outer_diameter > 0):
            raise ModelError(f"pipe outer_diameter must be a positive length in m (got {self.outer_diameter})")
        if self.material != "metal":
            if not (math.isfinite(self.wall) and 0 < self.wall < self.outer_diameter / 2):
                raise ModelError(f"pipe wall must be positive and thinner than the radius "
                                 f"{self.outer_diameter / 2:g} m (got {self.wall})")
            if not (math.isfinite(self.eps_wall) and self.eps_wall >= 1.0):
                raise ModelError(f"pipe eps_wall must be at least 1 (got {self.eps_wall})")
            if not (math.isfinite(self.sigma_wall) and self.sigma_wall >= 0.0):
                raise ModelError(f"pipe sigma_wall must be non-negative S/m (got {self.sigma_wall})")
        if not (0.0 <= self.fill_level <= 1.0):
            raise ModelError(f"pipe fill_level must lie in [0, 1] (got {self.fill_level})")

    @property
    def bore(self) -> float:
        """Inner diameter (m); 0 for metal."""
        return 0.0 if self.material == "metal" else self.outer_diameter - 2.0 * self.wall

    @property
    def water_level(self) -> float:
        """Water's share of the bore's height: 0 air, 1 water, fill_level partial."""
        return water_level(self.fill, self.fill_level)

    def wall_material(self) -> Material:
        return PEC if self.material == "metal" else Material(f"{self.material}_wall", self.eps_wall,
                                                             self.sigma_wall)


def pipe_paints(pipe: Pipe, centre: tuple[float, float], dx: float = 0.0) -> list[Paint]:
    """The pipe as shapes painted in order: the outer disc of wall, the bore of air, the water,
    the cage's bars. A bar thinner than a cell ``dx`` would fall under the half-cover rule of
    a perfect conductor (:mod:`pipelines.physics.subcell`) and vanish: it is floored to the one
    cell that holds its centre (centre snapped to that cell's centre, radius 0.6 dx)."""
    cx, cy = centre
    r = pipe.outer_diameter / 2
    out = [Paint(disc(cx, cy, r), pipe.wall_material())]
    if pipe.material == "metal":
        return out
    rb = r - pipe.wall
    out.append(Paint(disc(cx, cy, rb), AIR))
    if pipe.water_level > 0:
        out.append(Paint(disc_below(cx, cy, rb, cy - rb + 2 * rb * pipe.water_level), WATER))
    mid = r - pipe.wall / 2
    for k in range(pipe.cage_bars):
        a = 2 * math.pi * k / pipe.cage_bars
        bx, by, rad = cx + mid * math.cos(a), cy + mid * math.sin(a), pipe.bar_diameter / 2
        if dx > 0 and rad < 0.6 * dx:
            bx, by, rad = (math.floor(bx / dx) + 0.5) * dx, (math.floor(by / dx) + 0.5) * dx, 0.6 * dx
        out.append(Paint(disc(bx, by, rad), PEC))
    return out


def paint_pipe(model: Model, pipe: Pipe, centre: tuple[float, float], prefix: str = "pipe_mix") -> None:
    """Add ``pipe`` (axis at ``centre``, m) to ``model``, averaged over the cells it cuts and
    over what the model put in them before (its geometry so far, rasterised): one
    :class:`~pipelines.physics.model.MaterialMap` over the pipe's box, whose untouched cells
    are left as they were, and the materials it needs (mixtures named ``{prefix}{k}``)."""
    dx, dy = model.cell
    if abs(dx - dy) > 1e-12 * dx:
        raise ModelError(f"paint_pipe needs square cells (got {dx} x {dy} m)")
    nx, ny = model.shape
    r = pipe.outer_diameter / 2 + 2 * dx
    i0, j0 = max(0, math.floor((centre[0] - r) / dx)), max(0, math.floor((centre[1] - r) / dx))
    i1, j1 = min(nx, math.ceil((centre[0] + r) / dx)), min(ny, math.ceil((centre[1] + r) / dx))
    if i1 <= i0 or j1 <= j0:
        raise ModelError(f"the pipe at {centre} m lies outside the domain {model.domain} m")
    cells = rasterise(model)
    ids, local = np.unique(cells.material[i0:i1, j0:j1], return_inverse=True)
    backgrounds = [cells.materials[k] for k in ids]
    mmap, mats = averaged_map_over(pipe_paints(pipe, centre, dx), backgrounds,
                                   local.reshape(i1 - i0, j1 - j0).astype(np.int32),
                                   (i0, j0, i1 - i0, j1 - j0), dx, dy, N_SUB, prefix)
    clash = [n for n in mats if n in model.materials and model.materials[n] != mats[n]]
    if clash:
        raise ModelError(f"the pipe's materials {clash} clash with the model's own of those names")
    model.materials.update(mats)
    model.geometry.append(mmap)
