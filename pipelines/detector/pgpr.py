"""P-GPR's splits as the learned detector's arrays: each image with its boxes in pixels. The
files are read by :mod:`pipelines.readers.pgpr` (layout, images, labels, where the root lies)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipelines.artefacts import ArtefactError

from .boxes import from_yolo
from pipelines.readers.pgpr import read_gray_image, read_yolo_rows
from pipelines.vocabulary import IMAGE_SUFFIXES

__all__ = ["PgprImage", "load_split", "read_labels"]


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
