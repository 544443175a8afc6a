"""The ``[generate]`` and ``[walls]`` sections: the dataset stage's scenes (docs/design.md section 4)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GenerateConfig:
    """The dataset stage (docs/design.md section 4). Lengths in metres, frequencies in Hz, times in s.

    family: "soil" (buried pipes under the four media, every field below) or "wall" (indoor
    walls at 1.6 GHz, the ``[walls]`` section; the fields below are then unused).
    scenes_per_material: scenes per pipe material (each simulated at every frequency).
    frequencies: Ricker centre frequencies (low, mid, high) of the antenna configurations.
    n_traces: traces per B-scan, equally spaced over the scene's survey line (centred on it).
    trace_spacing: metres between traces; 0 = each scene's spatial Nyquist spacing, a quarter
    wavelength at the highest frequency in its medium (pipelines.scenes.line).
    line_length: the longest survey line (m); a scene's line is (n_traces - 1) x spacing,
    capped here.
    n_samples: time samples per stored trace after anti-aliased resampling to ``time_window``.
    diameter, depth, x_offset: (min, max) ranges sampled for the pipe.
    sand, clay: (min, max) ranges for soil fractions; mv: water-fraction range of the soil.
    media, surfaces, materials, fills: the categories sampled (balanced, stratified).
    cells_per_wavelength: grid resolution at ~2.8 x the centre frequency in the soil.
    air_gap: air above the ground inside the domain (antenna at the surface, in the air).
    margin: extra soil below the pipe and beside the line.
    n_soil_materials: Peplinski materials in a heterogeneous (fractal) soil.
    split: (train, val, test) fractions of scenes; shard_size: scenes per shard file.
    seed: master seed of the sampler.
    """

    family: str = "soil"
    scenes_per_material: int = 100
    # quick: 32 traces at a quarter wavelength (500 MHz) hold the whole hyperbola in 97 % of
    # the in-window B-scans; 250/375/500 MHz keep 300 scenes near 8.5 min on 2 cores
    # (7.1e11 cell updates). 250/400/600 MHz needs 36 traces and 1.1e12 (~14 min). Measured
    # in docs/experiments.md. The smoke and paper presets set their own frequencies and lines.
    frequencies: tuple[float, float, float] = (250e6, 375e6, 500e6)
    n_traces: int = 32
    n_samples: int = 256
    trace_spacing: float = 0.0
    line_length: float = 2.0
    time_window: float = 15e-9
    diameter: tuple[float, float] = (0.03, 0.3)
    depth: tuple[float, float] = (0.1, 0.5)
    x_offset: tuple[float, float] = (-0.15, 0.15)
    sand: tuple[float, float] = (0.1, 0.9)
    clay: tuple[float, float] = (0.05, 0.5)
    mv: tuple[float, float] = (0.001, 0.25)
    media: tuple[str, ...] = ("dry_sand", "wet_sand", "pavement", "heterogeneous")
    surfaces: tuple[str, ...] = ("smooth", "rough", "water", "grass")
    materials: tuple[str, ...] = ("metal", "pvc", "concrete")
    fills: tuple[str, ...] = ("solid", "air", "water")
    cells_per_wavelength: float = 10.0
    air_gap: float = 0.06
    margin: float = 0.1
    n_soil_materials: int = 8
    split: tuple[float, float, float] = (0.7, 0.15, 0.15)
    shard_size: int = 16
    seed: int = 0
    store_dtype: str = "float16"



@dataclass(frozen=True)
class WallConfig:
    """The wall scene family (``generate.family = "wall"``, the ``pgpr`` preset): indoor walls
    at 1.6 GHz that resemble P-GPR's acquisition (pipelines.scenes.walls). Lengths in metres,
    times in seconds, frequencies in Hz; (min, max) ranges are sampled uniformly per scene.

    n_scenes, split, seed, shard_size, store_dtype: as the generate section's.
    frequency: the antenna centre frequency; time_window, n_samples: the stored record (8 ns of
    image plus 0.5 ns the renderer may cut from the start as pre-trigger: 272 samples of
    31.25 ps, so 256 rows cover 8 ns as in P-GPR). cells_per_wavelength: at 2.8 x frequency in
    the slowest wall material. trace_spacing: 0 = a quarter wavelength in that material.
    line_length: survey lines of 0.5-3 m (P-GPR's 95-3,081 columns at ~2 mm). chunk_traces,
    margin: each chunk of traces is simulated on its own domain with that much wall beside it.
    wall_types: "concrete" (reinforced) and/or "brick"; thickness of the structural wall;
    concrete_eps/sigma, brick_eps/sigma; plaster_thickness/eps; tile_probability and
    tile_thickness/eps; mortar_spacing/eps (brick joints); rebar_spacing, rebar_diameter,
    rebar_cover (below the plaster), second_layer_probability, layer_gap; pipe_count_weights
    (relative weights of 0, 1, 2, ... pipes per line); ppr_diameter/eps (water-filled PPR),
    pvc_diameter/eps (air-filled PVC conduit), pipe_depth (surface to the pipe's top);
    antenna_gap (air between the antennas and the wall).
    box_delay_periods, box_above_periods, box_below_periods: the label box of a hyperbola
    (pipelines.scenes.walls.wall_truth), fitted to the median size of P-GPR's train labels.
    """

    n_scenes: int = 96
    split: tuple[float, float, float] = (0.8, 0.2, 0.0)
    seed: int = 0
    shard_size: int = 8
    store_dtype: str = "float16"
    frequency: float = 1.6e9
    time_window: float = 8.5e-9
    n_samples: int = 272
    cells_per_wavelength: float = 10.0
    trace_spacing: float = 0.0
    line_length: tuple[float, float] = (0.5, 3.0)
    chunk_traces: int = 32
    margin: float = 0.25
    wall_types: tuple[str, ...] = ("concrete", "brick")
    thickness: tuple[float, float] = (0.1, 0.24)
    concrete_eps: tuple[float, float] = (5.5, 9.0)
    concrete_sigma: tuple[float, float] = (0.005, 0.04)
    brick_eps: tuple[float, float] = (3.0, 5.5)
    brick_sigma: tuple[float, float] = (0.002, 0.02)
    plaster_thickness: tuple[float, float] = (0.01, 0.03)
    plaster_eps: tuple[float, float] = (2.5, 5.0)
    tile_probability: float = 0.3
    tile_thickness: tuple[float, float] = (0.006, 0.012)
    tile_eps: tuple[float, float] = (5.0, 8.0)
    mortar_spacing: tuple[float, float] = (0.2, 0.6)
    mortar_eps: tuple[float, float] = (5.0, 8.0)
    rebar_spacing: tuple[float, float] = (0.1, 0.3)
    rebar_diameter: tuple[float, float] = (0.006, 0.02)
    rebar_cover: tuple[float, float] = (0.015, 0.05)
    second_layer_probability: float = 0.5
    layer_gap: tuple[float, float] = (0.04, 0.1)
    pipe_count_weights: tuple[float, ...] = (0.2, 0.4, 0.25, 0.15)
    ppr_diameter: tuple[float, float] = (0.02, 0.032)
    ppr_eps: tuple[float, float] = (2.2, 2.6)
    pvc_diameter: tuple[float, float] = (0.016, 0.032)
    pvc_eps: tuple[float, float] = (2.8, 3.4)
    pipe_depth: tuple[float, float] = (0.01, 0.05)
    antenna_gap: tuple[float, float] = (0.002, 0.01)
    box_delay_periods: float = 0.5
    box_above_periods: float = 0.5
    box_below_periods: float = 0.5
