"""Where the radargram lies in a B-scan picture: the rectangle of B-scan content within a frame
that may also hold axes, tick marks, tick labels, titles, margins and status bars (a
screenshot or an export from vendor software). Pure functions: a uint8 gray image in, a
:class:`Rect` out.

The rule. Decorations are drawn on a background of one colour (a margin, a panel, a status
bar, an axis line), and text and tick marks cover a small part of any row or column through
them; a radargram's rows and columns take many gray levels. So each line (a row or a column of
the current rectangle) is classed by the share of its pixels that take its most common gray:

- *radargram*: under ``dominant`` (0.5) of the line is one gray;
- *silent*: at least ``dominant`` is one gray, within ``silence`` (24) gray levels of the
  radargram's median (the median of its radargram lines): a stretch of the record without
  signal (before time zero, a flat background), kept;
- *decoration*: at least ``dominant`` is one gray, farther from the median (a margin, an axis
  line, a column through tick labels, a status bar with its text, a saturated band).

Along each direction the radargram is the longest group of radargram and silent lines, where
runs shorter than ``min_run`` (1.5 %) of the frame's size are read as decoration (the rows through
a status bar's or an axis label's text: anti-aliased glyphs over part of a narrow line can take
many grays) and groups separated by no more than ``bridge`` (15 %) of the frame's size in
decoration lines count as one (saturated bands, marker lines drawn across the radargram), and the group with the
most radargram lines wins. Columns are classed over the current rows, then rows over the new
columns, and so again until the rectangle stops changing (at most ``iterations`` times). A
picture that is all radargram (P-GPR's images, ``acgpr convert``'s PNGs) comes back whole; one
without any radargram line comes back whole too (nothing to crop to).

Limits: a margin or status bar of the radargram's own mid-gray is read as silence and kept;
the radargram should span more than half the frame in each direction (else a decoration colour
may dominate its lines in the first pass); a saturated band on the radargram's outer edge is
cropped with the margins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Rect", "RadargramRule", "find_radargram", "line_dominance", "classify_lines", "longest_group",
           "RADARGRAM", "SILENT", "DECORATION"]

DECORATION, SILENT, RADARGRAM = 0, 1, 2


@dataclass(frozen=True)
class Rect:
    """Rows ``row0:row1`` and columns ``col0:col1`` (half-open, pixels) of an image."""

    row0: int
    row1: int
    col0: int
    col1: int

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the rectangle."""
        return self.row1 - self.row0, self.col1 - self.col0

    @property
    def box(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1): columns then rows, the detector's box convention."""
        return self.col0, self.row0, self.col1, self.row1

    def crop(self, image: np.ndarray) -> np.ndarray:
        """The rectangle of ``image`` (rows, columns[, ...])."""
        return image[self.row0:self.row1, self.col0:self.col1]


@dataclass(frozen=True)
class RadargramRule:
    """The thresholds of the module doc: ``dominant`` (share of a line in one gray, 0-1),
    ``silence`` (gray levels from the radargram's median), ``bridge`` and ``min_run`` (shares
    of the frame's size), ``iterations`` (passes over columns and rows)."""

    dominant: float = 0.5
    silence: float = 24.0
    bridge: float = 0.15
    min_run: float = 0.015
    iterations: int = 4


def line_dominance(lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(share of each line's pixels in its most common gray (n,), that gray (n,)) of uint8
    ``lines`` (n, m): one line per row of the array."""
    a = np.asarray(lines, dtype=np.int64)
    n, m = a.shape
    counts = np.bincount((a + 256 * np.arange(n)[:, None]).ravel(), minlength=256 * n).reshape(n, 256)
    return counts.max(axis=1) / max(m, 1), counts.argmax(axis=1)


def classify_lines(lines: np.ndarray, rule: RadargramRule) -> tuple[np.ndarray, float | None]:
    """(class of each line (n,) int: DECORATION, SILENT or RADARGRAM, the radargram's median
    gray or None without radargram lines) of uint8 ``lines`` (n, m) (module doc)."""
    share, gray = line_dominance(lines)
    radar = share < rule.dominant
    if not radar.any():
        return np.full(len(share), DECORATION), None
    median = float(np.median(np.asarray(lines)[radar]))
    codes = np.where(radar, RADARGRAM, np.where(np.abs(gray - median) <= rule.silence, SILENT, DECORATION))
    return codes, median


def longest_group(codes: np.ndarray, bridge: int, min_run: int = 1) -> tuple[int, int] | None:
    """(start, stop) of the group of non-decoration lines in ``codes`` (n,) with the most
    RADARGRAM lines, runs whose gaps of decoration lines are at most ``bridge`` long counting
    as one group and runs shorter than ``min_run`` lines left out; None when there is no
    radargram line."""
    keep = np.asarray(codes) != DECORATION
    edges = np.diff(np.concatenate([[0], keep.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    long_enough = stops - starts >= min_run
    if long_enough.any():
        starts, stops = starts[long_enough], stops[long_enough]
    groups: list[list[int]] = []
    for a, b in zip(starts, stops):
        if groups and a - groups[-1][1] <= bridge:
            groups[-1][1] = b
        else:
            groups.append([a, b])
    radar = np.cumsum(np.concatenate([[0], np.asarray(codes) == RADARGRAM]))
    best = max(groups, key=lambda g: radar[g[1]] - radar[g[0]], default=None)
    if best is None or radar[best[1]] == radar[best[0]]:
        return None
    return int(best[0]), int(best[1])


def find_radargram(gray: np.ndarray, rule: RadargramRule = RadargramRule()) -> Rect:
    """The radargram's rectangle in a uint8 gray picture (rows, columns) (module doc for the
    rule); the whole picture when it is all radargram or holds no radargram line."""
    g = np.asarray(gray)
    if g.ndim != 2:
        raise ValueError(f"a gray picture (rows, columns) is needed, got shape {g.shape}")
    rows, cols = g.shape
    rect = Rect(0, rows, 0, cols)
    for _ in range(max(1, rule.iterations)):
        span = longest_group(classify_lines(rect.crop(g).T, rule)[0], int(rule.bridge * cols),
                             max(2, int(rule.min_run * cols)))
        if span is None:
            return rect
        inner = Rect(rect.row0, rect.row1, rect.col0 + span[0], rect.col0 + span[1])
        span = longest_group(classify_lines(inner.crop(g), rule)[0], int(rule.bridge * rows),
                             max(2, int(rule.min_run * rows)))
        if span is None:
            return rect
        new = Rect(inner.row0 + span[0], inner.row0 + span[1], inner.col0, inner.col1)
        if new == rect:
            break
        rect = new
    return rect
