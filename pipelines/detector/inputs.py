"""What ``acgpr detect`` reads, as the detector's image plus the way back to the file's indices.

* A picture (PNG, JPEG, BMP, TIFF: rows = time, columns = positions, P-GPR's layout): 8-bit
  gray, or RGB/RGBA with equal channels (an export or screenshot from vendor software), read
  as gray; a colour map converted to its luminance with a warning
  (:func:`pipelines.readers.picture.read_picture`; 16-bit, tiny and unreadable files get one
  sentence). The radargram is then found within the frame and cropped out of axes, tick labels,
  margins and status bars (:func:`pipelines.readers.radargram.find_radargram`); a P-GPR image
  is all radargram and is taken whole. Boxes map back to the picture's own pixels.
* A field file (GSSI DZT, pulseEKKO DT1 + HD, MALA rd3/rd7 + rad, SEG-Y, acgpr's field npz;
  :func:`pipelines.formats.read_field_file`) and any B-scan file of
  :func:`pipelines.readers.bscan.load_bscan` (``acgpr simulate`` npz, dataset shards, gprMax
  outputs) are resampled to the model's geometry from their dt, trace spacing and antenna
  frequency, the direct wave brought to P-GPR's row for it
  (:func:`pipelines.detector.geometry.bscan_image`). GSSI's two scan-header samples
  at the start of every trace are replaced by the first radar sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipelines.artefacts import ArtefactError

from .geometry import ImageMapping, bscan_image, image_crop
from .layout import TRAINED_DIRECT_WAVE_ROW
from pipelines.vocabulary import IMAGE_SUFFIXES

from pipelines.readers.picture import read_picture
from pipelines.readers.radargram import find_radargram

__all__ = ["DetectorInput", "read_for_detector", "expand_inputs", "READABLE_SUFFIXES"]

_FIELD = (".dzt", ".dt1", ".hd", ".rd3", ".rd7", ".rad", ".sgy", ".segy", ".seg")
READABLE_SUFFIXES = IMAGE_SUFFIXES + _FIELD + (".npz", ".out", ".h5", ".hdf5")
_PNG = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class DetectorInput:
    """``image`` uint8 (256 or the image's rows, W) for the detector; ``mapping`` back to the
    file; ``kind`` of source; ``shape`` (n_traces, n_samples) of the file's B-scan;
    ``dt`` (s), ``spacing`` (m), ``frequency`` (Hz) where known; ``bscan`` float32
    (n_traces, n_samples) for the entropy detector; ``radargram`` (x0, y0, x1, y1): the
    picture's pixels the detector saw (None for B-scan files); ``warnings``: sentences for the
    user (a colour picture read as its luminance)."""

    image: np.ndarray
    mapping: ImageMapping
    kind: str
    shape: tuple[int, int]
    dt: float | None
    spacing: float | None
    frequency: float | None
    bscan: np.ndarray
    radargram: tuple[int, int, int, int] | None = None
    warnings: tuple[str, ...] = ()


def read_for_detector(path: str | Path, channel: int = 0, index: int | None = None,
                      freq: int | None = None) -> DetectorInput:
    """Read one file (module doc); ArtefactError / ConfigError naming it otherwise."""
    path = Path(path)
    if not path.exists():
        raise ArtefactError(f"{path}: no such file")
    suffix = path.suffix.lower()
    with open(path, "rb") as fh:
        head = fh.read(8) if path.is_file() else b""
    if suffix in IMAGE_SUFFIXES or head.startswith(_PNG):
        return _read_picture(path)
    if suffix in _FIELD or (suffix == ".npz" and _is_field_npz(path)):
        from pipelines.formats import read_field_file

        f = read_field_file(path, channel=channel)
        traces = np.array(f.traces, dtype=np.float32)
        skip = int(f.metadata.get("scan_header_samples", 0) or 0)
        if 0 < skip < traces.shape[1]:
            traces[:, :skip] = traces[:, skip:skip + 1]
        img, mapping = bscan_image(traces, f.dt, f.trace_spacing, f.frequency, TRAINED_DIRECT_WAVE_ROW)
        return DetectorInput(img, mapping, f"field:{f.format}", traces.shape, f.dt, f.trace_spacing, f.frequency,
                             traces)
    from pipelines.readers.bscan import load_bscan

    bscan, dt, kind = load_bscan(path, index=index, freq=freq)
    if bscan.shape[0] < 2:
        raise ArtefactError(f"{path}: holds {bscan.shape[0]} trace (an A-scan); detection needs a B-scan")
    img, mapping = bscan_image(bscan, dt, direct_wave_row=TRAINED_DIRECT_WAVE_ROW)
    return DetectorInput(img, mapping, kind, bscan.shape, dt, None, None, bscan)


def _read_picture(path: Path) -> DetectorInput:
    """A picture's radargram (module doc) as the detector's image, mapped back to its pixels."""
    from pipelines.readers.bscan import image_to_bscan

    pic = read_picture(path)
    rect = find_radargram(pic.gray)
    img = np.ascontiguousarray(rect.crop(pic.gray))
    full = pic.gray.shape
    return DetectorInput(img, image_crop(full, rect.col0, rect.row0), "image", (full[1], full[0]), None, None, None,
                         image_to_bscan(img), radargram=rect.box, warnings=pic.warnings)


def _is_field_npz(path: Path) -> bool:
    """An acgpr field .npz (``acgpr convert`` output) holds ``format`` and ``metadata`` beside ``traces``."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            names = {n[:-4] for n in z.namelist() if n.endswith(".npy")}
    except (OSError, zipfile.BadZipFile):
        return False
    return {"traces", "format", "metadata"} <= names


def expand_inputs(paths: list[Path]) -> list[Path]:
    """Files to detect on: each file as given, each directory's readable files (sorted, not
    recursive; a pulseEKKO .HD or MALA .rad beside its data file is not counted twice)."""
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            files = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in READABLE_SUFFIXES
                           and q.suffix.lower() not in (".hd", ".rad"))
            if not files:
                raise ArtefactError(f"{p}: a directory without B-scan files ({', '.join(READABLE_SUFFIXES)})")
            out.extend(files)
        else:
            out.append(p)
    return out
