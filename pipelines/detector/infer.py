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

from .layout import IMAGE_ROWS, STRIDE_MAX, input_planes, pad_planes
from .model_file import DetectorModel
from .numpy_net import forward
from .targets import decode_heads, merge_flipped

__all__ = ["Detections", "detect_image"]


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


def detect_image(model: DetectorModel, image: np.ndarray, score_threshold: float | None = None,
                 max_boxes: int = 100, flip_average: bool | None = None) -> Detections:
    """Boxes of one uint8 image (rows, columns) scoring >= ``score_threshold`` (default: the
    model's). Images of another height are resized to 256 rows and the boxes mapped back.
    ``flip_average``: also run the left-right mirror and merge the two (:func:`.targets.merge_flipped`;
    a hyperbola is symmetric); default: the model's ``meta["flip_average"]`` (chosen on val)."""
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
    if rows != IMAGE_ROWS and len(boxes):
        boxes = boxes * np.array([1.0, rows / IMAGE_ROWS, 1.0, rows / IMAGE_ROWS])
    return Detections(boxes, classes, scores, model.classes)
