"""CenterNet training targets and decoding, in numpy (no torch needed to decode).

Output grid: stride :data:`pipelines.detector.layout.STRIDE` (4 px per cell). A box
(x0, y0, x1, y1) in pixels has its centre at cell (cx / 4, cy / 4); its class's heatmap gets a
Gaussian peak of 1 there with sigma from the box size (CenterNet's radius rule, simplified:
sigma = max(1, min(w, h) / 4 / 6) cells along each axis, scaled by the box's aspect), the
size channels log(w / 4), log(h / 4), and the offset channels the sub-cell position of the
centre, both only at the centre cell (``mask``).
"""

from __future__ import annotations

import numpy as np

from .layout import STRIDE

__all__ = ["encode_targets", "decode", "decode_heads", "nms_peaks", "merge_flipped", "IOU_SCORE_POWER"]

#: With an IoU branch (box head "dense_iou") a box's score is p ** (1 - a) * q ** a, p its centre
#: probability and q its predicted IoU, a = 0.5 (the geometric mean, as IoU-aware single-stage
#: detectors rank their boxes; not tuned here).
IOU_SCORE_POWER = 0.5


def encode_targets(boxes: np.ndarray, classes: np.ndarray, n_classes: int, out_h: int, out_w: int) -> dict:
    """Targets for one image: heatmap (K, out_h, out_w) float32, size (2, h, w), offset (2, h, w),
    mask (h, w) bool (the centre cells). Boxes whose centre lies outside the grid are dropped."""
    heat = np.zeros((n_classes, out_h, out_w), np.float32)
    size = np.zeros((2, out_h, out_w), np.float32)
    offset = np.zeros((2, out_h, out_w), np.float32)
    mask = np.zeros((out_h, out_w), bool)
    ys, xs = np.arange(out_h)[:, None], np.arange(out_w)[None, :]
    for b, c in zip(np.asarray(boxes, dtype=np.float64).reshape(-1, 4), np.asarray(classes).reshape(-1)):
        w, h = (b[2] - b[0]) / STRIDE, (b[3] - b[1]) / STRIDE
        if w <= 0 or h <= 0:
            continue
        cx, cy = (b[0] + b[2]) / 2 / STRIDE, (b[1] + b[3]) / 2 / STRIDE
        ix, iy = int(np.floor(cx)), int(np.floor(cy))
        if not (0 <= ix < out_w and 0 <= iy < out_h):
            continue
        sx, sy = max(0.8, w / 6.0), max(0.8, h / 6.0)
        g = np.exp(-((xs - ix) ** 2) / (2 * sx * sx) - ((ys - iy) ** 2) / (2 * sy * sy)).astype(np.float32)
        heat[int(c)] = np.maximum(heat[int(c)], g)
        heat[int(c), iy, ix] = 1.0
        size[:, iy, ix] = (np.log(w), np.log(h))
        offset[:, iy, ix] = (cx - ix, cy - iy)
        mask[iy, ix] = True
    return {"heatmap": heat, "size": size, "offset": offset, "mask": mask}


def nms_peaks(prob: np.ndarray) -> np.ndarray:
    """prob (K, h, w) -> the same with every value that is not the maximum of its 3 x 3
    neighbourhood (per class) set to 0: CenterNet's max-pool non-maximum suppression."""
    p = np.asarray(prob)
    padded = np.pad(p, ((0, 0), (1, 1), (1, 1)), constant_values=-np.inf)
    h, w = p.shape[1:]
    neigh = np.max(np.stack([padded[:, i:i + h, j:j + w] for i in range(3) for j in range(3)]), axis=0)
    return np.where(p >= neigh, p, 0.0)


def merge_flipped(out: dict, out_flipped: dict) -> dict:
    """Head outputs of an image and of its left-right mirror (both (C, h, w), the mirror's as
    the network gave them) merged into one: heatmap probabilities averaged (returned as
    logits), box sizes averaged, centre offsets averaged with the mirror's x offset read as
    1 - x (a centre at cell j + u in the mirror is at cell w - 1 - j + 1 - u here). A dense
    head's ``ltrb`` is merged by :func:`.dense.merge_flipped_ltrb`, an IoU branch's logits averaged."""
    f = {k: np.asarray(v, dtype=np.float64)[..., ::-1] for k, v in out_flipped.items()}
    p = 0.5 * (1.0 / (1.0 + np.exp(-np.asarray(out["heatmap"], dtype=np.float64)))
               + 1.0 / (1.0 + np.exp(-f["heatmap"])))
    p = np.clip(p, 1e-9, 1 - 1e-9)
    if "ltrb" in out:
        from .dense import merge_flipped_ltrb

        merged = {"heatmap": np.log(p / (1 - p)), "ltrb": merge_flipped_ltrb(out["ltrb"], out_flipped["ltrb"])}
        if "iou" in out:
            merged["iou"] = 0.5 * (np.asarray(out["iou"], dtype=np.float64) + f["iou"])
        return merged
    offset = np.asarray(out["offset"], dtype=np.float64).copy()
    offset[0] = 0.5 * (offset[0] + 1.0 - f["offset"][0])
    offset[1] = 0.5 * (offset[1] + f["offset"][1])
    return {"heatmap": np.log(p / (1 - p)), "size": 0.5 * (np.asarray(out["size"], dtype=np.float64) + f["size"]),
            "offset": offset}


def decode_heads(out: dict, score_threshold: float = 0.05, max_boxes: int = 100,
                 image_shape: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`decode` of one image's head outputs ``out`` (name -> (C, h, w) array) of either box
    head: ``size`` + ``offset`` (CenterNet) or ``ltrb`` (dense, :mod:`.dense`), with ``iou`` when
    the dense head has its IoU branch."""
    if "ltrb" in out:
        return decode(out["heatmap"], None, None, score_threshold, max_boxes, image_shape, ltrb=out["ltrb"],
                      iou_logits=out.get("iou"))
    return decode(out["heatmap"], out["size"], out["offset"], score_threshold, max_boxes, image_shape)


def decode(heatmap_logits: np.ndarray, size: np.ndarray | None, offset: np.ndarray | None,
           score_threshold: float = 0.05, max_boxes: int = 100, image_shape: tuple[int, int] | None = None,
           ltrb: np.ndarray | None = None,
           iou_logits: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One image's head outputs (K, h, w), (2, h, w), (2, h, w) -> (boxes (N, 4) in pixels,
    classes (N,), scores (N,)), sorted by score, at most ``max_boxes`` with score >= the
    threshold; boxes clipped to ``image_shape`` (rows, columns) when given. With ``ltrb`` (4, h, w)
    (the dense head) the boxes are read from it at the peaks and ``size`` / ``offset`` are unused.
    With ``iou_logits`` (1, h, w) (the IoU branch) the peaks are found on the centre probability
    and scored p ** (1 - a) q ** a (:data:`IOU_SCORE_POWER`)."""
    prob = 1.0 / (1.0 + np.exp(-np.asarray(heatmap_logits, dtype=np.float64)))
    peaks = nms_peaks(prob)
    if iou_logits is not None:
        q = 1.0 / (1.0 + np.exp(-np.asarray(iou_logits, dtype=np.float64)))
        peaks = peaks ** (1.0 - IOU_SCORE_POWER) * q ** IOU_SCORE_POWER
    flat = peaks.reshape(-1)
    keep = np.flatnonzero(flat >= score_threshold)
    keep = keep[np.argsort(-flat[keep], kind="stable")][:max_boxes]
    k_, hw = np.divmod(keep, peaks.shape[1] * peaks.shape[2])
    iy, ix = np.divmod(hw, peaks.shape[2])
    if ltrb is not None:
        from .dense import boxes_at

        boxes = boxes_at(ltrb, iy, ix)
    else:
        cx = (ix + offset[0, iy, ix]) * STRIDE
        cy = (iy + offset[1, iy, ix]) * STRIDE
        w = np.exp(np.clip(size[0, iy, ix], -5, 8)) * STRIDE
        h = np.exp(np.clip(size[1, iy, ix], -5, 8)) * STRIDE
        boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1) if len(keep) else np.zeros((0, 4))
    if image_shape is not None and len(keep):
        rows, cols = image_shape
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, cols)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0, rows)
    return boxes, k_.astype(np.int64), flat[keep]
