"""Boxes of the learned detector: (x0, y0, x1, y1) in image pixels, float, exclusive of nothing
(continuous coordinates: a box over columns 10-19 and rows 5-9 is (10, 5, 20, 10)). Images are
(rows = time, columns = position along the line), as P-GPR's PNGs are."""

from __future__ import annotations

import numpy as np

__all__ = ["iou_matrix", "from_yolo", "to_yolo", "box_areas", "fuse_boxes", "nms_per_class"]


def box_areas(boxes: np.ndarray) -> np.ndarray:
    """Areas (N,) of boxes (N, 4); empty boxes have area 0."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of every box of ``a`` (N, 4) with every box of ``b`` (M, 4): (N, M)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    union = box_areas(a)[:, None] + box_areas(b)[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def from_yolo(rows: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """YOLO label rows (N, 5) ``class cx cy w h`` normalised to [0, 1] -> (boxes (N, 4) in
    pixels of a ``width`` x ``height`` image, classes (N,) int)."""
    r = np.asarray(rows, dtype=np.float64).reshape(-1, 5)
    cx, cy, w, h = r[:, 1] * width, r[:, 2] * height, r[:, 3] * width, r[:, 4] * height
    return np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1), r[:, 0].astype(np.int64)


def to_yolo(boxes: np.ndarray, classes: np.ndarray, width: int, height: int) -> np.ndarray:
    """The inverse of :func:`from_yolo`: (N, 5) rows ``class cx cy w h`` normalised."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.column_stack([np.asarray(classes, dtype=np.float64), (b[:, 0] + b[:, 2]) / 2 / width,
                            (b[:, 1] + b[:, 3]) / 2 / height, (b[:, 2] - b[:, 0]) / width,
                            (b[:, 3] - b[:, 1]) / height])


def nms_per_class(boxes: np.ndarray, classes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices (int64, by falling score) of the boxes (N, 4) kept by greedy non-maximum suppression
    within each class: a box is dropped when it overlaps a kept box of its class by IoU >= ``iou``
    (a heatmap's peak suppression keeps only local maxima, so a wide hyperbola can still hold two
    peaks a few cells apart, each with its box)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    c = np.asarray(classes).reshape(-1)
    order = np.argsort(-np.asarray(scores, dtype=np.float64).reshape(-1), kind="stable")
    overlap = iou_matrix(b, b) if len(b) else np.zeros((0, 0))
    keep: list[int] = []
    for i in order:
        if not any(c[j] == c[i] and overlap[i, j] >= iou for j in keep):
            keep.append(int(i))
    return np.array(keep, dtype=np.int64)


def fuse_boxes(boxes: np.ndarray, classes: np.ndarray, scores: np.ndarray, n_runs: int,
               iou: float = 0.55) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted box fusion of the detections of ``n_runs`` runs of a detector on one image (e.g.
    at several column scales), concatenated: boxes (N, 4), classes (N,), scores (N,). Per class,
    in falling score, a box joins the first cluster whose fused box it overlaps by IoU >= ``iou``,
    else starts one; a cluster's box is the score-weighted mean of its members, its score the sum
    of their scores / ``n_runs`` (a box every run found keeps its mean score, one run's alone is
    divided by the runs). Returns the fused (boxes, classes, scores), sorted by score."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    c = np.asarray(classes).reshape(-1)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    out_b, out_c, out_s = [], [], []
    for k in np.unique(c):
        idx = np.flatnonzero(c == k)
        idx = idx[np.argsort(-s[idx], kind="stable")]
        fused: list[np.ndarray] = []
        weights: list[float] = []
        sums: list[np.ndarray] = []
        for i in idx:
            if fused:
                o = iou_matrix(b[i][None], np.array(fused))[0]
                j = int(np.argmax(o))
                if o[j] >= iou:
                    sums[j] += s[i] * b[i]
                    weights[j] += s[i]
                    fused[j] = sums[j] / max(weights[j], 1e-12)
                    continue
            fused.append(b[i].copy())
            sums.append(s[i] * b[i])
            weights.append(float(s[i]))
        out_b += fused
        out_c += [int(k)] * len(fused)
        out_s += [w / n_runs for w in weights]
    if not out_b:
        return np.zeros((0, 4)), np.zeros(0, dtype=np.int64), np.zeros(0)
    order = np.argsort(-np.array(out_s), kind="stable")
    return np.array(out_b)[order], np.array(out_c, dtype=np.int64)[order], np.minimum(np.array(out_s)[order], 1.0)
