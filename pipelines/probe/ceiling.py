"""The pipe-physics probe's separability ceiling as data the package ships.

Every figure here is copied from docs/experiments.md, "2026-12-22: the pipe-physics probe"
(issue #28), its "Separability ceiling" tables, measured on 240 random matched triplets (one
soil, a steel, a PVC and a concrete pipe of one outer diameter and crown depth; 80 triplets per
fill), 5-fold cross-validation grouped by triplet, the echoes windowed to the bore's far side:

    python benchmarks/pipe_physics.py separability --first 240                 # -60 (CNN), -40, -80 dB
    python benchmarks/pipe_physics.py separability --first 240 --noise -100 -120
    python benchmarks/pipe_physics.py summary                                   # the band and fill tables

(:data:`COMMANDS`). Nothing is derived or interpolated: a cell the docs do not tabulate has no
entry, and :func:`lookup` says so ("no ceiling measured"). The probe measured at 250, 500 and
1000 MHz (:data:`FREQUENCIES_MHZ`); another frequency has no ceiling, and ``nearest=True``
returns the nearest measured frequency's figure marked as such (:attr:`Lookup.nearest`), never
as the cell's own.

The tasks (:data:`TASKS`, the classifier's names) and what the probe measured of each:

- ``"pvc vs concrete"``: every fill; per frequency overall (-60, -80, -100 dB), per contrast
  band |eps_soil - eps_wall| (:data:`BANDS`; -100 dB, 1-D CNN, the visible echoes: noise-free
  peak >= 20 dB over the noise) and per fill (-100 dB, 1-D CNN: every echo, and the visible
  echoes of contrast 2 or more, band ``"2+"``);
- ``"metal vs non-metal"``: the probe scored it per fill group, never over every fill: metal vs
  the air- and part-filled non-metal pipes (``fill`` "air" or "partial": the entry's ``fill``
  is ``"air, partial"``, measured over both together) and metal vs the water-filled ones
  (``fill`` "water"); steel has no wall, so there are no contrast bands;
- ``"three-class"``: per frequency overall only (-60 dB CNN, -100 dB CNN and logistic).

Two models were scored: a logistic regression on physical features and a small 1-D CNN on the
apex echo (:mod:`pipelines.probe.separability`); the ceiling of a cell is the better of the
two where both were tabulated (:func:`lookup`), and the entry names its model.

The ceiling is optimistic (a homogeneous soil, no clutter, the soil's permittivity known, the
apex trace found): a classifier on B-scan crops should expect less. Noise floors in dB of the
direct wave; a world without receiver noise (both worlds today) is compared with the -100 dB
column, the quietest the docs tabulate (docs/design.md section 4: "the paper world's
noise-free B-scans are the -100 dB column or better").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BANDS", "COMMANDS", "Ceiling", "FILLS", "FREQUENCIES_MHZ", "Lookup", "NOISE_FREE_DB", "SOURCE",
           "TASKS", "band_of", "entries", "lookup"]

#: Where the figures are, and the commands that measured them.
SOURCE = 'docs/experiments.md, "2026-12-22: the pipe-physics probe", "Separability ceiling"'
COMMANDS: tuple[str, ...] = (
    "python benchmarks/pipe_physics.py separability --first 240",
    "python benchmarks/pipe_physics.py separability --first 240 --noise -100 -120",
    "python benchmarks/pipe_physics.py summary",
)
TASKS: tuple[str, ...] = ("three-class", "metal vs non-metal", "pvc vs concrete")
FREQUENCIES_MHZ: tuple[float, ...] = (250.0, 500.0, 1000.0)
NOISE_LEVELS_DB: tuple[float, ...] = (-60.0, -80.0, -100.0)
#: The noise floor a world without receiver noise is compared at (module doc).
NOISE_FREE_DB = -100.0
#: Contrast bands |eps_soil - eps_wall| of the probe (pipelines.probe.separability.CONTRAST_BANDS),
#: and "2+" (2-4 and 4+ together, the fill table's subset).
BAND_EDGES: tuple[tuple[str, float, float], ...] = (("0-1", 0.0, 1.0), ("1-2", 1.0, 2.0), ("2-4", 2.0, 4.0),
                                                    ("4+", 4.0, math.inf))
BANDS: tuple[str, ...] = tuple(b for b, _, _ in BAND_EDGES)
#: The probe's fills (pipelines.vocabulary.UTILITY_FILLS).
FILLS: tuple[str, ...] = ("air", "water", "partial")
CNN, LOGISTIC = "1-D CNN", "logistic (features)"


@dataclass(frozen=True)
class Ceiling:
    """One tabulated accuracy of the probe. ``fill``: "all", a fill, or "air, partial" (the
    metal task's group); ``band``: "all", one of :data:`BANDS` or "2+"; ``echoes``: which
    echoes were scored ("every echo" or "visible echoes"); ``ci95``: the Wilson interval where
    the docs give one; ``n``, ``balanced``, ``majority`` where they give them."""

    task: str
    frequency_mhz: float
    fill: str
    band: str
    noise_db: float
    model: str
    accuracy: float
    ci95: tuple[float, float] | None = None
    n: int | None = None
    balanced: float | None = None
    majority: float | None = None
    echoes: str = "every echo"
    table: str = ""

    def as_dict(self) -> dict:
        """The fields as plain values, those the docs do not give (None) left out."""
        out = {"task": self.task, "frequency_mhz": self.frequency_mhz, "fill": self.fill, "band": self.band,
               "noise_db": self.noise_db, "model": self.model, "accuracy": self.accuracy,
               "ci95": list(self.ci95) if self.ci95 else None, "n": self.n, "balanced": self.balanced,
               "majority": self.majority, "echoes": self.echoes, "table": self.table}
        return {k: v for k, v in out.items() if v is not None}


def _per_frequency(task, fill, band, noise, model, values, table, echoes="every echo", majority=None):
    """Entries of one table row: ``values`` per frequency of :data:`FREQUENCIES_MHZ`, each a
    float or a dict of Ceiling's optional fields with ``accuracy``."""
    out = []
    for f, v in zip(FREQUENCIES_MHZ, values):
        kw = v if isinstance(v, dict) else {"accuracy": v}
        out.append(Ceiling(task, f, fill, band, noise, model, echoes=echoes, table=table,
                           majority=kw.pop("majority", majority), **kw))
    return out


def _v(accuracy, ci=None, n=None, balanced=None) -> dict:
    return {"accuracy": accuracy, "ci95": ci, "n": n, "balanced": balanced}


_T60 = "separability ceiling, noise -60 dB (all scenes of each task)"
_T80 = "the -80 dB sentence below it (logistic)"
_T100 = "at -100 dB (`--noise -100 -120`)"
_TBAND = "PVC vs concrete by contrast band at -100 dB, 1-D CNN, visible echoes"
_TFILL = "by fill at -100 dB, 1-D CNN, PVC vs concrete"
_AP = "air, partial"
_MW = "metal vs non-metal"
_PC = "pvc vs concrete"

_ENTRIES: tuple[Ceiling, ...] = tuple(
    # --- noise -60 dB ---
    _per_frequency(_MW, _AP, "all", -60.0, LOGISTIC, [_v(0.70, balanced=0.59), _v(0.73, balanced=0.62),
                                                      _v(0.72, balanced=0.62)], _T60, majority=0.67)
    + _per_frequency(_MW, _AP, "all", -60.0, CNN, [_v(0.76, balanced=0.71), _v(0.70, balanced=0.64),
                                                   _v(0.70, balanced=0.65)], _T60, majority=0.67)
    + _per_frequency(_MW, "water", "all", -60.0, LOGISTIC, [_v(0.71, balanced=0.63), _v(0.64, balanced=0.53),
                                                            _v(0.67, balanced=0.53)], _T60, majority=0.67)
    + _per_frequency(_PC, "all", "all", -60.0, LOGISTIC, [_v(0.54, (0.49, 0.58)), _v(0.54, (0.49, 0.58)),
                                                          _v(0.49, (0.45, 0.53))], _T60, majority=0.50)
    + _per_frequency(_PC, "all", "all", -60.0, CNN, [0.53, 0.50, 0.49], _T60, majority=0.50)
    + _per_frequency("three-class", "all", "all", -60.0, CNN, [0.45, 0.44, 0.40], _T60, majority=0.33)
    # --- noise -80 dB (logistic regression) ---
    + _per_frequency(_MW, _AP, "all", -80.0, LOGISTIC, [0.74, 0.80, 0.82], _T80)
    + _per_frequency(_PC, "all", "all", -80.0, LOGISTIC, [0.58, 0.65, 0.56], _T80)
    # --- noise -100 dB ---
    + _per_frequency(_MW, _AP, "all", -100.0, CNN, [_v(0.95, (0.93, 0.97)), _v(0.95, (0.93, 0.97)),
                                                    _v(0.93, (0.90, 0.95))], _T100)
    + _per_frequency(_MW, _AP, "all", -100.0, LOGISTIC, [0.75, 0.84, 0.88], _T100)
    + _per_frequency(_MW, "water", "all", -100.0, CNN, [0.95, 0.94, 0.87], _T100)
    + _per_frequency(_MW, "water", "all", -100.0, LOGISTIC, [0.96, 0.92, 0.85], _T100)
    + _per_frequency(_PC, "all", "all", -100.0, CNN, [_v(0.72, (0.67, 0.76)), _v(0.81, (0.77, 0.84)),
                                                      _v(0.76, (0.72, 0.80))], _T100)
    + _per_frequency(_PC, "all", "all", -100.0, LOGISTIC, [0.63, 0.69, 0.60], _T100)
    + _per_frequency("three-class", "all", "all", -100.0, CNN, [0.75, 0.78, 0.76], _T100)
    + _per_frequency("three-class", "all", "all", -100.0, LOGISTIC, [0.59, 0.65, 0.56], _T100)
    # --- PVC vs concrete by contrast band, -100 dB, CNN, visible echoes ("0-1" and "1-2": every
    #     echo of the band is visible) ---
    + _per_frequency(_PC, "all", "0-1", -100.0, CNN, [_v(0.63, n=43, balanced=0.81), _v(0.56, n=43, balanced=0.77),
                                                      _v(0.63, n=43, balanced=0.81)], _TBAND, "visible echoes")
    + _per_frequency(_PC, "all", "1-2", -100.0, CNN, [_v(0.58, n=33, balanced=0.63), _v(0.71, n=34, balanced=0.76),
                                                      _v(0.74, n=34, balanced=0.83)], _TBAND, "visible echoes")
    + _per_frequency(_PC, "all", "2-4", -100.0, CNN, [_v(0.69, (0.58, 0.77), 86, 0.69), _v(0.75, (0.65, 0.83), 85, 0.74),
                                                      _v(0.87, (0.78, 0.92), 83, 0.86)], _TBAND, "visible echoes")
    + _per_frequency(_PC, "all", "4+", -100.0, CNN, [_v(0.77, (0.72, 0.82), 279, 0.77), _v(0.93, (0.89, 0.95), 269, 0.93),
                                                     _v(0.86, (0.81, 0.89), 243, 0.85)], _TBAND, "visible echoes")
    # --- PVC vs concrete by fill, -100 dB, CNN: every echo, and the visible echoes of contrast 2+ ---
    + _per_frequency(_PC, "air", "all", -100.0, CNN, [0.73, 0.81, 0.73], _TFILL)
    + _per_frequency(_PC, "water", "all", -100.0, CNN, [0.69, 0.82, 0.80], _TFILL)
    + _per_frequency(_PC, "partial", "all", -100.0, CNN, [0.73, 0.79, 0.76], _TFILL)
    + _per_frequency(_PC, "air", "2+", -100.0, CNN, [_v(0.80, (0.73, 0.86), 127), _v(0.92, (0.85, 0.95), 119),
                                                     _v(0.84, (0.76, 0.89), 111)], _TFILL, "visible echoes")
    + _per_frequency(_PC, "water", "2+", -100.0, CNN, [_v(0.73, (0.64, 0.80), 117), _v(0.89, (0.82, 0.93), 115),
                                                       _v(0.91, (0.84, 0.95), 101)], _TFILL, "visible echoes")
    + _per_frequency(_PC, "partial", "2+", -100.0, CNN, [_v(0.73, (0.64, 0.80), 121), _v(0.85, (0.78, 0.90), 120),
                                                         _v(0.83, (0.75, 0.89), 114)], _TFILL, "visible echoes")
)


def entries() -> tuple[Ceiling, ...]:
    """Every tabulated figure (module doc)."""
    return _ENTRIES


def band_of(contrast: float) -> str | None:
    """The :data:`BANDS` name of a contrast |eps_soil - eps_wall| (None for NaN: metal)."""
    if contrast is None or not math.isfinite(float(contrast)):
        return None
    for name, lo, hi in BAND_EDGES:
        if lo <= contrast < hi:
            return name
    return None


@dataclass(frozen=True)
class Lookup:
    """What :func:`lookup` found for a cell. ``ceiling``: the cell's own entry (None: no
    ceiling measured); ``nearest``: with ``nearest=True`` and no entry at the cell's frequency,
    the same cell at the nearest measured frequency (never the cell's own); ``note``: one
    sentence saying which (and why none)."""

    ceiling: Ceiling | None
    nearest: Ceiling | None
    note: str

    @property
    def measured(self) -> bool:
        return self.ceiling is not None

    def as_dict(self) -> dict:
        """{"ceiling", "nearest" (each only where found), "note"}."""
        out = {"ceiling": self.ceiling.as_dict() if self.ceiling else None,
               "nearest": self.nearest.as_dict() if self.nearest else None, "note": self.note}
        return {k: v for k, v in out.items() if v is not None}


def _probe_fill(task: str, fill: str) -> str | None:
    """The fill an entry of ``task`` is stored under for the classifier's ``fill`` (None: the
    probe has no such group)."""
    if task == _MW:
        return _AP if fill in ("air", "partial") else "water" if fill == "water" else None
    return fill


def _best(cands: list[Ceiling]) -> Ceiling | None:
    return max(cands, key=lambda c: (c.accuracy, c.model == CNN)) if cands else None


def lookup(task: str, frequency_hz: float, fill: str = "all", band: str = "all", noise_db: float = NOISE_FREE_DB,
           nearest: bool = False) -> Lookup:
    """The probe's ceiling of one cell: ``task`` (:data:`TASKS`), the antenna's centre
    ``frequency_hz``, ``fill`` ("all" or a fill), contrast ``band`` ("all", :data:`BANDS` or
    "2+"), noise floor ``noise_db`` (dB of the direct wave). The better model where both were
    tabulated. A frequency matches a measured one within 1 %."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r} (known: {', '.join(TASKS)})")
    mhz = frequency_hz / 1e6
    pf = _probe_fill(task, fill) if fill in ("all",) + FILLS else None
    if pf is None:
        why = ("the probe scored metal vs non-metal per fill group (air and part-filled; water-filled), never over "
               "every fill" if fill == "all" else f"the probe has no {fill!r} fill (it drew air, water and partial)")
        return Lookup(None, None, f"no ceiling measured: {why}")
    cell = [c for c in _ENTRIES if c.task == task and c.fill == pf and c.band == band and c.noise_db == noise_db]
    if not cell:
        what = f"{task}, fill {fill}, band {band}, {noise_db:g} dB"
        return Lookup(None, None, f"no ceiling measured: the probe's tables have no cell {what} at any frequency")
    own = [c for c in cell if abs(c.frequency_mhz - mhz) <= 0.01 * mhz]
    if own:
        best = _best(own)
        note = f"probe ceiling at {best.frequency_mhz:g} MHz ({best.model}, {best.echoes}"
        note += ", measured over air and part-filled pipes together)" if best.fill == _AP else ")"
        return Lookup(best, None, note)
    msg = (f"no ceiling measured at {mhz:g} MHz (the probe measured "
           f"{', '.join(f'{f:g}' for f in FREQUENCIES_MHZ)} MHz)")
    if not nearest:
        return Lookup(None, None, msg)
    f_near = min({c.frequency_mhz for c in cell}, key=lambda f: (abs(f - mhz), f))
    near = _best([c for c in cell if c.frequency_mhz == f_near])
    return Lookup(None, near, f"{msg}; nearest measured: {f_near:g} MHz, {near.accuracy:.2f} ({near.model})")
