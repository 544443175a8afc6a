"""What one scene is: the sampled factors of a 2-D GPR cross-section (docs/design.md section 4).

A scene is air over a medium with one buried cylinder (axis out of the plane) and a survey
line of antenna positions crossing it; it is simulated once per antenna frequency.
All lengths in metres, all fractions dimensionless.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal


Material = Literal["metal", "pvc", "concrete"]
Medium = Literal["dry_sand", "wet_sand", "pavement", "heterogeneous"]
Surface = Literal["smooth", "rough", "water", "grass"]
Fill = Literal["solid", "air", "water"]
Split = Literal["train", "val", "test"]

MEDIA: tuple[str, ...] = ("dry_sand", "wet_sand", "pavement", "heterogeneous")
SURFACES: tuple[str, ...] = ("smooth", "rough", "water", "grass")
SPLITS: tuple[str, ...] = ("train", "val", "test")


@dataclass(frozen=True)
class SceneSpec:
    """One scene's factors.

    scene_id: index in the dataset (0-based); seed: the scene's own seed (fractals, surfaces).
    material: pipe material; fill: solid or hollow (air/water inside; wall = 10 % of diameter,
    at least one cell). diameter: outer diameter (m); depth: burial depth to the pipe's top (m);
    x_offset: pipe axis relative to the centre of the survey line (m).
    line_length: the survey line (m), centred on the scene, with the config's ``n_traces``
    traces equally spaced over it (:mod:`pipelines.scenes.line` sizes it).
    medium, sand, clay, mv_lo, mv_hi: the soil (Peplinski; for pavement, the soil under it);
    surface: ground surface type. split: scene-level train/val/test assignment.
    """

    scene_id: int
    seed: int
    split: str
    material: str
    fill: str
    diameter: float
    depth: float
    x_offset: float
    medium: str
    sand: float
    clay: float
    mv_lo: float
    mv_hi: float
    surface: str
    line_length: float

    def as_dict(self) -> dict:
        return asdict(self)
