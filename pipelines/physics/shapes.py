"""Cells covered by the 2-D shapes of gprMax's ``#triangle`` and ``#cylindrical_sector``.

As gprMax 4.0.1 builds them (checked cell by cell against its geometry views): the apexes
of a triangle and the centre of a sector first snap to the nearest grid node (halves
down, as every coordinate does); then a cell (i, j) belongs to a triangle when its centre
((i + 1/2) dx, (j + 1/2) dy) lies strictly inside it (a centre on an edge is out), and to a
sector when its centre is within the radius and at an angle inside the sector (both
limits included).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .cells import round_half_down
from .model import Sector, Triangle


def triangle_cells(points, nx: int, ny: int) -> np.ndarray:
    """Boolean (nx, ny): cell centres strictly inside the triangle whose apexes ``points``
    are node indices (integers, so that the test is exact: a centre on an edge is out)."""
    (x1, y1), (x2, y2), (x3, y3) = points
    X, Y = np.arange(nx)[:, None] + 0.5, np.arange(ny)[None, :] + 0.5

    def side(ax, ay, bx, by):
        return (bx - ax) * (Y - ay) - (by - ay) * (X - ax)

    d1, d2, d3 = side(x1, y1, x2, y2), side(x2, y2, x3, y3), side(x3, y3, x1, y1)
    return ((d1 > 0) & (d2 > 0) & (d3 > 0)) | ((d1 < 0) & (d2 < 0) & (d3 < 0))


def sector_cells(s: Sector, xc: np.ndarray, yc: np.ndarray) -> np.ndarray:
    """Boolean (nx, ny): cell centres within ``s.radius`` of the centre and at an angle
    (degrees, anticlockwise from +x) from ``s.start`` through ``s.start + s.sweep``."""
    X, Y = xc[:, None] - s.cx, yc[None, :] - s.cy
    inside = X**2 + Y**2 <= s.radius**2
    ang = np.degrees(np.arctan2(Y, X)) % 360.0
    rel = (ang - s.start % 360.0) % 360.0
    return inside & (rel <= s.sweep)


def shape_cells(obj, xc: np.ndarray, yc: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The cells of a :class:`Triangle` or :class:`Sector` (coordinates in m, snapped here
    to the nodes of the dx x dy grid)."""
    if isinstance(obj, Triangle):
        nodes = tuple((round_half_down(x / dx), round_half_down(y / dy)) for x, y in obj.points)
        return triangle_cells(nodes, len(xc), len(yc))
    cx, cy = round_half_down(obj.cx / dx) * dx, round_half_down(obj.cy / dy) * dy
    return sector_cells(replace(obj, cx=cx, cy=cy), xc, yc)
