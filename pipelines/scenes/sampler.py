"""The scene sampler: a balanced, stratified, reproducible list of scenes from a config.

``sample_scenes(cfg)`` returns exactly ``len(cfg.materials) * cfg.scenes_per_material``
scenes, ``scene_id`` 0.. in material-major order (material k owns ids
k spm .. (k+1) spm - 1). For each material independently:

* categorical factors: the full cross product media x surfaces x fills is repeated as often
  as it fits (shuffled), and the remainder is a subset picked greedily so that each factor's
  counts differ by at most one where possible: every combination appears floor or ceil
  times, and every medium, surface and fill as evenly as possible;
* continuous factors by Latin hypercube sampling (one stratum per scene and factor):
  diameter, depth, x_offset, sand uniform within their configured ranges; clay uniform in
  [clay_lo, min(clay_hi, 1 - sand)] (a soil's sand + clay cannot exceed 1); the water
  fraction: dry_sand, wet_sand and pavement get a point range (mv_lo == mv_hi) uniform within
  the medium's band of the configured mv range
  (:data:`pipelines.scenes.media.MOISTURE_BANDS`); heterogeneous gets a window half as wide
  as the configured range, placed uniformly within it (its fractal bins span the window);
* the train/val/test split: exactly round-to-nearest (largest remainder) fractions of
  ``cfg.split`` per material, spread evenly over the scenes sorted by (medium, surface)
  so that each stratum is split in proportion too.

The utilities world (``cfg.scenes.materials == "utilities"``, :mod:`pipelines.scenes.world`)
is sampled the same way from its own stream (:data:`UTILITIES_STREAM`): fills from
``cfg.scenes.fills``, depth and the soil from ``cfg.scenes``'s ranges, and six more Latin
hypercube columns per scene for its pipe (outer diameter from its material's band, PVC and
concrete sharing one; wall, wall eps_r and sigma, a partial fill's level, a concrete pipe's cage).

Each scene's ``seed`` is ``SeedSequence([cfg.seed, scene_id]).generate_state(1)[0]``.
The same config always gives the same list. ``validate_config`` raises
:class:`pipelines.config.ConfigError` naming the field of an impossible config.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np

from pipelines.config import ConfigError, GenerateConfig
from pipelines.physics.constants import C0
from pipelines.physics.peplinski import peplinski_at
from pipelines.scenes.line import line_length_of
from pipelines.scenes.media import BULK_DENSITY, HETEROGENEOUS_WINDOW, MOISTURE_BANDS, SAND_DENSITY
from pipelines.scenes.spec import MEDIA, SPLITS, SURFACES, SceneSpec
from pipelines.scenes.world import PIPE_DRAWS, WORLD_RANGES, draw_pipe, is_utilities, ranges_config
from pipelines.vocabulary import FILLS, MATERIALS, UTILITY_FILLS
from pipelines.scenes.surfaces import ROUGH_PEAK_TO_PEAK

RANGE_FIELDS = ("diameter", "depth", "x_offset", "sand", "clay", "mv")
_CATEGORIES = {"media": MEDIA, "surfaces": SURFACES, "materials": MATERIALS, "fills": FILLS}
#: The last word of the utilities world's sampler seeds (the paper world's is 0x5CE7E).
UTILITIES_STREAM = 0x07111


def _err(name: str, message: str) -> ConfigError:
    return ConfigError(f"generate.{name}: {message}")


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def validate_config(cfg: GenerateConfig) -> None:
    """Raise ConfigError naming the first field of ``cfg`` that makes sampling impossible; in
    the utilities world its ranges are checked where the paper's are (its fills against
    :data:`~pipelines.vocabulary.UTILITY_FILLS`), an error naming the ``scenes`` field."""
    if not is_utilities(cfg):
        return _validate(cfg)
    for v in cfg.scenes.fills:
        if v not in UTILITY_FILLS:
            raise ConfigError(f"scenes.fills: unknown name '{v}' (known: {', '.join(UTILITY_FILLS)})")
    try:
        _validate(ranges_config(cfg))
    except ConfigError as exc:
        head, _, rest = str(exc).partition(":")
        if head.removeprefix("generate.") in WORLD_RANGES:
            raise ConfigError(f"scenes.{head.removeprefix('generate.')}:{rest}") from None
        raise


def _validate(cfg: GenerateConfig) -> None:
    if int(cfg.scenes_per_material) != cfg.scenes_per_material or cfg.scenes_per_material < 1:
        raise _err("scenes_per_material", f"must be an integer >= 1 (got {cfg.scenes_per_material})")
    for name in RANGE_FIELDS:
        r = getattr(cfg, name)
        if len(r) != 2 or not all(_finite(v) for v in r):
            raise _err(name, f"must be two finite numbers (min, max) (got {r!r})")
        if r[0] > r[1]:
            raise _err(name, f"min {r[0]:g} is greater than max {r[1]:g}")
    if cfg.diameter[0] <= 0:
        raise _err("diameter", f"diameters must be > 0 m (got min {cfg.diameter[0]:g})")
    if cfg.depth[0] <= ROUGH_PEAK_TO_PEAK[1]:
        raise _err("depth", f"the pipe's top must lie more than {ROUGH_PEAK_TO_PEAK[1]:g} m deep "
                            f"(below the deepest rough-surface trough) (got min {cfg.depth[0]:g})")
    for name in ("sand", "clay"):
        lo, hi = getattr(cfg, name)
        if lo < 0 or hi > 1:
            raise _err(name, f"fractions must lie in [0, 1] (got {lo:g}, {hi:g})")
    if cfg.sand[1] + cfg.clay[0] > 1:
        raise _err("clay", f"min clay {cfg.clay[0]:g} + max sand {cfg.sand[1]:g} exceeds 1")
    if cfg.mv[0] < 0 or cfg.mv[1] <= 0 or cfg.mv[1] >= 1:
        raise _err("mv", f"water fractions must satisfy 0 <= min, 0 < max < 1 (got {cfg.mv!r})")
    for name, known in _CATEGORIES.items():
        values = getattr(cfg, name)
        if not values:
            raise _err(name, "must name at least one")
        for v in values:
            if v not in known:
                raise _err(name, f"unknown name '{v}' (known: {', '.join(known)})")
        if len(set(values)) != len(values):
            raise _err(name, f"names repeat ({', '.join(values)})")
    if not cfg.frequencies or not all(_finite(f) and f > 0 for f in cfg.frequencies):
        raise _err("frequencies", f"must be positive numbers of Hz (got {cfg.frequencies!r})")
    if not (_finite(cfg.trace_spacing) and cfg.trace_spacing >= 0):
        raise _err("trace_spacing", f"must be >= 0 m (0 = a quarter wavelength in each scene's soil) "
                                    f"(got {cfg.trace_spacing!r})")
    for name in ("line_length", "time_window", "cells_per_wavelength", "air_gap"):
        v = getattr(cfg, name)
        if not (_finite(v) and v > 0):
            raise _err(name, f"must be > 0 (got {v!r})")
    if not (_finite(cfg.margin) and cfg.margin >= 0):
        raise _err("margin", f"must be >= 0 m (got {cfg.margin!r})")
    if int(cfg.n_traces) != cfg.n_traces or cfg.n_traces < 2:
        raise _err("n_traces", f"must be an integer >= 2 (got {cfg.n_traces})")
    if int(cfg.n_samples) != cfg.n_samples or cfg.n_samples < 2:
        raise _err("n_samples", f"must be an integer >= 2 (got {cfg.n_samples})")
    if "heterogeneous" in cfg.media and cfg.n_soil_materials < 2:
        raise _err("n_soil_materials", f"a fractal soil needs at least 2 materials (got {cfg.n_soil_materials})")
    if len(cfg.split) != 3 or not all(_finite(v) and v >= 0 for v in cfg.split):
        raise _err("split", f"must be three fractions >= 0 (train, val, test) (got {cfg.split!r})")
    if abs(sum(cfg.split) - 1.0) > 1e-6:
        raise _err("split", f"fractions must sum to 1 (got {sum(cfg.split):g})")
    _check_window(cfg)
    half = cfg.line_length / 2.0 + cfg.margin
    reach = max(abs(cfg.x_offset[0]), abs(cfg.x_offset[1])) + cfg.diameter[1] / 2.0
    if reach > half:
        raise _err("x_offset", f"a pipe at x_offset {max(map(abs, cfg.x_offset)):g} m with diameter "
                               f"{cfg.diameter[1]:g} m reaches beyond the domain (line_length / 2 + "
                               f"margin = {half:g} m)")
    # The deepest pipe's echo must fit in the time window in the driest, fastest soil.
    mv_dry = max(cfg.mv[0], 1e-6)
    eps_inf, delta, _ = peplinski_at(cfg.sand[0], cfg.clay[0], BULK_DENSITY, SAND_DENSITY, mv_dry)
    v = C0 / math.sqrt(eps_inf + delta)
    t = 2.0 * cfg.depth[1] / v + math.sqrt(2.0) / max(cfg.frequencies)
    if t > cfg.time_window:
        raise _err("depth", f"a pipe {cfg.depth[1]:g} m deep echoes at {t * 1e9:.3g} ns even in the "
                            f"driest soil, after the time window of {cfg.time_window * 1e9:.3g} ns: "
                            "the domain could never show it (raise time_window or lower depth)")


def _check_window(cfg: GenerateConfig) -> None:
    """Under ``window_rule = "pipe"`` the exact part of the simulated window (before its taper)
    must hold the ground-truth box: 3 periods after the far-side echo (2 + 1, pipelines.scenes.truth)."""
    from pipelines.scenes.truth import BOX_DELAY_PERIODS, BOX_MARGIN_PERIODS

    need = BOX_DELAY_PERIODS + BOX_MARGIN_PERIODS
    if cfg.window_rule == "pipe" and cfg.window_periods - cfg.window_taper_periods < need:
        raise _err("window_periods", f"{cfg.window_periods:g} periods minus the {cfg.window_taper_periods:g} of "
                                     f"the taper leave less than the {need:g} periods the ground-truth box "
                                     "may reach after the apex")


def _lhs(rng: np.random.Generator, n: int, dims: int) -> np.ndarray:
    """Latin hypercube sample in [0, 1): shape (n, dims), one point per stratum and column."""
    u = (rng.random((n, dims)) + np.arange(n)[:, None]) / n
    for k in range(dims):
        u[:, k] = u[rng.permutation(n), k]
    return u


def _balanced_combos(rng: np.random.Generator, n: int, levels: list[tuple[str, ...]]) -> list[tuple]:
    """n combinations of the factor levels: full repeats of the cross product, then a
    greedy, marginally balanced remainder; shuffled."""
    full = list(itertools.product(*levels))
    reps, rest = divmod(n, len(full))
    out = [c for _ in range(reps) for c in full]
    counts = [dict.fromkeys(lv, 0) for lv in levels]
    pool = [full[i] for i in rng.permutation(len(full))]
    for _ in range(rest):
        best = min(range(len(pool)), key=lambda i: sum(counts[f][pool[i][f]] ** 2 for f in range(len(levels))))
        c = pool.pop(best)
        for f, v in enumerate(c):
            counts[f][v] += 1
        out.append(c)
    return [out[i] for i in rng.permutation(len(out))]


def _split_counts(n: int, fractions: tuple[float, ...]) -> list[int]:
    """Largest-remainder integer counts summing to n."""
    raw = [f * n for f in fractions]
    counts = [int(math.floor(r)) for r in raw]
    order = sorted(range(len(raw)), key=lambda k: (counts[k] - raw[k], k))
    for k in order[: n - sum(counts)]:
        counts[k] += 1
    return counts


def _spread_labels(counts: list[int]) -> list[int]:
    """Labels 0..K-1 with the given counts, interleaved evenly (each at (i + 1/2) / c_k)."""
    keyed = [((i + 0.5) / c, k) for k, c in enumerate(counts) for i in range(c)]
    return [k for _, k in sorted(keyed)]


def scene_seed(master: int, scene_id: int) -> int:
    """The seed of scene ``scene_id`` under master seed ``master`` (uint32)."""
    return int(np.random.SeedSequence([int(master), int(scene_id)]).generate_state(1)[0])


def _lerp(r, x) -> float:
    return float(r[0] + (r[1] - r[0]) * x)


def _rows(cfg: GenerateConfig, material: str, combos: list[tuple], u: np.ndarray) -> list[dict]:
    """The factors of one material's scenes from their categorical combinations and uniform
    draws ``u`` (n, 6 + the utilities' :data:`~pipelines.scenes.world.PIPE_DRAWS`); ``cfg``
    holds the world's ranges (:func:`~pipelines.scenes.world.ranges_config`)."""
    mv0, mv1 = cfg.mv
    rows = []
    for k in range(len(combos)):
        medium, surface, fill = combos[k]
        sand = _lerp(cfg.sand, u[k, 3])
        clay = _lerp((cfg.clay[0], min(cfg.clay[1], 1.0 - sand)), u[k, 4])
        if medium == "heterogeneous":
            width = HETEROGENEOUS_WINDOW * (mv1 - mv0)
            mv_lo = _lerp((mv0, mv1 - width), u[k, 5])
            mv_hi = mv_lo + width
        else:
            band = MOISTURE_BANDS[medium]
            mv_lo = mv_hi = _lerp((mv0 + band[0] * (mv1 - mv0), mv0 + band[1] * (mv1 - mv0)), u[k, 5])
            mv_lo = mv_hi = max(mv_lo, 1e-4)
        rows.append(dict(material=material, fill=fill, diameter=_lerp(cfg.diameter, u[k, 0]),
                         depth=_lerp(cfg.depth, u[k, 1]), x_offset=_lerp(cfg.x_offset, u[k, 2]),
                         medium=medium, sand=sand, clay=clay, mv_lo=mv_lo, mv_hi=mv_hi,
                         surface=surface))
        if is_utilities(cfg):
            rows[-1].update(draw_pipe(cfg.scenes, material, fill, u[k, 6:]))
    return rows


def sample_scenes(cfg: GenerateConfig) -> list[SceneSpec]:
    """All scenes of the dataset (see the module docstring); validates ``cfg`` first."""
    validate_config(cfg)
    spm = int(cfg.scenes_per_material)
    out: list[SceneSpec] = []
    utilities = is_utilities(cfg)
    fills = cfg.scenes.fills if utilities else cfg.fills
    for mi, material in enumerate(cfg.materials):
        rng = np.random.default_rng(np.random.SeedSequence([int(cfg.seed), mi, UTILITIES_STREAM if utilities
                                                            else 0x5CE7E]))
        combos = _balanced_combos(rng, spm, [tuple(cfg.media), tuple(cfg.surfaces), tuple(fills)])
        u = _lhs(rng, spm, 6 + (PIPE_DRAWS if utilities else 0))
        rows = _rows(ranges_config(cfg), material, combos, u)
        # Splits: exact proportions, spread evenly over the scenes sorted by stratum.
        order = sorted(range(spm), key=lambda k: (cfg.media.index(rows[k]["medium"]),
                                                  cfg.surfaces.index(rows[k]["surface"]),
                                                  rng.random()))
        labels = _spread_labels(_split_counts(spm, tuple(cfg.split)))
        split_of = {k: SPLITS[labels[pos]] for pos, k in enumerate(order)}
        for k, row in enumerate(rows):
            scene_id = mi * spm + k
            spec = SceneSpec(scene_id=scene_id, seed=scene_seed(cfg.seed, scene_id), split=split_of[k],
                             line_length=float(cfg.line_length), **row)
            spec = replace(spec, line_length=line_length_of(spec, cfg))
            _check_pipe_inside(spec, cfg)
            out.append(spec)
    return out


def _check_pipe_inside(spec: SceneSpec, cfg: GenerateConfig) -> None:
    half = spec.line_length / 2.0 + cfg.margin
    if abs(spec.x_offset) + spec.diameter / 2.0 > half:
        raise _err("x_offset", f"scene {spec.scene_id}: a pipe at x_offset {spec.x_offset:g} m with diameter "
                               f"{spec.diameter:g} m reaches beyond the domain (its line of {spec.line_length:g} m "
                               f"/ 2 + margin = {half:g} m); lower x_offset or raise margin")
