"""What one scene is: the sampled factors of a 2-D GPR cross-section (docs/design.md section 4).

A scene is air over a medium with one buried cylinder (axis out of the plane) and a survey
line of antenna positions crossing it; it is simulated once per antenna frequency.
All lengths in metres, all fractions dimensionless.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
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

    The utilities world (``generate.scenes.materials = "utilities"``, :data:`UTILITY_FIELDS`;
    0 in the paper world, whose walls follow the paper's rule): fill is air, water or partial,
    diameter the outer diameter; wall (m), eps_wall, sigma_wall (S/m): a PVC or concrete
    pipe's wall (0 for metal); fill_level: a partial fill's water level as a share of the
    bore's height (0 otherwise); cage_bars: bars of a concrete pipe's rebar cage (0: none).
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
    wall: float = 0.0
    eps_wall: float = 0.0
    sigma_wall: float = 0.0
    fill_level: float = 0.0
    cage_bars: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


#: The fields only the utilities world draws (the paper world leaves them 0).
UTILITY_FIELDS: tuple[str, ...] = ("wall", "eps_wall", "sigma_wall", "fill_level", "cage_bars")
#: The fields of every scene, the paper world's: what every dataset's shards hold.
PAPER_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(SceneSpec) if f.name not in UTILITY_FIELDS)


def spec_fields(world: str) -> tuple[str, ...]:
    """The fields a dataset of ``world`` (``generate.scenes.materials``) stores per scene:
    :data:`PAPER_FIELDS`, and for the utilities world :data:`UTILITY_FIELDS` too."""
    return PAPER_FIELDS + (UTILITY_FIELDS if world == "utilities" else ())
