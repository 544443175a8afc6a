"""The ``[generate]`` and ``[walls]`` sections: the dataset stage's scenes (docs/design.md section 4)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from .world import ScenesConfig

#: Scene families of ``generate.family``.
FAMILIES: tuple[str, ...] = ("soil", "wall")
#: Array types a shard may store its traces in (``store_dtype``).
STORE_DTYPES: tuple[str, ...] = ("float16", "float32")
#: Structural wall types of ``walls.wall_types``.
WALL_TYPES: tuple[str, ...] = ("concrete", "brick")
#: How long each soil B-scan is simulated (``generate.window_rule``).
WINDOW_RULES: tuple[str, ...] = ("fixed", "pipe")
#: Fields that change nothing under ``window_rule = "fixed"``: left out of the dataset's config
#: hash there (:func:`dataset_fields`), so datasets made before they existed keep their hash.
WINDOW_FIELDS: tuple[str, ...] = ("window_rule", "window_periods", "window_taper_periods")


@dataclass(frozen=True)
class GenerateConfig:
    """The dataset stage (docs/design.md section 4). Lengths in metres, frequencies in Hz,
    times in seconds. The stage checks its fields here; the sampler
    (:mod:`pipelines.scenes.sampler`) checks the scene ranges against the domain."""

    family: str = "soil"
    """"soil" (buried pipes under the four media, every field below) or "wall" (indoor walls at
    1.6 GHz, the ``[walls]`` section; the fields below are then unused)"""
    scenes: ScenesConfig = field(default_factory=ScenesConfig)
    """the soil family's world (``--set scenes.materials=paper|utilities``, a ``[scenes]``
    table): the paper's pipes and the ranges below, or the utilities' (:mod:`.world`)"""
    scenes_per_material: int = 100
    """scenes per pipe material (each simulated at every frequency)"""
    frequencies: tuple[float, float, float] = (250e6, 375e6, 500e6)
    """Ricker centre frequencies (low, mid, high) of the antenna configurations (Hz). quick:
    32 traces at a quarter wavelength (500 MHz) hold the whole hyperbola in 97 % of the
    in-window B-scans; 250/400/600 MHz would need 36 traces and 1.1e12 cell updates for 300
    scenes instead of 7.1e11 (costs: docs/experiments.md, "2026-12-22: timings moved out of
    code comments"). The smoke and paper presets set their own frequencies and lines."""
    n_traces: int = 32
    """traces per B-scan, equally spaced over the scene's survey line (centred on it)"""
    n_samples: int = 256
    """time samples per stored trace after anti-aliased resampling to ``time_window``"""
    trace_spacing: float = 0.0
    """metres between traces; 0 = each scene's spatial Nyquist spacing, a quarter wavelength at
    the highest frequency in its medium (pipelines.scenes.line)"""
    line_length: float = 2.0
    """the longest survey line (m); a scene's line is (n_traces - 1) x spacing, capped here"""
    time_window: float = 15e-9
    """recorded time per trace (s): the stored record is ``n_samples`` samples over it at every
    frequency; the longest time any B-scan is simulated (``window_rule``)"""
    window_rule: str = "fixed"
    """how long each B-scan is simulated, one of :data:`WINDOW_RULES`: "fixed" = ``time_window`` at
    every frequency (the smoke and quick presets); "pipe" = per scene and frequency, up to the peak
    of the echo from the far side of this scene's pipe (two-way through the medium's slowest
    layers and the pipe's fill, pipelines.scenes.window) plus ``window_periods`` periods, at most
    ``time_window``; the grid's soil then reaches only as deep as that window can see. The stored
    record keeps its ``time_window`` axis: exact up to the taper, zero after the simulated window"""
    window_periods: float = 4.0
    """rule "pipe": periods of the centre frequency (1 / f, s) simulated after the far-side echo's
    peak: the wavelet's tail, the ground-truth box's legs (its 3 periods after the apex) and the taper"""
    window_taper_periods: float = 1.0
    """rule "pipe": the last periods of the simulated window, in which the record fades to zero
    (raised cosine), so that it ends without a step"""
    diameter: tuple[float, float] = (0.03, 0.3)
    """(min, max) range sampled for the pipe's diameter (m)"""
    depth: tuple[float, float] = (0.1, 0.5)
    """(min, max) range sampled for the pipe's depth (m)"""
    x_offset: tuple[float, float] = (-0.15, 0.15)
    """(min, max) range sampled for the pipe's offset along the line (m)"""
    sand: tuple[float, float] = (0.1, 0.9)
    """(min, max) range of the soil's sand fraction"""
    clay: tuple[float, float] = (0.05, 0.5)
    """(min, max) range of the soil's clay fraction"""
    mv: tuple[float, float] = (0.001, 0.25)
    """(min, max) water-fraction range of the soil"""
    media: tuple[str, ...] = ("dry_sand", "wet_sand", "pavement", "heterogeneous")
    """media sampled (balanced, stratified)"""
    surfaces: tuple[str, ...] = ("smooth", "rough", "water", "grass")
    """surfaces sampled (balanced, stratified)"""
    materials: tuple[str, ...] = ("metal", "pvc", "concrete")
    """pipe materials sampled (balanced, stratified)"""
    fills: tuple[str, ...] = ("solid", "air", "water")
    """pipe fills sampled (balanced, stratified)"""
    cells_per_wavelength: float = 10.0
    """grid resolution at ~2.8 x the centre frequency in the soil"""
    air_gap: float = 0.06
    """air above the ground inside the domain (m; antenna at the surface, in the air)"""
    margin: float = 0.1
    """extra soil below the pipe and beside the line (m)"""
    n_soil_materials: int = 8
    """Peplinski materials in a heterogeneous (fractal) soil"""
    split: tuple[float, float, float] = (0.7, 0.15, 0.15)
    """(train, val, test) fractions of scenes"""
    shard_size: int = 16
    """scenes per shard file"""
    seed: int = 0
    """master seed of the sampler"""
    store_dtype: str = "float16"
    """array type of the stored traces, one of :data:`STORE_DTYPES`"""

    def __post_init__(self):
        if self.family not in FAMILIES:
            raise ValueError(f"generate.family must be one of {', '.join(FAMILIES)} (got '{self.family}')")
        if self.store_dtype not in STORE_DTYPES:
            raise ValueError(f"generate.store_dtype must be one of {', '.join(STORE_DTYPES)} "
                             f"(got '{self.store_dtype}')")
        for name in ("n_samples", "n_traces", "shard_size", "scenes_per_material"):
            if getattr(self, name) < (2 if name == "n_samples" else 1):
                raise ValueError(f"generate.{name} must be at least {2 if name == 'n_samples' else 1} "
                                 f"(got {getattr(self, name)})")
        if not self.time_window > 0:
            raise ValueError(f"generate.time_window must be positive (got {self.time_window})")
        if not self.frequencies or any(not f > 0 for f in self.frequencies):
            raise ValueError(f"generate.frequencies must be positive (got {self.frequencies})")
        self._check_window()

    def _check_window(self) -> None:
        """ValueError naming the window field that is impossible."""
        if self.window_rule not in WINDOW_RULES:
            raise ValueError(f"generate.window_rule must be one of {', '.join(WINDOW_RULES)} "
                             f"(got '{self.window_rule}')")
        for name in ("window_periods", "window_taper_periods"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"generate.{name} must be a finite number of periods >= 0 (got {v})")
        if self.window_taper_periods > self.window_periods:
            raise ValueError(f"generate.window_taper_periods ({self.window_taper_periods:g}) must not exceed "
                             f"generate.window_periods ({self.window_periods:g})")


def dataset_fields(cfg: GenerateConfig) -> dict:
    """The generate section as the dataset's config hash sees it: every field, except the
    :data:`WINDOW_FIELDS` under ``window_rule = "fixed"`` (they change nothing there)."""
    out = asdict(cfg)
    if cfg.window_rule == "fixed":
        for name in WINDOW_FIELDS:
            out.pop(name)
    return out


@dataclass(frozen=True)
class WallConfig:
    """The wall scene family (``generate.family = "wall"``, the ``pgpr`` preset): indoor walls
    at 1.6 GHz that resemble P-GPR's acquisition (pipelines.scenes.walls). Lengths in metres,
    times in seconds, frequencies in Hz; (min, max) ranges are sampled uniformly per scene."""

    n_scenes: int = 96
    """scenes in the dataset"""
    split: tuple[float, float, float] = (0.8, 0.2, 0.0)
    """(train, val, test) fractions of scenes, as the generate section's"""
    seed: int = 0
    """master seed of the sampler, as the generate section's"""
    shard_size: int = 8
    """scenes per shard file, as the generate section's"""
    store_dtype: str = "float16"
    """array type of the stored traces, as the generate section's"""
    frequency: float = 1.6e9
    """the antenna centre frequency (Hz)"""
    time_window: float = 8.5e-9
    """the stored record (s): 8 ns of image plus 0.5 ns the renderer may cut from the start as
    pre-trigger"""
    n_samples: int = 272
    """samples of the stored record: 272 samples of 31.25 ps, so 256 rows cover 8 ns as in P-GPR"""
    cells_per_wavelength: float = 10.0
    """grid resolution at 2.8 x frequency in the slowest wall material"""
    trace_spacing: float = 0.0
    """metres between traces; 0 = a quarter wavelength in the slowest wall material"""
    line_length: tuple[float, float] = (0.5, 3.0)
    """survey lines of 0.5-3 m (P-GPR's 95-3,081 columns at ~2 mm)"""
    chunk_traces: int = 32
    """traces per chunk; each chunk of traces is simulated on its own domain"""
    margin: float = 0.25
    """wall beside each chunk's traces on its domain (m)"""
    wall_types: tuple[str, ...] = ("concrete", "brick")
    """"concrete" (reinforced) and/or "brick" (:data:`WALL_TYPES`)"""
    thickness: tuple[float, float] = (0.1, 0.24)
    """thickness of the structural wall (m)"""
    concrete_eps: tuple[float, float] = (5.5, 9.0)
    """relative permittivity of concrete"""
    concrete_sigma: tuple[float, float] = (0.005, 0.04)
    """conductivity of concrete (S/m)"""
    brick_eps: tuple[float, float] = (3.0, 5.5)
    """relative permittivity of brick"""
    brick_sigma: tuple[float, float] = (0.002, 0.02)
    """conductivity of brick (S/m)"""
    plaster_thickness: tuple[float, float] = (0.01, 0.03)
    """plaster thickness (m)"""
    plaster_eps: tuple[float, float] = (2.5, 5.0)
    """relative permittivity of plaster"""
    tile_probability: float = 0.3
    """probability of a tile layer"""
    tile_thickness: tuple[float, float] = (0.006, 0.012)
    """tile thickness (m)"""
    tile_eps: tuple[float, float] = (5.0, 8.0)
    """relative permittivity of tiles"""
    mortar_spacing: tuple[float, float] = (0.2, 0.6)
    """spacing of the brick joints (m; the block length)"""
    mortar_eps: tuple[float, float] = (5.0, 8.0)
    """relative permittivity of the mortar of the brick joints"""
    rebar_spacing: tuple[float, float] = (0.1, 0.3)
    """spacing of the reinforcing bars (m)"""
    rebar_diameter: tuple[float, float] = (0.006, 0.02)
    """diameter of the reinforcing bars (m)"""
    rebar_cover: tuple[float, float] = (0.015, 0.05)
    """concrete over the reinforcing bars, below the plaster (m)"""
    second_layer_probability: float = 0.5
    """probability of a second layer of reinforcing bars"""
    layer_gap: tuple[float, float] = (0.04, 0.1)
    """gap between the two layers of reinforcing bars (m)"""
    pipe_count_weights: tuple[float, ...] = (0.2, 0.4, 0.25, 0.15)
    """relative weights of 0, 1, 2, ... pipes per line"""
    ppr_diameter: tuple[float, float] = (0.02, 0.032)
    """diameter of a water-filled PPR pipe (m)"""
    ppr_eps: tuple[float, float] = (2.2, 2.6)
    """relative permittivity of PPR"""
    pvc_diameter: tuple[float, float] = (0.016, 0.032)
    """diameter of an air-filled PVC conduit (m)"""
    pvc_eps: tuple[float, float] = (2.8, 3.4)
    """relative permittivity of PVC"""
    pipe_depth: tuple[float, float] = (0.01, 0.05)
    """surface to the pipe's top (m)"""
    antenna_gap: tuple[float, float] = (0.002, 0.01)
    """air between the antennas and the wall (m)"""
    box_delay_periods: float = 0.5
    """the label box of a hyperbola (pipelines.scenes.walls.wall_truth), fitted to the median size
    of P-GPR's train labels: laterally out to where the echo is this many periods late"""
    box_above_periods: float = 0.5
    """the label box starts this many periods before the apex (as ``box_delay_periods``)"""
    box_below_periods: float = 0.5
    """the label box ends this many periods after the latest edge (as ``box_delay_periods``)"""

    def __post_init__(self):
        """ValueError naming the first field that makes sampling or simulation impossible
        (ranges, probabilities, categories, counts)."""

        def bad(name: str, msg: str) -> ValueError:
            return ValueError(f"walls.{name}: {msg}")

        for f in ("n_scenes", "shard_size", "n_samples", "chunk_traces"):
            v = getattr(self, f)
            if int(v) != v or v < (2 if f in ("n_samples", "chunk_traces") else 1):
                raise bad(f, f"must be an integer of at least {2 if f in ('n_samples', 'chunk_traces') else 1} (got {v})")
        for f in ("frequency", "time_window", "cells_per_wavelength"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise bad(f, f"must be a positive number (got {v})")
        if not (math.isfinite(self.trace_spacing) and self.trace_spacing >= 0):
            raise bad("trace_spacing", f"must be >= 0 m (0 = a quarter wavelength) (got {self.trace_spacing})")
        ranges = ("line_length", "thickness", "concrete_eps", "concrete_sigma", "brick_eps", "brick_sigma",
                  "plaster_thickness", "plaster_eps", "tile_thickness", "tile_eps", "mortar_spacing", "mortar_eps",
                  "rebar_spacing", "rebar_diameter", "rebar_cover", "layer_gap", "ppr_diameter", "ppr_eps",
                  "pvc_diameter", "pvc_eps", "pipe_depth", "antenna_gap")
        for f in ranges:
            r = getattr(self, f)
            if len(r) != 2 or not all(math.isfinite(v) and v >= 0 for v in r) or r[0] > r[1]:
                raise bad(f, f"must be (min, max) with 0 <= min <= max (got {r!r})")
        for f in ("concrete_eps", "brick_eps", "plaster_eps", "tile_eps", "mortar_eps", "ppr_eps", "pvc_eps"):
            if getattr(self, f)[0] < 1:
                raise bad(f, f"relative permittivities must be >= 1 (got {getattr(self, f)!r})")
        for f in ("line_length", "thickness", "rebar_spacing", "rebar_diameter", "ppr_diameter", "pvc_diameter"):
            if getattr(self, f)[0] <= 0:
                raise bad(f, f"must be > 0 m (got {getattr(self, f)!r})")
        for f in ("tile_probability", "second_layer_probability"):
            if not 0 <= getattr(self, f) <= 1:
                raise bad(f, f"must be a probability in [0, 1] (got {getattr(self, f)})")
        w = self.pipe_count_weights
        if not w or any(not (math.isfinite(v) and v >= 0) for v in w) or sum(w) <= 0:
            raise bad("pipe_count_weights", f"must be weights >= 0 with a positive sum (got {w!r})")
        unknown = [t for t in self.wall_types if t not in WALL_TYPES]
        if not self.wall_types or unknown:
            raise bad("wall_types", f"must name some of {', '.join(WALL_TYPES)} (got {self.wall_types!r})")
        if len(self.split) != 3 or any(v < 0 for v in self.split) or abs(sum(self.split) - 1) > 1e-6:
            raise bad("split", f"must be three fractions >= 0 that sum to 1 (got {self.split!r})")
        for f in ("box_delay_periods", "box_above_periods", "box_below_periods", "margin"):
            if not (math.isfinite(getattr(self, f)) and getattr(self, f) >= 0):
                raise bad(f, f"must be >= 0 (got {getattr(self, f)})")
