"""Reading one gprMax command's values: :class:`Cmd` (a parsed line with typed accessors that
name the command and its line in every error) and the checks shared by the readers of
:mod:`.gprmax_in` (the classic commands) and :mod:`.gprmax_extra` (the rest of the 2-D list)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

from pipelines.physics.cells import round_half_down
from pipelines.physics.model import ModelError

from .builder import ModelBuilder, Where


class ModelFileWarning(UserWarning):
    """A model file command that acgpr reads but skips (it does not change the fields)."""


@dataclass
class Cmd:
    lineno: int
    text: str
    name: str
    params: str
    where: Where

    @property
    def values(self) -> list[str]:
        return self.params.split()

    def error(self, message: str) -> ModelError:
        return self.where.error(message)

    def count(self, allowed: Sequence[int], meaning: str) -> list[str]:
        vals = self.values
        if len(vals) not in allowed:
            if len(allowed) == 1:
                exp = str(allowed[0])
            else:
                exp = ", ".join(str(a) for a in allowed[:-1]) + f" or {allowed[-1]}"
            raise self.error(f"expected {exp} values, got {len(vals)} ({meaning})")
        return vals

    def num(self, token: str, what: str) -> float:
        try:
            v = float(token)
        except ValueError:
            raise self.error(f"{what}: expected a number, got '{token}'") from None
        if math.isnan(v):
            raise self.error(f"{what}: expected a number, got '{token}'")
        return v

    def finite(self, token: str, what: str) -> float:
        v = self.num(token, what)
        if math.isinf(v):
            raise self.error(f"{what}: must be finite, got '{token}'")
        return v

    def integer(self, token: str, what: str) -> int:
        try:
            return int(token)
        except ValueError:
            raise self.error(f"{what}: expected an integer, got '{token}'") from None

    def flag(self, token: str, what: str = "dielectric smoothing") -> bool:
        t = token.lower()
        if t not in ("y", "n"):
            raise self.error(f"{what}: expected 'y' or 'n', got '{token}'")
        return t == "y"


def coords(c: Cmd, tokens: Sequence[str], names: Sequence[str]) -> list[float]:
    """Numbers of a coordinate list; ``inf`` and ``-inf`` are kept, for :func:`resolve_point`."""
    return [c.num(t, w) for t, w in zip(tokens, names)]


def resolve_point(b: ModelBuilder, p: Sequence[float], role: Optional[str]) -> list[float]:
    """gprMax's meaning of ``inf`` in an (x, y, z) point of a 2-D TMz model.

    ``role`` is "lower" / "upper" for the corners of a range (``inf`` of either sign goes
    to 0 / the axis extent), None for a single point (``-inf`` -> 0, ``inf`` -> the
    extent, and z -> 0, the one layer of Ez nodes, whatever the sign)."""
    extent = (b.model.domain[0], b.model.domain[1], b.dz)
    out = []
    for axis, v in enumerate(p):
        if math.isinf(v):
            if role is None:
                v = 0.0 if axis == 2 or v < 0 else extent[axis]
            else:
                v = 0.0 if role == "lower" else extent[axis]
        out.append(float(v))
    return out


def box_range(b: ModelBuilder, c: Cmd, tokens: Sequence[str],
           names: Sequence[str]) -> list[float]:
    """x0 y0 z0 x1 y1 z1 of a range, ``inf`` resolved (lower corner first)."""
    p = coords(c, tokens, names)
    return resolve_point(b, p[:3], "lower") + resolve_point(b, p[3:], "upper")


def surface_range(b: ModelBuilder, c: Cmd, tokens: Sequence[str]) -> list[float]:
    """The corners of a rough surface: as :func:`box_range`, except on its flat axis.

    As gprMax does: the flat axis is the first whose two values are equal and not both
    ``inf``, else the first where both are ``inf``; if a value on it is ``inf`` it is
    resolved as in a single point, so the two ends stay level."""
    p = coords(c, tokens, ("x0", "y0", "z0", "x1", "y1", "z1"))
    p0, p1 = p[:3], p[3:]
    both_inf = [math.isinf(a) and math.isinf(q) for a, q in zip(p0, p1)]
    flat = next((k for k in range(3) if p0[k] == p1[k] and not both_inf[k]), None)
    if flat is None:
        flat = next((k for k in range(3) if both_inf[k]), None)
    r0, r1 = resolve_point(b, p0, "lower"), resolve_point(b, p1, "upper")
    if flat is not None and (math.isinf(p0[flat]) or math.isinf(p1[flat])):
        r0[flat] = resolve_point(b, p0, None)[flat]
        r1[flat] = resolve_point(b, p1, None)[flat]
    return r0 + r1


def check_z_range(b: ModelBuilder, c: Cmd, z: float, what: str) -> int:
    k = round_half_down(z / b.dz)
    if k < 0 or k > 1:
        raise c.error(f"{what} is outside the domain: z = {z:g} m is not within "
                      f"0 .. {b.dz:g} m")
    return k


def check_z_node(b: ModelBuilder, c: Cmd, z: float, what: str) -> None:
    if check_z_range(b, c, z, what) != 0:
        raise c.error(f"in a 2-D TMz model a {what} must lie at z = 0, got z = {z:g} m")


def check_z_span(b: ModelBuilder, c: Cmd, z0: float, z1: float, what: str) -> None:
    k0 = check_z_range(b, c, z0, f"{what} (z0)")
    k1 = check_z_range(b, c, z1, f"{what} (z1)")
    if k0 >= k1:
        raise c.error(f"{what} must span the one cell in z (z0 = 0, z1 = {b.dz:g} m), "
                      f"got z0 = {z0:g}, z1 = {z1:g}")


def start_stop(b: ModelBuilder, c: Cmd, v: Sequence[str]) -> None:
    """A source's optional start / stop times: accepted only when they change nothing."""
    start, stop = c.finite(v[0], "start"), c.finite(v[1], "stop")
    if start != 0 or stop < b.model.time_window:
        raise c.error("source start/stop times are not supported (only start 0 and "
                      "a stop at or after the end of the time window)")
