"""P-GPR (CC BY 4.0; Yue et al., CIKM '26) as files: real 1.6 GHz B-scans as 8-bit gray images
and their YOLO label files (class 0 steel (rebar), 1 pipe), and where the dataset lies.

Layout: ``<root>/<split>/images/*.png`` (8-bit grayscale, 256 rows over 8 ns, width
proportional to the line) and ``<root>/<split>/labels/<stem>.txt`` (one ``class cx cy w h``
line per box, normalised). Where the root is looked for: :func:`default_pgpr_root`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from pipelines.artefacts import ArtefactError

from .picture import MIN_SIDE, decode_image, to_gray

__all__ = ["PGPR_ENV", "default_pgpr_root", "read_gray_image", "read_yolo_rows"]


PGPR_ENV = "ACGPR_PGPR_ROOT"


def default_pgpr_root() -> Path:
    """``$ACGPR_PGPR_ROOT``, else ``shared/datasets/p-gpr`` beside the checkout this package runs
    from, else beside the current directory (the first that exists; the checkout's when none does)."""
    if os.environ.get(PGPR_ENV):
        return Path(os.environ[PGPR_ENV])
    candidates = [Path(__file__).resolve().parents[3] / "shared" / "datasets" / "p-gpr",
                  Path.cwd().resolve().parent / "shared" / "datasets" / "p-gpr"]
    return next((c for c in candidates if c.is_dir()), candidates[0])


def read_gray_image(path: str | Path) -> np.ndarray:
    """An 8-bit single-channel image (or RGB/RGBA with equal channels) as uint8 (rows,
    columns); ArtefactError naming the file for anything else (colour, 16-bit, unreadable,
    empty, smaller than 8 x 8). P-GPR's images are gray; ``acgpr detect`` reads pictures of
    any kind through :func:`pipelines.readers.picture.read_picture`, which converts colour."""
    path = Path(path)
    img = decode_image(path)
    try:
        gray, colour = to_gray(img)
    except ValueError as exc:
        raise ArtefactError(f"{path}: {exc}") from None
    if colour:
        raise ArtefactError(f"{path}: a colour image ({img.shape[2]} channels); the detector reads 8-bit "
                            "grayscale B-scans")
    if min(gray.shape) < MIN_SIDE:
        raise ArtefactError(f"{path}: image of shape {img.shape} is too small to hold a B-scan")
    return gray


def read_yolo_rows(path: str | Path) -> np.ndarray:
    """The label rows (N, 5) ``class cx cy w h`` (centre and size normalised to the image) of a
    YOLO label file, as P-GPR ships them; a missing file means no labels; a malformed line or a
    class other than 0 (steel) or 1 (pipe) raises ArtefactError naming the file and line."""
    path = Path(path)
    if not path.exists():
        return np.zeros((0, 5))
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            vals = [float(v) for v in parts]
            if len(vals) != 5 or not all(math.isfinite(v) for v in vals):
                raise ValueError
        except ValueError:
            raise ArtefactError(f"{path}:{n}: not a YOLO label line 'class cx cy w h': {line!r}") from None
        if vals[0] not in (0.0, 1.0):
            raise ArtefactError(f"{path}:{n}: class {parts[0]} is neither 0 (steel) nor 1 (pipe)")
        rows.append(vals)
    return np.array(rows).reshape(-1, 5)
