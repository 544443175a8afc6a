"""B-scan pictures as vendor software exports them: the radargram in a window with a title, a
time axis (line, tick marks, labels, unit), a distance axis and a status bar, as gray RGBA
(R = G = B, opaque). What ``acgpr detect`` must read back (:mod:`pipelines.readers.radargram`
finds the radargram in such a frame); used to measure detection on exports (docs/results.md
section 5) and by the tests. Pure functions of (image, layout).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ExportLayout", "render_export", "random_layout"]


@dataclass(frozen=True)
class ExportLayout:
    """Pixels of frame around the radargram (``top``, ``left``, ``right``, ``bottom``), the status
    bar's height ``bar`` (inside ``bottom``), the window's gray ``paper``, the status bar's gray."""

    top: int = 44
    left: int = 78
    right: int = 26
    bottom: int = 70
    bar: int = 22
    paper: int = 255
    bar_gray: int = 212


def render_export(bscan: np.ndarray, layout: ExportLayout = ExportLayout()) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """``bscan`` uint8 (rows, cols) drawn into an export frame. Returns (rgba uint8 (H, W, 4), the
    radargram's box (x0, y0, x1, y1) in the frame's pixels). Ticks every 32 rows and 100 columns."""
    import cv2

    g = layout
    rows, cols = bscan.shape
    H, W = g.top + rows + g.bottom, g.left + cols + g.right
    f = np.full((H, W), g.paper, np.uint8)
    f[g.top:g.top + rows, g.left:g.left + cols] = bscan
    font, ink = cv2.FONT_HERSHEY_SIMPLEX, 0 if g.paper > 128 else 230
    if g.top >= 30:
        cv2.putText(f, "LINE07.DT1  -  B-scan view", (g.left, g.top - 20), font, 0.6, ink, 1, cv2.LINE_AA)
    if g.left >= 40:
        cv2.line(f, (g.left - 3, g.top), (g.left - 3, g.top + rows - 1), ink, 1)
        for k, r in enumerate(range(g.top, g.top + rows, 32)):
            cv2.line(f, (g.left - 9, r), (g.left - 3, r), ink, 1)
            cv2.putText(f, f"{k:d}", (g.left - 30, r + 5), font, 0.4, ink, 1, cv2.LINE_AA)
        cv2.putText(f, "ns", (6, g.top + rows // 2), font, 0.45, ink, 1, cv2.LINE_AA)
    y = g.top + rows + 2
    if g.bottom - g.bar >= 26:
        cv2.line(f, (g.left, y), (g.left + cols - 1, y), ink, 1)
        for k, c in enumerate(range(g.left, g.left + cols, 100)):
            cv2.line(f, (c, y), (c, y + 6), ink, 1)
            cv2.putText(f, f"{k * 0.1:.1f}", (c - 8, y + 20), font, 0.4, ink, 1, cv2.LINE_AA)
    if g.bar > 0:
        f[H - g.bar:] = g.bar_gray
        cv2.line(f, (0, H - g.bar), (W - 1, H - g.bar), 160, 1)
        cv2.putText(f, "X: 0.42 m   T: 3.1 ns   Gain: 12 dB   Stacks: 4   Ready", (6, H - 6), font, 0.42, 30, 1,
                    cv2.LINE_AA)
    return np.dstack([f, f, f, np.full_like(f, 255)]), (g.left, g.top, g.left + cols, g.top + rows)


def random_layout(rng: np.random.Generator) -> ExportLayout:
    """A frame drawn at random: margins 0-90 px, a status bar of 0-30 px, white, light or dark paper."""
    bar = int(rng.choice([0, 18, 22, 30]))
    return ExportLayout(top=int(rng.integers(0, 80)), left=int(rng.integers(0, 100)), right=int(rng.integers(0, 40)),
                        bottom=bar + int(rng.choice([0, 30, 50])), bar=bar,
                        paper=int(rng.choice([255, 240, 40])), bar_gray=int(rng.choice([212, 190])))
