"""The buried pipe: material, fill and its cylinders (axis along z, out of the plane).

Materials as the paper states them (Sec. V-A): metal is a perfect electric conductor,
PVC eps_r 4.0 and concrete eps_r 4.94, both lossless (the paper gives no conductivity).
A hollow pipe (fill ``air`` or ``water``) is the outer cylinder of the pipe material
followed by an inner cylinder of the fill (a later object overrides an earlier one); the
wall is 10 % of the outer diameter, at least one cell; a pipe too thin for a one-cell wall
and a one-cell bore stays solid. Water: eps_r 80, sigma 0.05 S/m (as the surface troughs).
A hollow metal pipe is built the same way; its inside is shielded and does not matter.
Lengths in metres.
"""

from __future__ import annotations

from pipelines.physics.model import FREE_SPACE, PEC, Cylinder, Material
from pipelines.scenes.surfaces import WATER

PIPE_MATERIALS: dict[str, Material] = {
    "metal": PEC,
    "pvc": Material("pvc", 4.0, 0.0),
    "concrete": Material("concrete", 4.94, 0.0),
}
FILL_MATERIALS: dict[str, Material] = {"air": FREE_SPACE, "water": WATER}
WALL_FRACTION = 0.1


def wall_thickness(diameter: float, dx: float) -> float:
    """Pipe wall thickness (m): 10 % of the outer diameter, at least one cell of size dx."""
    return max(WALL_FRACTION * diameter, dx)


def pipe_materials(material: str, fill: str) -> dict[str, Material]:
    """User materials the pipe needs (PEC and free space are built in), by name."""
    if material not in PIPE_MATERIALS:
        raise ValueError(f"unknown pipe material '{material}' (known: {', '.join(PIPE_MATERIALS)})")
    if fill != "solid" and fill not in FILL_MATERIALS:
        raise ValueError(f"unknown pipe fill '{fill}' (known: solid, {', '.join(FILL_MATERIALS)})")
    out = {}
    for m in (PIPE_MATERIALS[material], FILL_MATERIALS.get(fill, PEC)):
        if m.name not in ("pec", "free_space"):
            out[m.name] = m
    return out


def pipe_geometry(material: str, fill: str, diameter: float, cx: float, cy: float,
                  dx: float) -> list[Cylinder]:
    """Cylinders of a pipe of outer ``diameter`` with its axis at (cx, cy) on a grid of cell dx."""
    radius = diameter / 2.0
    out = [Cylinder(cx, cy, radius, PIPE_MATERIALS[material].name)]
    if fill != "solid":
        inner = radius - wall_thickness(diameter, dx)
        if inner >= dx:
            out.append(Cylinder(cx, cy, inner, FILL_MATERIALS[fill].name))
    return out
