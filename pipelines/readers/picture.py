"""A B-scan picture as one 8-bit gray image: the file decoded (PNG, JPEG, BMP, TIFF), its
channels reduced to one gray level per pixel, and what the reduction did, in words.

- 8-bit single channel: taken as it is.
- RGB or RGBA whose R, G and B are equal at every pixel (a gray B-scan exported or
  screenshotted by vendor software, which writes colour files): read as that gray; the alpha
  channel is ignored (screenshots are opaque).
- RGB or RGBA whose channels differ (a colour map): converted to its luminance
  Y = 0.299 R + 0.587 G + 0.114 B (ITU-R BT.601, OpenCV's ``COLOR_BGR2GRAY``), rounded, with a
  warning: a colour map's luminance need not rise with the amplitude (a rainbow or diverging
  map's two ends can come out as the same gray), so the detector may see a distorted B-scan.
- Anything else (16-bit samples, a two-channel file, fewer than 8 x 8 pixels, an unreadable,
  empty or truncated file): one ArtefactError naming the file.

Pure functions after the decode: :func:`to_gray` takes a decoded array and returns arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipelines.artefacts import ArtefactError

__all__ = ["Picture", "read_picture", "decode_image", "to_gray", "LUMINANCE", "MIN_SIDE"]

#: Weights of R, G, B in the luminance of a colour picture (ITU-R BT.601).
LUMINANCE = (0.299, 0.587, 0.114)
#: Fewest rows and columns of a B-scan picture.
MIN_SIDE = 8


@dataclass(frozen=True)
class Picture:
    """``gray``: uint8 (rows, columns), rows = time, columns = positions; ``channels``: the
    file's (1, 3 or 4); ``colour``: whether its R, G, B differed (then ``gray`` is the
    luminance); ``warnings``: sentences naming the file, for the user (empty when none)."""

    gray: np.ndarray
    channels: int
    colour: bool
    warnings: tuple[str, ...] = ()


def decode_image(path: str | Path) -> np.ndarray:
    """The decoded pixels of an image file as OpenCV gives them (uint8/uint16; (rows, cols),
    or (rows, cols, channels) in B, G, R(, A) order); ArtefactError naming the file when it is
    missing, empty, truncated or not an image. OpenCV's own decoder warnings are silenced."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise ArtefactError(f"{path}: no such image file")
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    level = log.getLogLevel() if log is not None else None
    try:
        if log is not None:
            log.setLogLevel(log.LOG_LEVEL_SILENT)
        data = np.fromfile(path, dtype=np.uint8)
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except (OSError, cv2.error) as exc:
        raise ArtefactError(f"{path}: not a readable image (PNG, JPEG, BMP or TIFF): {exc}") from exc
    finally:
        if log is not None:
            log.setLogLevel(level)
    if img is None:
        raise ArtefactError(f"{path}: not a readable image (PNG, JPEG, BMP or TIFF): empty, truncated or corrupt")
    return img


def to_gray(img: np.ndarray) -> tuple[np.ndarray, bool]:
    """(gray uint8 (rows, cols), whether the channels differed) of decoded pixels ``img``:
    uint8 (rows, cols) or (rows, cols, 3 | 4) in B, G, R(, A) order (module doc for the rule).
    Raises ValueError for another dtype or channel count."""
    a = np.asarray(img)
    if a.dtype != np.uint8:
        raise ValueError(f"{a.dtype} samples; the detector reads 8-bit B-scan pictures")
    if a.ndim == 2:
        return a, False
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"{a.shape[2] if a.ndim == 3 else a.ndim} channels; expected gray, RGB or RGBA")
    b, g, r = a[..., 0], a[..., 1], a[..., 2]
    if np.array_equal(b, g) and np.array_equal(g, r):
        return np.ascontiguousarray(b), False
    y = LUMINANCE[0] * r.astype(np.float64) + LUMINANCE[1] * g + LUMINANCE[2] * b
    return np.clip(np.rint(y), 0, 255).astype(np.uint8), True


def read_picture(path: str | Path) -> Picture:
    """Read a B-scan picture (module doc): its gray image, channel count and warnings;
    ArtefactError naming the file for what cannot be read as one."""
    path = Path(path)
    img = decode_image(path)
    try:
        gray, colour = to_gray(img)
    except ValueError as exc:
        raise ArtefactError(f"{path}: {exc}") from None
    if min(gray.shape) < MIN_SIDE:
        raise ArtefactError(f"{path}: image of shape {img.shape} is too small to hold a B-scan "
                            f"(at least {MIN_SIDE} x {MIN_SIDE} pixels)")
    channels = 1 if img.ndim == 2 else int(img.shape[2])
    notes = ()
    if colour:
        notes = (f"{path}: a colour image (its R, G and B differ): read as its luminance 0.299 R + 0.587 G + "
                 f"0.114 B (ITU-R BT.601); a colour map's luminance need not follow the amplitude, so the "
                 f"B-scan may be distorted: export it in gray where the software allows",)
    return Picture(gray, channels, colour, notes)
