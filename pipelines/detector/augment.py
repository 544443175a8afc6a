"""Augmentation of 8-bit B-scan images with their boxes (training only). Pure functions of
(image, boxes, rng); boxes (N, 4) pixels (x0, y0, x1, y1), images uint8 (rows, columns).

* :func:`rescale_width`: the line's column spacing changes (P-GPR: ~2 mm per column);
* :func:`random_crop`: a window of ``width`` columns (padded with the image's median gray when
  the image is narrower), boxes whose centre falls outside dropped, the others clipped;
* :func:`photometric`: horizontal flip (a hyperbola is symmetric), contrast and brightness,
  Gaussian noise and blur, all drawn from small ranges;
* :func:`vertical_jitter`: the record shifted and mildly stretched in time (two devices' time
  zero and velocity differ), the rows kept at the image's height;
* :func:`side_by_side`: a 1-D mosaic, crops of two or three lines put side by side.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rescale_width", "random_crop", "photometric", "vertical_jitter", "side_by_side"]


def rescale_width(image: np.ndarray, boxes: np.ndarray, factor: float) -> tuple[np.ndarray, np.ndarray]:
    """Resize the columns by ``factor`` (rows unchanged); boxes follow."""
    import cv2

    w = max(8, int(round(image.shape[1] * factor)))
    out = cv2.resize(image, (w, image.shape[0]), interpolation=cv2.INTER_LINEAR)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    b[:, [0, 2]] *= w / image.shape[1]
    return out, b


def random_crop(image: np.ndarray, boxes: np.ndarray, classes: np.ndarray, width: int,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ``width``-column window at a random position (module doc)."""
    h, w = image.shape
    if w < width:
        fill = np.uint8(np.median(image))
        pad = np.full((h, width), fill, dtype=np.uint8)
        x = int(rng.integers(0, width - w + 1))
        pad[:, x:x + w] = image
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] += x
        return pad, b, np.asarray(classes)
    x = int(rng.integers(0, w - width + 1))
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    b[:, [0, 2]] -= x
    cx = (b[:, 0] + b[:, 2]) / 2
    keep = (cx >= 0) & (cx < width)
    b = b[keep]
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0, width)
    return image[:, x:x + width], b, np.asarray(classes)[keep]


def photometric(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator,
                flip: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Flip, contrast, brightness, noise and blur (module doc)."""
    import cv2

    img = image.astype(np.float32)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    if flip and rng.random() < 0.5:
        img = img[:, ::-1]
        w = img.shape[1]
        b[:, [0, 2]] = w - b[:, [2, 0]]
    mid = float(np.median(img))
    img = mid + (img - mid) * rng.uniform(0.75, 1.3) + rng.uniform(-25, 25)
    if rng.random() < 0.5:
        img = img + rng.normal(0.0, rng.uniform(0, 8), img.shape)
    if rng.random() < 0.3:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.2))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), b


def vertical_jitter(image: np.ndarray, boxes: np.ndarray, shift: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The image's rows stretched by ``scale`` about row 0 and moved down by ``shift`` rows
    (negative: up), at the same height; rows that come from outside the record repeat its first or
    last row. Boxes follow (clipped to the image; a box that leaves it keeps a zero height)."""
    import cv2

    h, w = image.shape
    rows = (np.arange(h, dtype=np.float32) - np.float32(shift)) / np.float32(scale)
    map_y = np.repeat(rows[:, None], w, axis=1)
    map_x = np.repeat(np.arange(w, dtype=np.float32)[None, :], h, axis=0)
    out = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    b[:, [1, 3]] = np.clip(b[:, [1, 3]] * scale + shift, 0, h)
    return out, b


def side_by_side(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Images (rows, w_k) of one height with their boxes (N_k, 4) and classes (N_k,), joined
    left to right into one image; boxes shifted by the columns before them."""
    imgs, boxes, classes, x = [], [], [], 0
    for img, b, c in parts:
        b = np.asarray(b, dtype=np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] += x
        imgs.append(img)
        boxes.append(b)
        classes.append(np.asarray(c).reshape(-1))
        x += img.shape[1]
    return np.concatenate(imgs, axis=1), np.concatenate(boxes), np.concatenate(classes).astype(np.int64)
