"""B-scans of any source as the detector's images, and its boxes back in the file's indices.

The shipped model saw P-GPR's geometry: 256 rows over 8 ns at 1.6 GHz, ~1.4 mm of line per
column (:mod:`.layout`). A B-scan from another file (n_traces, n_samples, with its dt, trace
spacing and antenna frequency where the header gives them) is resampled halfway, in log
scale, between P-GPR's seconds and metres and P-GPR's wavelengths: the rows span
8 ns x sqrt(1.6 GHz / f) of the record (8 ns when f is not known, the whole record when dt is
not known), the columns 1.4 mm x sqrt(1.6 GHz / f) of the line (one trace per column when the
spacing is not known). A target's hyperbola keeps its shape in seconds and metres, whatever the
antenna, while the wavelet's length goes as 1 / f: scaling by 1.6 GHz / f (the wavelet as
P-GPR's) makes a bar at a given cover look deeper and flatter at 2.6 GHz and shallower at 1 GHz
than P-GPR's, no scaling makes the wavelet 1.6x longer or shorter; the square root splits the
error (docs/results.md section 5, "Other instruments": measured on simulated rebar rows at
1-2.6 GHz, the three rules side by side). The rows start where the direct wave lands on
P-GPR's row for it (``direct_wave_row``: the record's strongest mean |amplitude| in its first
half of the window is taken as the direct wave; a pre-trigger longer or shorter than P-GPR's is
cut or padded with each trace's first sample); amplitudes become gray levels with
the simulation renderer's mapping (:func:`pipelines.detector.render.gray_map`, mid-gray 128,
the 99th percentile of |amplitude| below the direct wave at full scale). An 8-bit image is
taken as it is, or its radargram cropped out of a screenshot's frame
(:mod:`pipelines.readers.radargram`). :class:`ImageMapping` takes boxes back to (trace, sample)
of the file, for a picture its own pixels (column, row).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .layout import IMAGE_ROWS, TRAINED_COLUMN_SPACING, TRAINED_DIRECT_WAVE_ROW, TRAINED_FREQUENCY, TRAINED_WINDOW
from .render import DIRECT_WAVE_ROWS, gray_map

__all__ = ["ImageMapping", "bscan_image", "image_identity", "image_crop"]


@dataclass(frozen=True)
class ImageMapping:
    """Image pixel -> file index: trace = ``trace_offset`` + column x ``traces_per_column``,
    sample = ``sample_offset`` + row x ``samples_per_row``; ``n_traces``, ``n_samples`` of the
    file. The offsets are where a cropped picture's radargram starts in the file's picture
    (columns, rows; 0 for a picture taken whole and for B-scan files)."""

    traces_per_column: float
    samples_per_row: float
    n_traces: int
    n_samples: int
    trace_offset: float = 0.0
    sample_offset: float = 0.0

    def to_file(self, boxes: np.ndarray) -> np.ndarray:
        """Boxes (N, 4) image pixels (x0, y0, x1, y1) -> (trace0, sample0, trace1, sample1) of the
        file, clipped to it."""
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4) * np.array(
            [self.traces_per_column, self.samples_per_row, self.traces_per_column, self.samples_per_row])
        b += np.array([self.trace_offset, self.sample_offset, self.trace_offset, self.sample_offset])
        b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0, self.n_traces)
        b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0, self.n_samples)
        return b

    def to_image(self, boxes: np.ndarray) -> np.ndarray:
        """Boxes (N, 4) of the file (trace0, sample0, trace1, sample1) -> the image's pixels (x0, y0,
        x1, y1): :meth:`to_file` undone (not clipped)."""
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4) - np.array(
            [self.trace_offset, self.sample_offset, self.trace_offset, self.sample_offset])
        return b / np.array([self.traces_per_column, self.samples_per_row, self.traces_per_column,
                             self.samples_per_row])


def image_identity(image: np.ndarray) -> ImageMapping:
    """The mapping of an image taken as it is (one column per trace, one row per sample)."""
    return ImageMapping(1.0, 1.0, int(image.shape[1]), int(image.shape[0]))


def image_crop(shape: tuple[int, int], col0: int, row0: int) -> ImageMapping:
    """The mapping of a crop of a picture of ``shape`` (rows, columns) whose first pixel is the
    picture's (``row0``, ``col0``): one column per column, one row per row, shifted back."""
    return ImageMapping(1.0, 1.0, int(shape[1]), int(shape[0]), float(col0), float(row0))


def bscan_image(bscan: np.ndarray, dt: float | None = None, spacing: float | None = None,
                frequency: float | None = None, direct_wave_row: float | None = None
                ) -> tuple[np.ndarray, ImageMapping]:
    """A float B-scan (n_traces, n_samples) as a (256, W) uint8 image (module doc) and its mapping.
    ``direct_wave_row``: the image row the direct wave is moved to (None: the record's first
    sample is the first row; :data:`~.layout.TRAINED_DIRECT_WAVE_ROW` is P-GPR's)."""
    import cv2

    b = np.asarray(bscan, dtype=np.float64)
    n_tr, n_s = b.shape
    n_file = n_s
    scale_f = math.sqrt(TRAINED_FREQUENCY / frequency) if frequency and frequency > 0 else 1.0
    if dt and dt > 0:
        window = TRAINED_WINDOW * scale_f
        samples_per_row = window / dt / IMAGE_ROWS
    else:
        samples_per_row = n_s / IMAGE_ROWS
    start = 0
    if direct_wave_row is not None:
        head = max(2, min(n_s, int(round(samples_per_row * IMAGE_ROWS / 2))))
        direct = int(np.argmax(np.abs(b[:, :head]).mean(axis=0)))
        start = int(round(direct - direct_wave_row * samples_per_row))
        if start > 0:
            b = b[:, start:]
        elif start < 0:
            b = np.concatenate([np.repeat(b[:, :1], -start, axis=1), b], axis=1)
        n_s = b.shape[1]
    traces_per_column = (TRAINED_COLUMN_SPACING * scale_f / spacing) if spacing and spacing > 0 else 1.0
    n_cols = max(8, int(round(n_tr / traces_per_column)))
    traces_per_column = n_tr / n_cols
    rows_in_file = min(n_s, int(round(samples_per_row * IMAGE_ROWS)))
    part = b[:, :rows_in_file].T.astype(np.float32)  # (samples, traces)
    out_rows = max(1, min(IMAGE_ROWS, int(round(rows_in_file / samples_per_row))))
    img = cv2.resize(part, (n_cols, out_rows), interpolation=cv2.INTER_AREA if samples_per_row > 1 else
                     cv2.INTER_LINEAR)
    if out_rows < IMAGE_ROWS:  # a record shorter than the window: the rest is silence
        img = np.vstack([img, np.zeros((IMAGE_ROWS - out_rows, n_cols), np.float32)])
    below = int(np.argmax(np.abs(img).mean(axis=1))) + DIRECT_WAVE_ROWS
    ref = np.abs(img[below:]) if below < IMAGE_ROWS - 8 else np.abs(img)
    scale = float(np.percentile(ref, 99.0)) or float(np.abs(img).max()) or 1.0
    return gray_map(img, scale, 128.0), ImageMapping(traces_per_column, samples_per_row, n_tr, n_file,
                                                     sample_offset=float(start))
