"""Typed configurations and presets (smoke, quick, paper) of the pipeline's stages.

Every field can be overridden from the command line (``--set generate.n_traces=32``) or a
TOML file; :func:`apply_overrides` does that with type checks and names a bad field.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A preset, field or value that does not exist or is impossible; names it."""


@dataclass(frozen=True)
class GenerateConfig:
    """The dataset stage (DESIGN section 4). Lengths in metres, frequencies in Hz, times in s.

    scenes_per_material: scenes per pipe material (each simulated at every frequency).
    frequencies: Ricker centre frequencies (low, mid, high) of the antenna configurations.
    n_traces: traces per B-scan, equally spaced over ``line_length`` centred on the scene.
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

    scenes_per_material: int = 100
    # quick: 250/400/600 MHz keeps 300 scenes x 3 frequencies near 7 min of engine time on
    # 2 cores (~1.4 s a scene at ~1.2 Gcells/s on Debye soils); 300/500/800 MHz would take
    # ~16 min (cost grows as f^3). The smoke and paper presets set their own frequencies.
    frequencies: tuple[float, float, float] = (250e6, 400e6, 600e6)
    n_traces: int = 24
    n_samples: int = 256
    line_length: float = 0.8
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
class RoiConfig:
    """The build-roi stage: the grid searched to calibrate the detector on the training split.

    alphas: Renyi entropy orders tried; smooth_samples / smooth_traces: entropy-curve smoothing
    windows tried; gains: time-varying gain kinds tried ("none", "exp", "power");
    max_train_bscans: cap on training B-scans used for calibration (0 = all); seed.
    """

    alphas: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0)
    smooth_samples: tuple[int, ...] = (5, 9, 15)
    smooth_traces: tuple[int, ...] = (3, 5)
    gains: tuple[str, ...] = ("none", "power")
    max_train_bscans: int = 600
    seed: int = 0


@dataclass(frozen=True)
class ClassifierConfig:
    """The train-classifier stage (paper Table II; Adam lr 1e-3, batch 64).

    epochs: maximum epochs; patience: early-stopping epochs without validation improvement;
    crop_source: "detected" (the calibrated RoI detector's box, as the agent sees it) or
    "truth" (the ground-truth box); augment: random flips/shifts of training crops; seed.
    """

    epochs: int = 30
    batch_size: int = 64
    learning_rate: float = 1e-3
    patience: int = 6
    crop_source: str = "detected"
    augment: bool = True
    seed: int = 0


@dataclass(frozen=True)
class PipelineConfig:
    """All stages' configurations; more stages join as they are built."""

    preset: str = "quick"
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    roi: RoiConfig = field(default_factory=RoiConfig)
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)


PRESETS: dict[str, PipelineConfig] = {
    "smoke": PipelineConfig("smoke", GenerateConfig(scenes_per_material=4, n_traces=12, n_samples=128,
                                                    frequencies=(200e6, 300e6, 400e6), depth=(0.1, 0.3),
                                                    diameter=(0.05, 0.2), time_window=10e-9,
                                                    line_length=0.6, shard_size=4)),
    "quick": PipelineConfig("quick", GenerateConfig()),
    "paper": PipelineConfig("paper", GenerateConfig(scenes_per_material=4480, n_traces=64, n_samples=512,
                                                    frequencies=(400e6, 900e6, 1600e6),
                                                    depth=(0.1, 0.8), diameter=(0.02, 0.3),
                                                    line_length=1.2, time_window=25e-9,
                                                    shard_size=64)),
}


def preset(name: str) -> PipelineConfig:
    """The named preset; ConfigError listing the known ones otherwise."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    return PRESETS[name]


def _coerce(value: Any, template: Any, where: str) -> Any:
    if isinstance(template, bool):
        if isinstance(value, str):
            if value.lower() in ("true", "1", "yes"):
                return True
            if value.lower() in ("false", "0", "no"):
                return False
            raise ConfigError(f"{where}: expected true or false, got '{value}'")
        return bool(value)
    if isinstance(template, tuple):
        items = value
        if isinstance(value, str):
            items = [v.strip() for v in value.strip("()[]").split(",") if v.strip()]
        if not isinstance(items, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        proto = template[0] if template else ""
        out = tuple(_coerce(v, proto, where) for v in items)
        if template and len(template) in (2, 3) and not isinstance(proto, str) and len(out) != len(template):
            raise ConfigError(f"{where}: expected {len(template)} values, got {len(out)}")
        return out
    try:
        if isinstance(template, int):
            f = float(value)
            if f != int(f):
                raise ValueError
            return int(f)
        if isinstance(template, float):
            return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a {type(template).__name__}, got {value!r}") from None
    return str(value)


def apply_overrides(cfg: PipelineConfig, overrides: dict[str, Any]) -> PipelineConfig:
    """Set ``section.field`` (or a bare field of ``generate``) to values, type-checked."""
    sections = {f.name: getattr(cfg, f.name) for f in fields(cfg) if dataclasses.is_dataclass(getattr(cfg, f.name))}
    new_sections = dict(sections)
    for key, value in overrides.items():
        section, _, name = key.rpartition(".")
        section = section or "generate"
        if section not in sections:
            raise ConfigError(f"unknown config section '{section}' in '{key}' (known: {', '.join(sections)})")
        current = new_sections[section]
        known = {f.name for f in fields(current)}
        if name not in known:
            raise ConfigError(f"unknown field '{name}' of [{section}] (known: {', '.join(sorted(known))})")
        new_sections[section] = replace(current, **{name: _coerce(value, getattr(current, name), key)})
    return replace(cfg, **new_sections)


def load_overrides(path: str | Path) -> dict[str, Any]:
    """Flatten a TOML file of ``[section] field = value`` tables into override keys."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            for k, v in value.items():
                flat[f"{key}.{k}"] = v
        else:
            flat[key] = value
    return flat


def config_dict(cfg: Any) -> dict:
    """A JSON-ready dict of a config dataclass (tuples become lists)."""
    return dataclasses.asdict(cfg)
