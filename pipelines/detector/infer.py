"""Detection on one B-scan image with a model file, in numpy only (no torch import): the path
``acgpr detect`` takes, fast enough for a 256 x 800 image in well under a second.

The image is an 8-bit grayscale B-scan, rows = time over P-GPR's 8 ns, columns = positions
along the line (about P-GPR's 1-2 mm per column); :func:`prepare_image` brings other
geometries there (a record of another length is resampled to 256 rows; a column spacing
given in metres is resampled to the model's). Boxes come back in the input's own pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .boxes import nms_per_class
from .layout import IMAGE_ROWS, STRIDE_MAX, input_planes, pad_planes
from .model_file import DetectorModel
from .numpy_net import forward
from .targets import decode_heads, merge_flipped

#: The per-class box suppression IoU the train-detector stage writes into a model's meta
#: (``box_nms_iou``; YOLOv8's default): a model file without the key decodes without it.
BOX_NMS_IOU = 0.7
#: The column factors the stage writes into a model's meta (``column_scales``): every detection
#: runs at each, boxes fused (test-time augmentation; about 3 x one scale's cost; P-GPR val in
#: docs/results.md section 5). A model file without the key runs one scale.
DEFAULT_TTA_SCALES: tuple[float, ...] = (0.8, 1.0, 1.25)

__all__ = ["Detections", "detect_image", "model_scales", "choose_column_scale", "pick_column_scale", "AUTO_SCALES"]


@dataclass(frozen=True)
class Detections:
    """boxes (N, 4) float pixels (x0, y0, x1, y1) of the input image, classes (N,) int,
    scores (N,) in [0, 1], class_names; sorted by score."""

    boxes: np.ndarray
    classes: np.ndarray
    scores: np.ndarray
    class_names: tuple[str, ...]

    def as_list(self) -> list[dict]:
        return [{"x0": float(b[0]), "y0": float(b[1]), "x1": float(b[2]), "y1": float(b[3]),
                 "class": self.class_names[int(c)], "score": float(s)}
                for b, c, s in zip(self.boxes, self.classes, self.scores)]


def model_scales(model: DetectorModel, column_scales: tuple[float, ...] | None = None) -> tuple[float, ...]:
    """The column factors a detection runs at: ``column_scales``, or when None the model's
    ``meta["column_scales"]`` (one scale for a model file without it)."""
    return tuple(float(f) for f in (model.meta.get("column_scales", (1.0,)) if column_scales is None
                                    else column_scales))


def detect_image(model: DetectorModel, image: np.ndarray, score_threshold: float | None = None,
                 max_boxes: int = 100, flip_average: bool | None = None,
                 column_scales: tuple[float, ...] | None = None, column_scale: float | str = 1.0) -> Detections:
    """Boxes of one uint8 image (rows, columns) scoring >= ``score_threshold`` (default: the
    model's). Images of another height are resized to 256 rows and the boxes mapped back.
    ``flip_average``: also run the left-right mirror and merge the two (:func:`.targets.merge_flipped`;
    a hyperbola is symmetric); default: the model's ``meta["flip_average"]`` (chosen on val).
    With ``meta["box_nms_iou"]`` > 0 (the shipped model: :data:`BOX_NMS_IOU`) the decoded boxes go
    through per-class non-maximum suppression at that IoU (:func:`.boxes.nms_per_class`).
    ``column_scales``: run the detector on the image resampled along the line by each factor and
    fuse the boxes (:func:`.boxes.fuse_boxes`); the cost grows with the sum of the factors; default:
    the model's ``meta["column_scales"]`` (the shipped model: :data:`DEFAULT_TTA_SCALES`), one
    scale for a model file without it.
    ``column_scale``: resample the image along the line by this factor first (boxes come back in
    the input's pixels), or ``"auto"``: the factor of :data:`AUTO_SCALES` whose detections score
    highest (:func:`choose_column_scale`), for a picture whose column spacing is unknown."""
    scales = model_scales(model, column_scales)
    if column_scale == "auto":
        column_scale = choose_column_scale(model, image, flip_average)
    if isinstance(column_scale, str) or not 0.05 <= float(column_scale) <= 20:
        raise ValueError(f"column_scale must be 'auto' or a factor in [0.05, 20] (got {column_scale!r})")
    if float(column_scale) != 1.0:
        return _detect_resampled(model, np.asarray(image), float(column_scale), score_threshold, max_boxes,
                                 flip_average, scales)
    if scales != (1.0,):
        return _detect_multiscale(model, image, score_threshold, max_boxes, flip_average, scales)
    import cv2

    img = np.asarray(image)
    rows, cols = img.shape
    work = img if rows == IMAGE_ROWS else cv2.resize(img, (cols, IMAGE_ROWS), interpolation=cv2.INTER_AREA)
    W = -(-cols // STRIDE_MAX) * STRIDE_MAX
    if model.meta.get("background_plane", False):
        x = pad_planes(input_planes(work, True), W)
    else:  # padded before normalising, as the first models were trained and scored
        padded = np.full((IMAGE_ROWS, W), np.median(work), dtype=np.uint8)
        padded[:, :cols] = work
        x = input_planes(padded)
    out = forward(model.weights, x)
    if flip_average if flip_average is not None else bool(model.meta.get("flip_average", False)):
        out = merge_flipped(out, forward(model.weights, np.ascontiguousarray(x[:, :, ::-1])))
    thr = model.score_threshold if score_threshold is None else float(score_threshold)
    boxes, classes, scores = decode_heads(out, thr, max_boxes, image_shape=(IMAGE_ROWS, cols))
    if float(model.meta.get("box_nms_iou", 0.0)) > 0:
        keep = nms_per_class(boxes, classes, scores, float(model.meta["box_nms_iou"]))
        boxes, classes, scores = boxes[keep], classes[keep], scores[keep]
    if rows != IMAGE_ROWS and len(boxes):
        boxes = boxes * np.array([1.0, rows / IMAGE_ROWS, 1.0, rows / IMAGE_ROWS])
    return Detections(boxes, classes, scores, model.classes)


#: Column factors tried by ``column_scale="auto"`` (a geometric grid over 1/4 .. 4, so a picture
#: recorded at 1/4 to 4 times the trained column spacing is brought within about 20 % of it).
AUTO_SCALES: tuple[float, ...] = tuple(float(f) for f in np.round(np.geomspace(0.25, 4.0, 9), 3))
#: How much better (mean of the top three scores) another factor must score than 1 to be chosen.
AUTO_MARGIN = 0.05


def _resample_columns(img: np.ndarray, factor: float) -> np.ndarray:
    import cv2

    cols = max(8, int(round(img.shape[1] * factor)))
    if cols == img.shape[1]:
        return img
    return cv2.resize(img, (cols, img.shape[0]), interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR)


def _detect_resampled(model, img: np.ndarray, factor: float, score_threshold, max_boxes, flip_average,
                      column_scales=(1.0,)) -> Detections:
    """:func:`detect_image` on ``img`` resampled along the line by ``factor``, boxes mapped back to
    ``img``'s columns."""
    scaled = _resample_columns(img, factor)
    d = detect_image(model, scaled, score_threshold, max_boxes, flip_average, column_scales)
    b = d.boxes.copy()
    b[:, [0, 2]] *= img.shape[1] / scaled.shape[1]
    return Detections(b, d.classes, d.scores, d.class_names)


def choose_column_scale(model: DetectorModel, image: np.ndarray, flip_average: bool | None = None,
                        scales: tuple[float, ...] = AUTO_SCALES, margin: float = AUTO_MARGIN) -> float:
    """The factor of ``scales`` (ascending, a geometric grid) to resample ``image`` along the line
    by before detecting. Each factor is rated by the mean score of its three best detections, the
    ratings smoothed along the grid with weights 1/4, 1/2, 1/4 (the ends repeated): a hyperbola
    scores highest near the column spacing the model was trained on, over a plateau as wide as
    its training's column rescaling, so the plateau's middle is taken rather than a lone peak.
    The best smoothed factor wins unless it beats 1 by less than ``margin`` (cost: one detection
    per factor)."""
    img = np.asarray(image)
    grid = tuple(float(f) for f in scales)
    tops = []
    for f in grid:
        d = detect_image(model, _resample_columns(img, f), 0.01, 20, flip_average, (1.0,))
        tops.append(float(np.sort(d.scores)[::-1][:3].mean()) if len(d.scores) else 0.0)
    return pick_column_scale(grid, np.array(tops), margin)


def pick_column_scale(scales: tuple[float, ...], ratings: np.ndarray, margin: float = AUTO_MARGIN) -> float:
    """:func:`choose_column_scale`'s choice from each factor's rating (the same length as
    ``scales``, ascending): the best of the ratings smoothed 1/4, 1/2, 1/4 along the grid, or 1
    (when among ``scales``) unless the best beats 1's smoothed rating by ``margin``."""
    r = np.asarray(ratings, dtype=np.float64)
    padded = np.concatenate([r[:1], r, r[-1:]])
    smooth = 0.25 * padded[:-2] + 0.5 * padded[1:-1] + 0.25 * padded[2:]
    best = int(np.argmax(smooth))
    if 1.0 in scales and smooth[best] < smooth[scales.index(1.0)] + margin:
        return 1.0
    return float(scales[best])


def _detect_multiscale(model, image, score_threshold, max_boxes, flip_average, scales) -> Detections:
    from .boxes import fuse_boxes

    if not scales or any(not (0.05 <= f <= 20) for f in scales):
        raise ValueError(f"column scales must lie in [0.05, 20] (got {scales})")
    img = np.asarray(image)
    parts = [_detect_resampled(model, img, f, 0.01, max_boxes, flip_average) if f != 1.0
             else detect_image(model, img, 0.01, max_boxes, flip_average, (1.0,)) for f in scales]
    boxes, classes, scores = fuse_boxes(np.concatenate([p.boxes for p in parts]),
                                        np.concatenate([p.classes for p in parts]),
                                        np.concatenate([p.scores for p in parts]), len(scales))
    thr = model.score_threshold if score_threshold is None else float(score_threshold)
    keep = np.flatnonzero(scores >= thr)[:max_boxes]
    return Detections(boxes[keep], classes[keep], scores[keep], model.classes)
