"""Controlled-factor test datasets for the paper's Figs. 7 and 8 (docs/design.md section 9).

A sweep point pins one scene factor (clay or sand fraction, pipe diameter or burial depth) and,
for Fig. 8, the medium. Each point becomes its own small dataset: the run's generate config
with the factor's range collapsed to the value, every scene in the test split, and its own
seed, so the generate stage makes (and caches) it like any dataset. Pure functions: configs
in, configs out.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from pipelines.config import ConfigError, EvaluateConfig, GenerateConfig
from pipelines.scenes.world import pinned, ranges_config

__all__ = ["SweepPoint", "sweep_points", "sweep_generate_config", "FACTORS"]

#: factor -> (figure, axis label, unit)
FACTORS: dict[str, tuple[str, str, str]] = {
    "clay": ("fig7", "clay fraction", ""),
    "sand": ("fig7", "sand fraction", ""),
    "diameter": ("fig8", "pipe diameter", "m"),
    "depth": ("fig8", "burial depth (top of pipe)", "m"),
}

_MIN_FRACTION = 0.05


@dataclass(frozen=True)
class SweepPoint:
    """One controlled test condition: ``factor`` pinned to ``value`` in ``medium``."""

    factor: str
    value: float
    medium: str

    @property
    def name(self) -> str:
        """Directory name of the point's dataset, e.g. ``clay-0.30-heterogeneous``."""
        return f"{self.factor}-{self.value:.3f}-{self.medium}"


def sweep_points(ecfg: EvaluateConfig) -> list[SweepPoint]:
    """Every sweep point of ``ecfg``: Fig. 7's fractions in heterogeneous soil, then Fig. 8's
    diameters and depths in each of ``sweep_media``."""
    points = [SweepPoint("clay", float(v), "heterogeneous") for v in ecfg.clay_values]
    points += [SweepPoint("sand", float(v), "heterogeneous") for v in ecfg.sand_values]
    for factor, values in (("diameter", ecfg.diameter_values), ("depth", ecfg.depth_values)):
        points += [SweepPoint(factor, float(v), m) for m in ecfg.sweep_media for v in values]
    return points


def _fraction(value: float, name: str) -> float:
    if not 0.0 < value < 1.0:
        raise ConfigError(f"evaluate.{name}_values: fractions must lie in (0, 1) (got {value:g})")
    return value


def sweep_generate_config(base: GenerateConfig, point: SweepPoint, ecfg: EvaluateConfig,
                          index: int = 0) -> GenerateConfig:
    """The generate config of one sweep point's dataset (module doc).

    base: the run's generate config (frequencies, grid, line, time window, clutter kept).
    index: the point's position in :func:`sweep_points` (seeds its scenes apart from the
    others' and from the run's own dataset).
    """
    if point.factor not in FACTORS:
        raise ConfigError(f"unknown sweep factor '{point.factor}' (known: {', '.join(FACTORS)})")
    d, z = float(ecfg.sweep_diameter), float(ecfg.sweep_depth)
    fields = dict(scenes_per_material=int(ecfg.sweep_scenes_per_material), media=(point.medium,),
                  split=(0.0, 0.0, 1.0), seed=int(ecfg.seed) * 100_003 + 1_000 + index,
                  shard_size=max(1, min(base.shard_size, 16)))
    ranges = dict(diameter=(d, d), depth=(z, z))
    v = float(point.value)
    clay_top = ranges_config(base).clay[1]
    if point.factor == "clay":
        _fraction(v, "clay")
        ranges.update(clay=(v, v), sand=(_MIN_FRACTION, max(_MIN_FRACTION, 1.0 - v - _MIN_FRACTION)))
    elif point.factor == "sand":
        _fraction(v, "sand")
        ranges.update(sand=(v, v), clay=(_MIN_FRACTION, max(_MIN_FRACTION, min(clay_top, 1.0 - v))))
    elif point.factor == "diameter":
        if not v > 0:
            raise ConfigError(f"evaluate.diameter_values must be > 0 m (got {v:g})")
        ranges.update(diameter=(v, v))
    else:
        ranges.update(depth=(v, v))
    cfg = pinned(replace(base, **fields), **ranges)
    # Pipes wider than the dataset's allow must still fit the domain beside each scene's line
    # (its length depends on the soil, pipelines.scenes.line): sample with room to spare first.
    reach = max(abs(cfg.x_offset[0]), abs(cfg.x_offset[1])) + ranges_config(cfg).diameter[1] / 2.0
    from pipelines.scenes import sample_scenes

    shortest = min(s.line_length for s in sample_scenes(replace(cfg, margin=reach, line_length=max(cfg.line_length,
                                                                                                   2 * reach))))
    if reach > min(shortest, cfg.line_length) / 2.0 + cfg.margin:
        cfg = replace(cfg, margin=reach - min(shortest, cfg.line_length) / 2.0 + 0.02)
    return cfg
