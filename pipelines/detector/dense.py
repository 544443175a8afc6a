"""Dense box regression (TTFNet / FCOS style), in numpy: targets and decoding of the ``ltrb`` head.

Output grid: stride :data:`pipelines.detector.layout.STRIDE` (4 px per cell); the cell (iy, ix)
stands for the point ((ix + 0.5) 4, (iy + 0.5) 4) in pixels. A box (x0, y0, x1, y1) in pixels is
learnt at every cell whose point lies inside it and where its *regression Gaussian* (centred on the
box's centre cell, sigma ``alpha`` x the box's width / 6 and height / 6 in cells, TTFNet's
beta = 0.54 by default) is above ``floor``: there the target is the box itself and the weight the
Gaussian's value, all of a box's weights scaled to sum to log(1 + its area in cells) (TTFNet: a
large box gets more weight in total, less per cell). Where two boxes claim one cell the smaller
box keeps it (FCOS). The loss (:func:`pipelines.detector.losses.giou_loss`) compares the box
predicted at the cell with the target box.

The head predicts ``ltrb`` (4, h, w): the logs of the distances in cells from the cell's point to
the box's left, top, right and bottom sides; :func:`boxes_at` turns it into pixel boxes.
"""

from __future__ import annotations

import numpy as np

from .layout import STRIDE

__all__ = ["encode_dense_targets", "boxes_at", "merge_flipped_ltrb", "DENSE_ALPHA"]

#: Regression Gaussian's sigma as a fraction of the heatmap Gaussian's (TTFNet's beta).
DENSE_ALPHA = 0.54


def encode_dense_targets(boxes: np.ndarray, out_h: int, out_w: int, alpha: float = DENSE_ALPHA,
                         floor: float = 0.05) -> dict:
    """Targets for one image: ``box`` (4, out_h, out_w) float32 target boxes in pixels (x0, y0,
    x1, y1) and ``box_weight`` (out_h, out_w) float32 (0 where the cell learns no box), by the
    rule of the module doc. Boxes with no positive extent are skipped; a box too small to hold
    a cell point is still learnt at its centre cell."""
    target = np.zeros((4, out_h, out_w), np.float32)
    weight = np.zeros((out_h, out_w), np.float32)
    owner_area = np.full((out_h, out_w), np.inf)
    px = (np.arange(out_w) + 0.5) * STRIDE
    py = (np.arange(out_h) + 0.5) * STRIDE
    ys, xs = np.arange(out_h)[:, None], np.arange(out_w)[None, :]
    b_all = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    order = np.argsort(-(b_all[:, 2] - b_all[:, 0]) * (b_all[:, 3] - b_all[:, 1]), kind="stable")
    for b in b_all[order]:  # largest first, so a smaller box overwrites a shared cell
        w, h = (b[2] - b[0]) / STRIDE, (b[3] - b[1]) / STRIDE
        if w <= 0 or h <= 0:
            continue
        ix = int(np.clip(np.floor((b[0] + b[2]) / 2 / STRIDE), 0, out_w - 1))
        iy = int(np.clip(np.floor((b[1] + b[3]) / 2 / STRIDE), 0, out_h - 1))
        sx, sy = max(0.5, alpha * w / 6.0), max(0.5, alpha * h / 6.0)
        g = np.exp(-((xs - ix) ** 2) / (2 * sx * sx) - ((ys - iy) ** 2) / (2 * sy * sy))
        inside = (px[None, :] > b[0]) & (px[None, :] < b[2]) & (py[:, None] > b[1]) & (py[:, None] < b[3])
        area = (b[2] - b[0]) * (b[3] - b[1])
        region = (g >= floor) & inside
        region[iy, ix] = True
        region &= area <= owner_area
        if not region.any():
            continue
        g = np.where(region, g, 0.0)
        g *= np.log1p(w * h) / g.sum()
        weight[region] = g[region]
        target[:, region] = np.asarray(b, dtype=np.float32)[:, None]
        owner_area[region] = area
    return {"box": target, "box_weight": weight}


def boxes_at(ltrb: np.ndarray, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
    """Pixel boxes (N, 4) predicted at cells (iy, ix) by an ``ltrb`` head output (4, h, w) of
    log distances in cells (module doc)."""
    d = np.exp(np.clip(np.asarray(ltrb, dtype=np.float64)[:, iy, ix], -5, 8)) * STRIDE  # (4, N) pixels
    px, py = (ix + 0.5) * STRIDE, (iy + 0.5) * STRIDE
    return np.stack([px - d[0], py - d[1], px + d[2], py + d[3]], axis=1) if len(np.atleast_1d(iy)) else np.zeros((0, 4))


def merge_flipped_ltrb(ltrb: np.ndarray, ltrb_flipped: np.ndarray) -> np.ndarray:
    """The ``ltrb`` outputs (4, h, w) of an image and of its left-right mirror (as the network gave
    them) merged: the mirror's columns reversed and its left and right distances swapped, then the
    distances averaged (in log)."""
    f = np.asarray(ltrb_flipped, dtype=np.float64)[..., ::-1]
    f = f[[2, 1, 0, 3]]
    return 0.5 * (np.asarray(ltrb, dtype=np.float64) + f)
