"""Indoor walls at 1.6 GHz: the scene family that resembles P-GPR's acquisition.

A wall scene is one 2-D cross-section through a wall (docs/design.md, "Real B-scans"): air in
front with the antenna pair a few millimetres off the surface, an optional tile layer over a
plaster layer over the structural wall, air behind it. The survey line runs along the wall;
cylinders crossing the section (axis out of the plane) leave hyperbolas:

* ``concrete`` walls (reinforced concrete): rebar, steel (PEC) bars of 6-20 mm at a regular
  spacing, one layer at a cover below the structural surface, optionally a second deeper layer
  with the same spacing and its own lateral phase;
* ``brick`` walls (lightweight blocks): no rebar, mortar joints (thin vertical strips of a
  denser material) at the block length;
* embedded services in either: PPR water pipes (polypropylene, eps_r 2.2-2.6, water-filled,
  wall 15 % of the diameter) and PVC electrical conduits (eps_r 2.8-3.4, air-filled, wall
  1.5-2 mm), zero to several per line, in the plaster or the cover zone.

Units: metres, seconds, S/m. ``x`` of an object is its axis along the line, from the line's
first trace; ``depth`` is from the finished surface (tile or plaster) to the object's top.
The sampler (:func:`sample_walls`) draws everything from :class:`pipelines.config.WallConfig`
ranges with a seed per scene; :func:`wall_models` turns one scene into FDTD models, one per
chunk of traces (:func:`trace_chunks`), each on its own domain that holds the chunk and
``cfg.margin`` of wall beside it (so a line's cost grows with its length, not its square);
:func:`wall_truth` gives every object's hyperbola box as P-GPR labels it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from pipelines.physics.constants import C0
from pipelines.physics.grid import cfl_time_step, iteration_count
from pipelines.physics.model import Box, Cylinder, Material, Model, Receiver, Source, Waveform
from pipelines.scenes.grid import BANDWIDTH_FACTOR, PML_CELLS, tidy_cell

PIPE_KINDS: tuple[str, ...] = ("ppr", "pvc")
#: Label classes, as P-GPR's data.yaml numbers them.
WATER = Material("water", 80.0, 0.05)
TX_RX_OFFSET = 0.04
PPR_WALL_FRACTION = 0.15
MORTAR_WIDTH = 0.012
AIR_BEHIND = 0.04
AIR_CELLS_ABOVE = 4


@dataclass(frozen=True)
class WallObject:
    """One cylinder crossing the section: ``kind`` "rebar" (class steel) or "ppr" / "pvc"
    (class pipe); ``x`` its axis along the line (m from the first trace), ``depth`` from the
    finished surface to its top (m), ``diameter`` (m), ``eps_r`` of a plastic pipe (0 for steel)."""

    kind: str
    x: float
    depth: float
    diameter: float
    eps_r: float = 0.0

    @property
    def label(self) -> int:
        """Index into :data:`pipelines.vocabulary.DETECTOR_CLASSES`."""
        return 0 if self.kind == "rebar" else 1


@dataclass(frozen=True)
class WallSpec:
    """One wall scene (module docstring). Thicknesses in metres, permittivities relative.

    wall: "concrete" or "brick"; thickness of the structural wall; wall_eps, wall_sigma;
    plaster and tile layers on its front (tile_thickness 0: none); mortar_spacing (brick: the
    block length, 0 = no joints) and mortar_eps; antenna_gap: air between the antennas and the
    surface; line_length and trace_spacing of the survey line; objects (rebar first, then pipes).
    """

    scene_id: int
    seed: int
    split: str
    wall: str
    thickness: float
    wall_eps: float
    wall_sigma: float
    plaster_thickness: float
    plaster_eps: float
    tile_thickness: float
    tile_eps: float
    mortar_spacing: float
    mortar_eps: float
    antenna_gap: float
    line_length: float
    trace_spacing: float
    objects: tuple[WallObject, ...]

    @property
    def n_traces(self) -> int:
        return int(round(self.line_length / self.trace_spacing)) + 1

    @property
    def cover(self) -> float:
        """Tile + plaster in front of the structural wall (m)."""
        return self.tile_thickness + self.plaster_thickness


#: The per-scene scalar fields of a :class:`WallSpec` (every field but its objects), as a shard stores them.
SCALAR_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(WallSpec) if f.name != "objects")


def _u(rng: np.random.Generator, r) -> float:
    return float(rng.uniform(r[0], r[1]))


def nyquist_wall_spacing(cfg, eps_max: float) -> float:
    """A quarter wavelength at the centre frequency in the slowest wall material (m)."""
    return C0 / (4.0 * cfg.frequency * math.sqrt(max(eps_max, 1.0)))


def sample_walls(cfg) -> list[WallSpec]:
    """``cfg.n_scenes`` wall scenes from :class:`pipelines.config.WallConfig` ``cfg``: wall types
    alternate (balanced), every factor is drawn from its range with the scene's own seed, and the
    split is train/val/test by scene in ``cfg.split`` proportions (spread over the list)."""
    from pipelines.scenes.sampler import _split_counts, _spread_labels, scene_seed

    labels = _spread_labels(_split_counts(cfg.n_scenes, tuple(cfg.split)))
    splits = ("train", "val", "test")
    out = []
    for k in range(cfg.n_scenes):
        seed = scene_seed(cfg.seed, k)
        rng = np.random.default_rng(seed)
        wall = cfg.wall_types[k % len(cfg.wall_types)]
        if wall == "concrete":
            eps, sigma = _u(rng, cfg.concrete_eps), _u(rng, cfg.concrete_sigma)
        else:
            eps, sigma = _u(rng, cfg.brick_eps), _u(rng, cfg.brick_sigma)
        plaster, plaster_eps = _u(rng, cfg.plaster_thickness), _u(rng, cfg.plaster_eps)
        tile = _u(rng, cfg.tile_thickness) if rng.random() < cfg.tile_probability else 0.0
        tile_eps = _u(rng, cfg.tile_eps)
        mortar = _u(rng, cfg.mortar_spacing) if wall == "brick" else 0.0
        mortar_eps = _u(rng, cfg.mortar_eps)
        length = _u(rng, cfg.line_length)
        eps_max = max(eps, plaster_eps, tile_eps if tile else 0.0, mortar_eps if mortar else 0.0)
        spacing = cfg.trace_spacing if cfg.trace_spacing > 0 else nyquist_wall_spacing(cfg, eps_max)
        n = max(2, int(math.ceil(length / spacing - 1e-9)) + 1)
        spacing = length / (n - 1)
        thickness = _u(rng, cfg.thickness)
        cover = tile + plaster
        objects: list[WallObject] = []
        if wall == "concrete":
            layers = [_u(rng, cfg.rebar_cover)]
            if rng.random() < cfg.second_layer_probability:
                layers.append(layers[0] + _u(rng, cfg.layer_gap))
            pitch, diameter = _u(rng, cfg.rebar_spacing), _u(rng, cfg.rebar_diameter)
            for depth in layers:
                if depth + diameter > thickness - 0.01:
                    continue
                phase = _u(rng, (0.0, pitch))
                for x in np.arange(phase - pitch, length + pitch, pitch):
                    if -cfg.margin / 2 < x < length + cfg.margin / 2:
                        objects.append(WallObject("rebar", float(x), cover + depth, diameter))
        n_pipes = int(rng.choice(len(cfg.pipe_count_weights), p=np.asarray(cfg.pipe_count_weights)
                                 / np.sum(cfg.pipe_count_weights)))
        placed: list[float] = []
        for _ in range(n_pipes):
            kind = PIPE_KINDS[int(rng.integers(len(PIPE_KINDS)))]
            d = _u(rng, cfg.ppr_diameter if kind == "ppr" else cfg.pvc_diameter)
            e = _u(rng, cfg.ppr_eps if kind == "ppr" else cfg.pvc_eps)
            for _try in range(20):
                x = _u(rng, (0.05 * length, 0.95 * length))
                if all(abs(x - p) > 0.12 for p in placed):
                    break
            else:
                continue
            placed.append(x)
            depth = min(_u(rng, cfg.pipe_depth), max(0.005, cover + thickness - d - 0.02))
            objects.append(WallObject(kind, float(x), depth, d, e))
        out.append(WallSpec(scene_id=k, seed=seed, split=splits[labels[k]], wall=wall, thickness=thickness,
                            wall_eps=eps, wall_sigma=sigma, plaster_thickness=plaster, plaster_eps=plaster_eps,
                            tile_thickness=tile, tile_eps=tile_eps, mortar_spacing=mortar, mortar_eps=mortar_eps,
                            antenna_gap=_u(rng, cfg.antenna_gap), line_length=length, trace_spacing=spacing,
                            objects=tuple(objects)))
    return out


# --- grids and models --------------------------------------------------------------------------

@dataclass(frozen=True)
class WallPlan:
    """The grid of a wall scene: cell dx (m), dt (s), iterations, the depth of the domain's
    layers (m), the chunk width (traces) and the domain of one chunk: shape (nx, ny) cells,
    with ``x0`` (m) the line position of the chunk domain's left edge relative to its first
    trace. ``surface_y``: y of the finished surface (m); the antennas sit above it."""

    dx: float
    dt: float
    iterations: int
    chunk_traces: int
    shape: tuple[int, int]
    margin_cells: int
    surface_y: float
    antenna_y: float
    tx_rx_cells: int

    @property
    def cells(self) -> int:
        return self.shape[0] * self.shape[1]


def wall_cell(spec: WallSpec, cfg) -> float:
    """Cell size (m): ``cfg.cells_per_wavelength`` cells per wavelength at 2.8 x the frequency
    in the slowest wall material (water inside PPR pipes excepted, as soil scenes' fills)."""
    eps = max(spec.wall_eps, spec.plaster_eps, spec.tile_eps if spec.tile_thickness else 0.0,
              spec.mortar_eps if spec.mortar_spacing else 0.0,
              max([o.eps_r for o in spec.objects] + [1.0]))
    lam = C0 / (BANDWIDTH_FACTOR * cfg.frequency * math.sqrt(eps))
    return tidy_cell(lam / cfg.cells_per_wavelength)


def wall_plan(spec: WallSpec, cfg) -> WallPlan:
    """The grid shared by every chunk of the scene."""
    dx = wall_cell(spec, cfg)
    chunk = min(cfg.chunk_traces, spec.n_traces)
    margin_cells = int(math.ceil(cfg.margin / dx))
    span_cells = int(math.ceil((chunk - 1) * spec.trace_spacing / dx)) + 2 * margin_cells + 2
    nx = 2 * PML_CELLS + span_cells
    depth = spec.cover + spec.thickness + AIR_BEHIND
    gap_cells = max(1, int(round(spec.antenna_gap / dx)))
    ny = 2 * PML_CELLS + int(math.ceil(depth / dx)) + gap_cells + AIR_CELLS_ABOVE
    surface_y = (PML_CELLS + int(math.ceil(depth / dx))) * dx
    dt = cfl_time_step(dx, dx)
    return WallPlan(dx=dx, dt=dt, iterations=iteration_count(cfg.time_window, dt), chunk_traces=chunk,
                    shape=(nx, ny), margin_cells=margin_cells, surface_y=surface_y,
                    antenna_y=surface_y + gap_cells * dx, tx_rx_cells=max(1, round(TX_RX_OFFSET / dx)))


def trace_chunks(spec: WallSpec, plan: WallPlan) -> list[tuple[int, int]]:
    """[first, last) trace ranges of the chunks: ``plan.chunk_traces`` each, the last one
    shifted back to end at the last trace (so every chunk has the same grid)."""
    n, k = spec.n_traces, plan.chunk_traces
    starts = list(range(0, max(n - k, 0) + 1, k))
    if starts[-1] + k < n:
        starts.append(n - k)
    return [(s, s + k) for s in starts]


def _materials(spec: WallSpec) -> dict[str, Material]:
    mats = {"wall": Material("wall", spec.wall_eps, spec.wall_sigma),
            "plaster": Material("plaster", spec.plaster_eps, 0.005),
            "tile": Material("tile", spec.tile_eps, 0.002),
            "mortar": Material("mortar", spec.mortar_eps, 0.02),
            WATER.name: WATER}
    for i, o in enumerate(spec.objects):
        if o.kind != "rebar":
            mats[f"{o.kind}_{i}"] = Material(f"{o.kind}_{i}", o.eps_r, 0.0)
    return mats


def wall_models(spec: WallSpec, cfg) -> tuple[WallPlan, list[tuple[int, int]], list[Model]]:
    """The scene's plan, its trace chunks and one FDTD model per chunk (simulate each with
    ``plan.chunk_traces`` traces). Geometry in each chunk's domain coordinates; objects whose
    disc reaches into the domain are painted."""
    plan = wall_plan(spec, cfg)
    chunks = trace_chunks(spec, plan)
    d = plan.dx
    nx, ny = plan.shape
    lx, ly = nx * d, ny * d
    back_y = PML_CELLS * d + AIR_BEHIND
    wall_top = back_y + spec.thickness
    models = []
    for first, last in chunks:
        # the first trace's midpoint sits margin_cells + 1 cells right of the PML
        x_first = (PML_CELLS + plan.margin_cells + 1) * d
        line_of = x_first - first * spec.trace_spacing  # domain x of line position 0
        m = Model(domain=(lx, ly), cell=(d, d), time_window=cfg.time_window,
                  title=f"wall scene {spec.scene_id} ({spec.wall}), traces {first}-{last - 1}",
                  pml_cells=PML_CELLS)
        m.materials.update(_materials(spec))
        m.geometry.append(Box(0.0, 0.0, lx, wall_top, "wall"))
        m.geometry.append(Box(0.0, 0.0, lx, back_y, "free_space"))
        if spec.mortar_spacing > 0:
            phase = (spec.seed % 997) / 997.0 * spec.mortar_spacing
            for xm in np.arange(phase - spec.mortar_spacing, spec.line_length + spec.mortar_spacing,
                                spec.mortar_spacing):
                xd = line_of + xm
                if -MORTAR_WIDTH < xd < lx + MORTAR_WIDTH:
                    m.geometry.append(Box(max(0.0, xd - MORTAR_WIDTH / 2), back_y, min(lx, xd + MORTAR_WIDTH / 2),
                                          wall_top, "mortar"))
        m.geometry.append(Box(0.0, wall_top, lx, wall_top + spec.plaster_thickness, "plaster"))
        if spec.tile_thickness > 0:
            m.geometry.append(Box(0.0, wall_top + spec.plaster_thickness, lx, plan.surface_y, "tile"))
        for i, o in enumerate(spec.objects):
            cx = line_of + o.x
            r = o.diameter / 2
            if not (-r < cx < lx + r):
                continue
            cy = plan.surface_y - o.depth - r
            if o.kind == "rebar":
                m.geometry.append(Cylinder(cx, cy, r, "pec"))
            else:
                m.geometry.append(Cylinder(cx, cy, r, f"{o.kind}_{i}"))
                wall_t = PPR_WALL_FRACTION * o.diameter if o.kind == "ppr" else min(0.002, 0.1 * o.diameter)
                inner = r - max(wall_t, d)
                if inner >= d:
                    m.geometry.append(Cylinder(cx, cy, inner, WATER.name if o.kind == "ppr" else "free_space"))
        m.waveforms["ricker"] = Waveform("ricker", 1.0, float(cfg.frequency), "ricker")
        off = plan.tx_rx_cells * d
        tx = x_first - off / 2
        tx = (math.floor(tx / d) + 0.25) * d  # off the node midpoint, so tx and rx snap alike
        m.sources.append(Source(tx, plan.antenna_y, "ricker"))
        m.receivers.append(Receiver(tx + off, plan.antenna_y))
        m.src_step = m.rx_step = (spec.trace_spacing, 0.0)
        models.append(m)
    return plan, chunks, models


# --- ground truth -------------------------------------------------------------------------------

@dataclass(frozen=True)
class WallTruth:
    """One object's hyperbola: label (0 steel, 1 pipe), apex position x (m along the line)
    and time (s, wavelet peak included), and its box: x0, x1 (m along the line, clipped to
    it) and t0, t1 (s, clipped to the record)."""

    label: int
    x: float
    apex_time: float
    x0: float
    x1: float
    t0: float
    t1: float


def _one_way_time(spec: WallSpec, depth: float) -> float:
    """Vertical one-way time (s) from the antennas down to ``depth`` below the surface."""
    t = spec.antenna_gap / C0
    left = depth
    for thick, eps in ((spec.tile_thickness, spec.tile_eps), (spec.plaster_thickness, spec.plaster_eps),
                       (math.inf, spec.wall_eps)):
        part = min(left, thick)
        t += part * math.sqrt(eps) / C0
        left -= part
        if left <= 0:
            break
    return t


def wall_truth(spec: WallSpec, cfg) -> list[WallTruth]:
    """Every object's hyperbola box as P-GPR labels it ("the vertex and both endpoints of each
    hyperbolic echo, as tightly as possible"): straight rays at the effective velocity above the
    object's top; laterally out to where the echo is ``cfg.box_delay_periods`` periods late
    (and inside the record and the line); in time from ``cfg.box_above_periods`` periods
    before the apex to ``cfg.box_below_periods`` after the latest edge. Objects whose apex lies
    outside the line or after the record are left out (they leave no labelled hyperbola)."""
    f = cfg.frequency
    period = 1.0 / f
    t_w = math.sqrt(2.0) / f
    out = []
    for o in spec.objects:
        if not 0.0 <= o.x <= spec.line_length:
            continue
        h = spec.antenna_gap + o.depth
        tau = _one_way_time(spec, o.depth)
        v = h / tau
        r = o.diameter / 2

        def t_of(u: float) -> float:
            return t_w + 2.0 * (math.sqrt((h + r) ** 2 + u * u) - r) / v

        t_apex = t_of(0.0)
        if t_apex >= cfg.time_window:
            continue
        target = min(t_apex + cfg.box_delay_periods * period, cfg.time_window)
        reach = math.sqrt(max((v * (target - t_w) / 2.0 + r) ** 2 - (h + r) ** 2, 0.0))
        x0, x1 = max(o.x - reach, 0.0), min(o.x + reach, spec.line_length)
        t_edge = max(t_of(o.x - x0), t_of(x1 - o.x))
        out.append(WallTruth(o.label, o.x, t_apex, x0, x1, max(t_apex - cfg.box_above_periods * period, 0.0),
                             min(t_edge + cfg.box_below_periods * period, cfg.time_window)))
    return out


__all__ = ["SCALAR_FIELDS", "WallObject", "WallPlan", "WallSpec", "WallTruth", "sample_walls", "trace_chunks",
           "wall_models", "wall_plan", "wall_truth"]
