"""Cut an RoI out of a B-scan and turn it into the classifier's 64 x 64 input (docs/design.md section 6).

A crop has one or more planes (:data:`CROP_PLANES`, ``classifier.channels``), each 64 x 64
with time down the rows and traces across the columns, float32 in [0, 1], 0.5 = no signal:

- ``"shape"``: the cut scaled to its own peak, x / (2 max|x|) + 0.5 (:func:`to_grayscale`, the
  paper's grayscale; the polarity survives, the echo's strength does not);
- ``"amplitude"``: the same cut's amplitudes relative to the B-scan's direct wave,
  a = x / r with r = :func:`direct_wave_reference` of the *raw* B-scan (the signed largest
  sample of its DC-removed mean trace: the direct / surface wave, the reference
  :mod:`pipelines.classifier.separability` reads amplitudes against), compressed by
  :func:`amplitude_plane`: 0.5 + 0.5 sign(a) max(0, 1 + 20 log10|a| / D), D =
  :data:`AMPLITUDE_RANGE_DB` (100 dB). 1 is the direct wave's peak with its polarity
  (stronger is clipped there), 0 that peak reversed, 0.5 anything at or below -100 dB. The
  cut is resampled to 64 x 64 before it is compressed (an area average of amplitudes).

Rows (:data:`CROP_ROWS`, ``classifier.crop_rows``): ``"resize"`` resizes the box's samples into
64 rows (cv2 INTER_AREA; a 15-60 ns box gets ~1 ns a row); ``"stored"`` takes 64 consecutive
stored samples of the cut B-scan starting :data:`STORED_LEAD` samples above the box's top
(samples past the record's ends are zeros, no signal), so one row is one stored sample. The
columns are the box's traces resized to 64 (INTER_AREA) in both; the rows of a "stored" crop
are never resampled.

One plane gives a (64, 64) crop (today's crop exactly for the default ``("shape",)`` /
``"resize"``), several give (n_planes, 64, 64) in the order named.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipelines.config.perception import CROP_PLANES, CROP_ROWS, check_crop_layout

CROP_SIZE = 64
#: Dynamic range (dB below the direct wave's peak) of the "amplitude" plane.
AMPLITUDE_RANGE_DB = 100.0
#: Stored samples above the box's top where a "stored"-rows crop starts.
STORED_LEAD = 8

__all__ = ["AMPLITUDE_RANGE_DB", "CROP_PLANES", "CROP_ROWS", "CROP_SIZE", "STORED_LEAD", "CropSpec",
           "amplitude_plane", "direct_wave_reference", "roi_crop", "to_grayscale"]


@dataclass(frozen=True)
class CropSpec:
    """What a classifier crop holds: ``planes`` (names of :data:`CROP_PLANES`, in order) and
    ``rows`` (one of :data:`CROP_ROWS`); built from ``classifier.channels`` /
    ``classifier.crop_rows`` (:meth:`from_config`) and recorded in ``classifier.json``
    (:meth:`meta`, :meth:`from_meta`), so a run's perceptor cuts what its classifier trained on."""

    planes: tuple[str, ...] = ("shape",)
    rows: str = "resize"

    def __post_init__(self):
        check_crop_layout(tuple(self.planes) if isinstance(self.planes, list) else self.planes, self.rows)
        object.__setattr__(self, "planes", tuple(self.planes))

    @property
    def n_planes(self) -> int:
        return len(self.planes)

    @property
    def needs_reference(self) -> bool:
        """Whether a crop needs the raw B-scan's :func:`direct_wave_reference`."""
        return "amplitude" in self.planes

    def shape(self, size: int = CROP_SIZE) -> tuple[int, ...]:
        """One crop's array shape: (size, size) for one plane, (n_planes, size, size) for several."""
        return (size, size) if self.n_planes == 1 else (self.n_planes, size, size)

    @classmethod
    def from_config(cls, ccfg) -> "CropSpec":
        """The spec of a :class:`pipelines.config.ClassifierConfig`."""
        return cls(tuple(ccfg.channels), ccfg.crop_rows)

    def meta(self) -> dict:
        """The ``classifier.json`` ``crop`` entries that say how crops are cut."""
        return {"channels": list(self.planes), "crop_rows": self.rows, "amplitude_range_db": AMPLITUDE_RANGE_DB,
                "stored_lead": STORED_LEAD}

    @classmethod
    def from_meta(cls, crop: dict | None) -> "CropSpec":
        """The spec a ``classifier.json`` ``crop`` entry records; an older file without
        ``channels`` / ``crop_rows`` means the defaults (its crops were cut so). ValueError for
        a bad entry, or constants this acgpr does not cut with."""
        crop = crop or {}
        spec = cls(tuple(crop.get("channels", ("shape",))), crop.get("crop_rows", "resize"))
        for key, mine in (("amplitude_range_db", AMPLITUDE_RANGE_DB), ("stored_lead", STORED_LEAD)):
            if key in crop and float(crop[key]) != float(mine):
                raise ValueError(f"crop.{key} = {crop[key]} but this acgpr cuts crops with {mine}")
        return spec


def to_grayscale(bscan: np.ndarray) -> np.ndarray:
    """Map amplitudes to [0, 1] symmetrically about zero (0.5 = no signal), as a GPR display
    does: x / (2 max|x|) + 0.5. Keeps the polarity of reflections. float32, same shape."""
    x = np.asarray(bscan, dtype=np.float32)
    peak = float(np.abs(x).max())
    if peak == 0.0:
        return np.full_like(x, 0.5)
    return x / (2.0 * peak) + 0.5


def direct_wave_reference(bscan: np.ndarray) -> float:
    """The amplitude reference of a raw B-scan (n_traces, n_samples): the signed largest
    sample of its DC-removed mean trace (each trace's mean over time removed, then the mean
    over traces): the direct / surface wave every trace shares. 0.0 for an empty or flat B-scan."""
    raw = np.asarray(bscan, dtype=np.float64)
    if raw.ndim != 2 or raw.size == 0:
        return 0.0
    mean = (raw - raw.mean(axis=1, keepdims=True)).mean(axis=0)
    return float(mean[int(np.argmax(np.abs(mean)))])


def amplitude_plane(x: np.ndarray, reference: float, range_db: float = AMPLITUDE_RANGE_DB) -> np.ndarray:
    """Amplitudes ``x`` relative to the signed ``reference`` r, a = x / r, as
    0.5 + 0.5 sign(a) max(0, 1 + 20 log10|a| / range_db), clipped to [0, 1] (module doc).
    All 0.5 when r is 0 (no reference, nothing to compare with). float32, same shape."""
    x = np.asarray(x, dtype=np.float64)
    if reference == 0.0 or not np.isfinite(reference):
        return np.full(x.shape, 0.5, dtype=np.float32)
    a = x / float(reference)
    mag = np.abs(a)
    with np.errstate(divide="ignore"):
        level = np.where(mag > 0, 1.0 + 20.0 * np.log10(np.where(mag > 0, mag, 1.0)) / float(range_db), 0.0)
    return (0.5 + 0.5 * np.sign(a) * np.clip(level, 0.0, 1.0)).astype(np.float32)


def _cut(x: np.ndarray, box, rows: str, size: int) -> np.ndarray:
    """The (traces, samples) block a crop is made of: the box, or with ``rows="stored"`` the
    box's traces over ``size`` samples from ``STORED_LEAD`` above its top, zero-padded past the
    record's ends."""
    if box is None:
        t0, s0, t1, s1 = 0, 0, x.shape[0], x.shape[1]
    else:
        t0, s0, t1, s1 = (int(v) for v in box)
        if not (0 <= t0 < t1 <= x.shape[0] and 0 <= s0 < s1 <= x.shape[1]):
            raise ValueError(f"box {box} is outside the B-scan of shape {x.shape}")
    if rows == "resize":
        return x[t0:t1, s0:s1]
    start = s0 - STORED_LEAD
    out = np.zeros((t1 - t0, size), dtype=x.dtype)
    lo, hi = max(start, 0), min(start + size, x.shape[1])
    if hi > lo:
        out[:, lo - start:hi - start] = x[t0:t1, lo:hi]
    return out


def roi_crop(bscan: np.ndarray, box: tuple[int, int, int, int] | None, size: int = CROP_SIZE,
             spec: CropSpec | None = None, reference: float | None = None) -> np.ndarray:
    """The crop of the RoI ``box`` = (trace0, sample0, trace1, sample1) (exclusive ends) of
    ``bscan`` (n_traces, n_samples; the preprocessed B-scan), as ``spec`` says (default: one
    "shape" plane, rows resized): float32 (size, size), or (n_planes, size, size) for several
    planes, time down the rows (module doc). ``box=None`` uses the whole B-scan. ``reference``:
    the raw B-scan's :func:`direct_wave_reference`, needed by the "amplitude" plane."""
    spec = spec if spec is not None else CropSpec()
    x = np.asarray(bscan, dtype=np.float32)
    block = _cut(x, box, spec.rows, size)
    planes = []
    for name in spec.planes:
        if name == "shape":
            img = to_grayscale(block).T  # rows = time, columns = traces
            planes.append(cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA).astype(np.float32))
        else:
            if reference is None:
                raise ValueError("the amplitude plane needs the raw B-scan's direct-wave reference "
                                 "(pipelines.classifier.crops.direct_wave_reference)")
            lin = cv2.resize(np.ascontiguousarray(block.T, dtype=np.float32), (size, size),
                             interpolation=cv2.INTER_AREA)
            planes.append(amplitude_plane(lin, reference))
    return planes[0] if len(planes) == 1 else np.stack(planes)
