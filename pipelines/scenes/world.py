"""The world a scene is drawn from (``generate.scenes``, :mod:`pipelines.config.world`) as the
scene modules read it: which world, the ranges that bound the domain, and a utilities pipe's
factors drawn from the world's distributions (docs/design.md section 4).

The paper world is the ``[generate]`` ranges themselves. The utilities world's crown depth and
soil ranges live in ``generate.scenes``; :func:`ranges_config` puts them (and the span of its
materials' outer diameters) in the ``[generate]`` range fields, so that the sampler's checks
and the grid plan's soil depth read one place whatever the world. Lengths in metres, sigma in
S/m.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipelines.config import GenerateConfig, ScenesConfig
from pipelines.config.world import concrete_wall
from pipelines.scenes.utility_pipes import cage_bars

#: Range fields of ``[generate]`` that the utilities world replaces with its own.
WORLD_RANGES: tuple[str, ...] = ("depth", "sand", "clay", "mv")
#: Latin hypercube columns a utilities pipe draws (:func:`draw_pipe`): outer diameter, wall,
#: eps_wall, sigma_wall, fill level, cage.
PIPE_DRAWS = 6


def is_utilities(cfg: GenerateConfig) -> bool:
    """Whether ``cfg``'s scenes come from the utilities world."""
    return cfg.scenes.utilities


def diameter_band(world: ScenesConfig, material: str) -> tuple[float, float]:
    """The outer-diameter band (m) a utilities pipe of ``material`` is drawn from: metal its
    own, PVC and concrete the one band they share."""
    return world.metal_diameter if material == "metal" else world.shared_diameter


def ranges_config(cfg: GenerateConfig) -> GenerateConfig:
    """``cfg`` with its world's ranges in the ``[generate]`` range fields: ``cfg`` itself for
    the paper world; for the utilities world depth, sand, clay and mv from ``cfg.scenes`` and
    diameter the span of its materials' bands."""
    if not is_utilities(cfg):
        return cfg
    w = cfg.scenes
    bands = [diameter_band(w, m) for m in cfg.materials] or [w.shared_diameter]
    return replace(cfg, diameter=(min(b[0] for b in bands), max(b[1] for b in bands)),
                   **{name: getattr(w, name) for name in WORLD_RANGES})


def stored_ranges(generate: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """(crown depth, outer diameter) ranges (m) of a dataset from its stored ``generate``
    config (a manifest's dict): the ``[generate]`` fields in the paper world, the world's own
    (:func:`ranges_config`'s) in the utilities world. Datasets from before the ``scenes``
    table are the paper world."""
    w = generate.get("scenes") or {}
    if w.get("materials") != "utilities":
        return tuple(generate["depth"]), tuple(generate["diameter"])
    bands = [tuple(w["metal_diameter"] if m == "metal" else w["shared_diameter"]) for m in generate["materials"]]
    return tuple(w["depth"]), (min(b[0] for b in bands), max(b[1] for b in bands))


def pinned(cfg: GenerateConfig, **ranges: tuple[float, float]) -> GenerateConfig:
    """``cfg`` with the range fields ``ranges`` (depth, diameter, sand, clay: (min, max) each)
    set in whichever place its world reads them: ``[generate]`` in the paper world, the
    ``scenes`` table in the utilities world (a diameter there is every material's band)."""
    if not is_utilities(cfg):
        return replace(cfg, **ranges)
    world = dict(ranges)
    if "diameter" in world:
        d = world.pop("diameter")
        world.update(metal_diameter=d, shared_diameter=d)
    return replace(cfg, scenes=replace(cfg.scenes, **world))


def wall_eps_max(cfg: GenerateConfig) -> list[float]:
    """The largest wall eps_r of each configured non-metal material of the utilities world
    (the grid resolves them whichever pipe a scene holds)."""
    w = cfg.scenes
    top = {"pvc": w.pvc_eps[1], "concrete": w.concrete_eps[1]}
    return [top[m] for m in cfg.materials if m in top]


def _lerp(r: tuple[float, float], u: float) -> float:
    return float(r[0] + (r[1] - r[0]) * u)


def draw_pipe(world: ScenesConfig, material: str, fill: str, u: np.ndarray) -> dict:
    """The pipe factors of one utilities scene (SceneSpec fields: diameter, wall, eps_wall,
    sigma_wall, fill_level, cage_bars) from ``u``, its :data:`PIPE_DRAWS` uniform draws in
    [0, 1) (Latin hypercube strata: the cage is on for the lowest ``cage_probability`` of
    them, so its share is exact)."""
    d = _lerp(diameter_band(world, material), u[0])
    out = dict(diameter=d, wall=0.0, eps_wall=0.0, sigma_wall=0.0,
               fill_level=_lerp(world.partial_level, u[4]) if fill == "partial" else 0.0, cage_bars=0)
    if material == "pvc":
        out.update(wall=_lerp(world.pvc_wall_fraction, u[1]) * d, eps_wall=_lerp(world.pvc_eps, u[2]),
                   sigma_wall=_lerp(world.pvc_sigma, u[3]))
    elif material == "concrete":
        s = world.concrete_wall_spread
        wall = concrete_wall(d) * _lerp((1.0 - s, 1.0 + s), u[1])
        out.update(wall=wall, eps_wall=_lerp(world.concrete_eps, u[2]), sigma_wall=_lerp(world.concrete_sigma, u[3]),
                   cage_bars=cage_bars(d - wall, world.cage_spacing) if u[5] < world.cage_probability else 0)
    return out
