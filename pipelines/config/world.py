"""The ``[scenes]`` table (``generate.scenes``): which world the soil family's pipes and soils
come from (docs/design.md section 4, "The utilities world's distributions").

``--set scenes.materials=utilities`` (or ``generate.scenes.materials``) picks the world; a
``[scenes]`` TOML table sets its fields. The paper world is the default: its scenes are exactly
those of the ``[generate]`` ranges, and every field below but ``materials`` is then unused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ConfigError

#: Worlds of ``scenes.materials``: "paper" (the paper's pipes: PVC eps_r 4.0, concrete 4.94,
#: walls 10 % of the diameter; the ``[generate]`` ranges) and "utilities" (the pipe-physics
#: probe's steel, PVC and reinforced concrete pipes; the ranges below).
WORLDS: tuple[str, ...] = ("paper", "utilities")
#: (min, max) fields of :class:`ScenesConfig`, checked alike (finite, min <= max).
RANGE_FIELDS: tuple[str, ...] = (
    "metal_diameter", "shared_diameter", "pvc_eps", "pvc_sigma", "pvc_wall_fraction", "concrete_eps",
    "concrete_sigma", "partial_level", "depth", "sand", "clay", "mv")


def concrete_wall(outer_diameter: float) -> float:
    """The wall (m) of a reinforced concrete pipe of ``outer_diameter`` (m): bore / 12 + 25 mm
    (ASTM C76 walls A/B), i.e. (D + 0.3 m) / 14."""
    return (outer_diameter + 0.3) / 14.0


@dataclass(frozen=True)
class ScenesConfig:
    """The world of the soil family's scenes. Lengths in metres, conductivities in S/m,
    permittivities relative; a (min, max) range is drawn uniformly (a Latin hypercube stratum
    per scene). The utilities' sources: docs/design.md section 4."""

    materials: str = "paper"
    """the world, one of :data:`WORLDS`: "paper" (the ``[generate]`` ranges, the paper's
    pipes) or "utilities" (the fields below)"""
    metal_diameter: tuple[float, float] = (0.025, 0.6)
    """outer diameter of a steel / ductile iron pipe (m), a perfect conductor"""
    shared_diameter: tuple[float, float] = (0.30, 0.45)
    """outer diameter (m) that PVC and concrete pipes are both drawn from: one band, so that
    size does not tell them apart (the probe's matched band)"""
    pvc_eps: tuple[float, float] = (2.8, 3.3)
    """relative permittivity of a PVC / PE wall"""
    pvc_sigma: tuple[float, float] = (0.0, 0.0)
    """conductivity of a PVC / PE wall (S/m; lossless)"""
    pvc_wall_fraction: tuple[float, float] = (0.03, 0.06)
    """a PVC wall's thickness over the outer diameter (SDR 35-17)"""
    concrete_eps: tuple[float, float] = (6.0, 10.0)
    """relative permittivity of a (moist) reinforced concrete wall"""
    concrete_sigma: tuple[float, float] = (0.01, 0.05)
    """conductivity of a reinforced concrete wall (S/m)"""
    concrete_wall_spread: float = 0.10
    """a concrete wall is (D + 0.3 m) / 14 (:func:`concrete_wall`) times 1 +- this (uniform)"""
    cage_probability: float = 0.5
    """share of the concrete pipes that hold a rebar cage (labelled concrete all the same)"""
    cage_spacing: float = 0.15
    """circumferential spacing (m) of the cage's longitudinal bars at mid-wall (at least 4 bars)"""
    bar_diameter: float = 0.012
    """diameter (m) of a cage bar; a bar thinner than a cell is floored to one PEC cell"""
    fills: tuple[str, ...] = ("air", "water", "partial")
    """bore fills drawn (balanced, stratified): names of ``pipelines.vocabulary.UTILITY_FILLS``"""
    partial_level: tuple[float, float] = (0.2, 0.8)
    """a partly filled bore's water level, as a share of the bore's height (inside (0, 1))"""
    depth: tuple[float, float] = (0.3, 1.5)
    """crown depth (m) below the mean surface, one distribution for every material"""
    sand: tuple[float, float] = (0.2, 0.9)
    """the Peplinski soil's sand fraction"""
    clay: tuple[float, float] = (0.02, 0.5)
    """the Peplinski soil's clay fraction (at most 1 - sand in each scene)"""
    mv: tuple[float, float] = (0.02, 0.25)
    """the Peplinski soil's volumetric water fraction (eps_r about 4-25)"""
    cells_per_wavelength: float = 15.0
    """the cell rule: cells per shortest wavelength c / (2.8 f sqrt(eps_r)) in the soil and the
    world's walls (the paper world uses ``generate.cells_per_wavelength``)"""
    water_cells_per_wavelength: float = 10.0
    """the same in water, counted in a scene whose bore holds water (0: water not counted)"""
    receiver_noise: bool = True
    """add the receiver's noise floor to every stored trace (:mod:`pipelines.scenes.noise`;
    False: a noise-free receiver, as the paper's world)"""
    noise_floor_db: float = -100.0
    """the floor's RMS in dB of each B-scan's direct-wave peak (negative): band-limited to the
    antenna's band, independent per trace. -100 dB is where the pipe-physics probe found PVC and
    concrete separable (0.86-0.93 at 500 MHz-1 GHz, contrast >= 2); at -60 dB they were not"""

    def __post_init__(self) -> None:
        """ConfigError naming the first field that makes the world impossible."""
        if self.materials not in WORLDS:
            raise _bad("materials", f"must be one of {', '.join(WORLDS)} (got '{self.materials}')")
        for name in RANGE_FIELDS:
            _check_range(name, getattr(self, name))
        self._check_pipes()
        self._check_fills_and_soil()
        if not (math.isfinite(self.noise_floor_db) and self.noise_floor_db < 0):
            raise _bad("noise_floor_db", f"must be a finite number of dB below the direct wave, < 0 "
                                         f"(got {self.noise_floor_db})")
        for name in ("cells_per_wavelength", "water_cells_per_wavelength"):
            v = getattr(self, name)
            if not (math.isfinite(v) and (v > 0 or (v == 0 and name.startswith("water")))):
                raise _bad(name, f"must be a positive number of cells (got {v})")

    def _check_pipes(self) -> None:
        for name in ("metal_diameter", "shared_diameter"):
            if getattr(self, name)[0] <= 0:
                raise _bad(name, f"outer diameters must be > 0 m (got {getattr(self, name)!r})")
        for name in ("pvc_eps", "concrete_eps"):
            if getattr(self, name)[0] < 1:
                raise _bad(name, f"a relative permittivity must be at least 1 (got {getattr(self, name)!r})")
        for name in ("pvc_sigma", "concrete_sigma"):
            if getattr(self, name)[0] < 0:
                raise _bad(name, f"conductivities must be >= 0 S/m (got {getattr(self, name)!r})")
        lo, hi = self.pvc_wall_fraction
        if lo <= 0 or hi >= 0.5:
            raise _bad("pvc_wall_fraction", f"a wall of {hi:g} of the outer diameter is thicker than the "
                                            f"radius (must lie in (0, 0.5); got {self.pvc_wall_fraction!r})")
        if not (math.isfinite(self.concrete_wall_spread) and 0 <= self.concrete_wall_spread < 1):
            raise _bad("concrete_wall_spread", f"must lie in [0, 1) (got {self.concrete_wall_spread})")
        d = self.shared_diameter[0]
        thickest = concrete_wall(d) * (1 + self.concrete_wall_spread)
        if thickest >= d / 2:
            raise _bad("shared_diameter", f"a concrete pipe of {d:g} m would have a wall of up to {thickest:.3g} m "
                                          f"((D + 0.3 m) / 14 + {self.concrete_wall_spread:.0%}), thicker than its "
                                          f"radius {d / 2:g} m")
        if not 0 <= self.cage_probability <= 1:
            raise _bad("cage_probability", f"must be a probability in [0, 1] (got {self.cage_probability})")
        if not (math.isfinite(self.cage_spacing) and self.cage_spacing > 0):
            raise _bad("cage_spacing", f"must be > 0 m (got {self.cage_spacing})")
        thinnest = concrete_wall(d) * (1 - self.concrete_wall_spread)
        if not (math.isfinite(self.bar_diameter) and 0 < self.bar_diameter < thinnest):
            raise _bad("bar_diameter", f"must be > 0 and below the thinnest concrete wall {thinnest:.3g} m "
                                       f"(got {self.bar_diameter})")

    def _check_fills_and_soil(self) -> None:
        if not self.fills or len(set(self.fills)) != len(self.fills):
            raise _bad("fills", f"must name at least one fill, each once (got {self.fills!r})")
        lo, hi = self.partial_level
        if lo <= 0 or hi >= 1:
            raise _bad("partial_level", f"a partial fill's level must lie inside (0, 1) of the bore "
                                        f"(got {self.partial_level!r})")
        if self.depth[0] <= 0:
            raise _bad("depth", f"the crown must lie below the ground, depth > 0 m (got {self.depth!r})")
        for name in ("sand", "clay"):
            lo, hi = getattr(self, name)
            if lo < 0 or hi > 1:
                raise _bad(name, f"fractions must lie in [0, 1] (got {lo:g}, {hi:g})")
        if self.sand[1] + self.clay[0] > 1:
            raise _bad("clay", f"min clay {self.clay[0]:g} + max sand {self.sand[1]:g} exceeds 1")
        if self.mv[0] < 0 or self.mv[1] <= 0 or self.mv[1] >= 1:
            raise _bad("mv", f"water fractions must satisfy 0 <= min, 0 < max < 1 (got {self.mv!r})")

    @property
    def utilities(self) -> bool:
        """Whether this is the utilities world."""
        return self.materials == "utilities"

    @property
    def floor_db(self) -> float | None:
        """The receiver's floor (dB of the direct wave) a stored trace gets, None for none (the
        paper world, or ``receiver_noise`` off)."""
        return self.noise_floor_db if self.utilities and self.receiver_noise else None


def _bad(name: str, message: str) -> ConfigError:
    return ConfigError(f"scenes.{name}: {message}")


def _check_range(name: str, r) -> None:
    if len(r) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in r):
        raise _bad(name, f"must be two finite numbers (min, max) (got {r!r})")
    if r[0] > r[1]:
        what = "the band PVC and concrete share is empty" if name == "shared_diameter" else "inverted range"
        raise _bad(name, f"{what}: min {r[0]:g} is greater than max {r[1]:g}")
