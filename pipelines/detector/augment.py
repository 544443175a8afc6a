"""Augmentation of 8-bit B-scan images with their boxes (training only). Pure functions of
(image, boxes, rng); boxes (N, 4) pixels (x0, y0, x1, y1), images uint8 (rows, columns).

* :func:`rescale_width`: the line's column spacing changes (P-GPR: ~2 mm per column);
* :func:`random_crop`: a window of ``width`` columns (padded with the image's median gray when
  the image is narrower), boxes whose centre falls outside dropped, the others clipped;
* :func:`photometric`: horizontal flip (a hyperbola is symmetric), contrast and brightness,
  Gaussian noise and blur, all drawn from small ranges;
* :func:`vertical_jitter`: the record shifted and mildly stretched in time (two devices' time
  zero and velocity differ), the rows kept at the image's height;
* :func:`side_by_side`: a 1-D mosaic, crops of two or three lines put side by side;
* :func:`paste_donors`: copy-paste, labelled hyperbolas of other lines (:func:`donors_from`: each
  box's pixels minus its rows' medians along its own line, so the donor's horizontal bands stay
  behind) added where the image holds no box, at their own rows, edges tapered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["rescale_width", "random_crop", "photometric", "vertical_jitter", "side_by_side", "Donor",
           "donors_from", "paste_donors"]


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


@dataclass(frozen=True)
class Donor:
    """A labelled hyperbola cut out of its line for copy-paste: ``patch`` (h, w) float32, the
    image's pixels over the box widened by ``margin`` columns and rows, minus each row's median
    along the whole line (gray levels about 0); ``box`` (4,) the box in the patch's pixels;
    ``row0`` the patch's first row in its image; ``cls`` the class."""

    patch: np.ndarray
    box: np.ndarray
    row0: int
    cls: int


def donors_from(image: np.ndarray, boxes: np.ndarray, classes: np.ndarray, margin: int = 6) -> list[Donor]:
    """The :class:`Donor` of every box of one labelled image (rows, columns) uint8; boxes (N, 4)
    pixels, classes (N,)."""
    img = np.asarray(image, dtype=np.float32)
    rest = img - np.median(img, axis=1, keepdims=True)
    h, w = img.shape
    out = []
    for b, c in zip(np.asarray(boxes, dtype=np.float64).reshape(-1, 4), np.asarray(classes).reshape(-1)):
        x0, y0 = max(0, int(np.floor(b[0])) - margin), max(0, int(np.floor(b[1])) - margin)
        x1, y1 = min(w, int(np.ceil(b[2])) + margin), min(h, int(np.ceil(b[3])) + margin)
        if x1 - x0 < 4 or y1 - y0 < 4:
            continue
        out.append(Donor(rest[y0:y1, x0:x1].copy(), b - [x0, y0, x0, y0], y0, int(c)))
    return out


def _taper(n: int, ramp: int) -> np.ndarray:
    """(n,) weights rising from near 0 to 1 over ``ramp`` samples at both ends (a raised cosine)."""
    t = np.ones(n, dtype=np.float32)
    r = min(ramp, n // 2)
    if r > 0:
        edge = 0.5 - 0.5 * np.cos(np.pi * (np.arange(r, dtype=np.float32) + 0.5) / r)
        t[:r], t[n - r:] = edge, edge[::-1]
    return t


def paste_donors(image: np.ndarray, boxes: np.ndarray, classes: np.ndarray, donors: list[Donor],
                 rng: np.random.Generator, n: int = 1, width_scale: tuple[float, float] = (1.0, 1.0),
                 max_overlap: float = 0.1, tries: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``image`` (rows, columns) uint8 with ``n`` donors (drawn from ``donors``) added at their own
    rows and random columns, each resized along the line by a factor drawn from ``width_scale``
    and tapered over its margin; a place is taken only where the pasted box covers at most
    ``max_overlap`` of its area with boxes already there (``tries`` places a donor, else it is
    skipped). Returns the image and the boxes (M, 4) and classes (M,) with the pasted ones appended."""
    import cv2

    img = np.asarray(image, dtype=np.float32).copy()
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    c = np.asarray(classes).reshape(-1).astype(np.int64)
    h, w = img.shape
    for _ in range(n if donors else 0):
        d = donors[int(rng.integers(len(donors)))]
        f = float(rng.uniform(*width_scale))
        pw = max(4, int(round(d.patch.shape[1] * f)))
        if pw > w or d.row0 + d.patch.shape[0] > h:
            continue
        patch = cv2.resize(d.patch, (pw, d.patch.shape[0]), interpolation=cv2.INTER_LINEAR)
        box = d.box * [pw / d.patch.shape[1], 1, pw / d.patch.shape[1], 1] + [0, d.row0, 0, d.row0]
        for _ in range(tries):
            x = int(rng.integers(0, w - pw + 1))
            nb = box + [x, 0, x, 0]
            if not len(b) or _covered(nb, b) <= max_overlap:
                margin = int(round(min(nb[0] - x, x + pw - nb[2], 6)))
                win = np.outer(_taper(patch.shape[0], 6), _taper(pw, max(margin, 2)))
                img[d.row0:d.row0 + patch.shape[0], x:x + pw] += patch * win
                b = np.vstack([b, nb[None]])
                c = np.append(c, d.cls)
                break
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), b, c


def _covered(box: np.ndarray, boxes: np.ndarray) -> float:
    """The largest share of ``box``'s area (4,) that one of ``boxes`` (N, 4) covers."""
    ix = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    iy = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    return float((ix * iy).max() / max((box[2] - box[0]) * (box[3] - box[1]), 1e-9))
