"""P-GPR's splits as the learned detector's arrays: each image with its boxes in pixels. The
files are read by :mod:`pipelines.readers.pgpr` (layout, images, labels, where the root lies)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipelines.artefacts import ArtefactError

from .boxes import from_yolo, to_yolo
from pipelines.readers.pgpr import read_gray_image, read_yolo_rows
from pipelines.vocabulary import IMAGE_SUFFIXES

__all__ = ["PgprImage", "load_split", "read_labels", "save_split"]


@dataclass(frozen=True)
class PgprImage:
    """One image: ``image`` uint8 (256, W), ``boxes`` float (N, 4) pixels (x0, y0, x1, y1),
    ``classes`` int (N,), ``name`` (file stem), ``device`` (file prefix, AIR or IECAS)."""

    image: np.ndarray
    boxes: np.ndarray
    classes: np.ndarray
    name: str
    device: str


def read_labels(path: str | Path, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (N, 4) in pixels (float edges) and classes (N,) of a YOLO label file
    (:func:`read_yolo_rows`)."""
    return from_yolo(read_yolo_rows(path), width, height)


def load_split(root: str | Path, split: str) -> list[PgprImage]:
    """Every image of a split with its boxes, sorted by name."""
    folder = Path(root) / split / "images"
    if not folder.is_dir():
        raise ArtefactError(f"{folder}: no such P-GPR split folder (is {root} a P-GPR root?)")
    out = []
    for p in sorted(q for q in folder.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES):
        img = read_gray_image(p)
        boxes, classes = read_labels(Path(root) / split / "labels" / (p.stem + ".txt"), img.shape[1], img.shape[0])
        out.append(PgprImage(img, boxes, classes, p.stem, p.stem.split("_")[0]))
    if not out:
        raise ArtefactError(f"{folder}: no images")
    return out


def save_split(root: str | Path, split: str, images) -> Path:
    """Write labelled images (``image`` uint8 (rows, columns), ``boxes`` (N, 4) pixels,
    ``classes`` (N,), ``name``) as a split of a folder in P-GPR's layout, the inverse of
    :func:`load_split`: ``root/split/images/<name>.png`` and ``root/split/labels/<name>.txt``
    (YOLO rows ``class cx cy w h``, normalised). Returns the split's folder."""
    import cv2

    folder = Path(root) / split
    (folder / "images").mkdir(parents=True, exist_ok=True)
    (folder / "labels").mkdir(parents=True, exist_ok=True)
    for im in images:
        h, w = im.image.shape
        if not cv2.imwrite(str(folder / "images" / f"{im.name}.png"), np.ascontiguousarray(im.image, dtype=np.uint8)):
            raise ArtefactError(f"{folder / 'images' / im.name}.png: could not be written")
        rows = to_yolo(im.boxes, im.classes, w, h)
        (folder / "labels" / f"{im.name}.txt").write_text(
            "".join(f"{int(r[0])} {r[1]:.6f} {r[2]:.6f} {r[3]:.6f} {r[4]:.6f}\n" for r in rows))
    return folder
