"""The classifier's crop dataset: every B-scan of a generated dataset -> one 64 x 64 RoI crop.

For each stored B-scan (``pipelines.generate.dataset.BScanRecord``, (n_traces, n_samples)):

1. preprocess it exactly as the RoI detector does (``detector.preprocess``: DC and
   background removal, gain, ... as calibrated by ``build-roi``);
2. pick the box: ``crop_source="detected"`` runs :func:`pipelines.roi.detect_roi` (what the
   agent sees in the field); when the detector finds no RoI the ground-truth box is used
   instead and ``fallback`` is recorded; ``crop_source="truth"`` uses the ground-truth box
   (``truth["box_index"]`` = [trace0, trace1, sample0, sample1], inclusive, converted here
   to the (trace0, sample0, trace1, sample1) exclusive-end convention of the detector);
3. cut and resize with :func:`pipelines.classifier.crops.roi_crop` -> float32 (64, 64) in [0, 1]
   (or (n_planes, 64, 64) with several ``classifier.channels``; the planes and rows a
   :class:`~pipelines.classifier.crops.CropSpec` says, the "amplitude" plane read against the
   raw B-scan's direct wave).

Labels are indices into :data:`CLASSES` = ("metal", "pvc", "concrete").

The dataset is read shard by shard (``Dataset.records``) in a single pass and only the crops
(4 KB each at 64 x 64 float32) and a few metadata scalars per crop are kept, so a dataset
larger than memory works (the paper's 40,320 B-scans are ~165 MB of crops).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from pipelines.roi.detector import RoiDetectorConfig, RoiResult, detect_roi
from pipelines.roi.metrics import apex_hit, box_iou
from pipelines.roi.preprocess import PreprocessConfig, preprocess

from .crops import CROP_SIZE, CropSpec, direct_wave_reference, roi_crop
from .separability import BASELINE_FEATURES, FEATURES, crop_features
from pipelines.vocabulary import CLASSES

CROP_SOURCES: tuple[str, ...] = ("detected", "truth")

Box = tuple[int, int, int, int]

# Per-crop metadata columns (numpy arrays of length N), in the order they are written.
META_COLUMNS: tuple[str, ...] = (
    "scene_id", "split", "medium", "material", "fill", "surface", "frequency", "freq_index",
    "depth", "diameter", "sand", "clay", "in_window",
    "soil_eps",  # mean relative permittivity from the ground surface down to the pipe (truth travel time)
    "box_trace0", "box_sample0", "box_trace1", "box_sample1",  # the box cropped (exclusive ends)
    "box_traces", "box_samples", "box_area",  # its width (traces), height (samples), area (cells)
    "box_source",  # "detected" or "truth"
    "detector_found",  # the detector returned a box (False also when crop_source == "truth")
    "fallback",  # crop_source was "detected" but the detector found none: the truth box was used
    # physical features of the cropped box (the trivial baseline's inputs, pipelines.classifier.baselines):
    "crop_log_peak", "crop_polarity", "crop_onset",
    "apex_hit",  # the detector's box contains the true apex (False when it found none)
    "iou",  # IoU of the detector's box with the truth box (0 when none)
)


def truth_box(truth: dict) -> Box:
    """The ground-truth box as (trace0, sample0, trace1, sample1), exclusive ends, from the
    dataset's inclusive ``truth["box_index"]`` = [trace0, trace1, sample0, sample1]."""
    t0, t1, s0, s1 = (int(v) for v in np.asarray(truth["box_index"]).ravel()[:4])
    return (t0, s0, t1 + 1, s1 + 1)


def soil_permittivity(truth: dict, depth: float) -> float:
    """Mean relative permittivity of the ground between its surface and the pipe's top, from the
    ground truth: the one-way time tau = h / v (``depth_below_antenna`` h in m, ``velocity`` v
    in m/s) minus the time through the air gap h - depth at c, over the ``depth`` (m) below
    the surface: eps = (c (tau - (h - depth) / c) / depth)^2. Grass, water troughs and pavement
    layers above the pipe count at their share of the path. NaN when the truth lacks the fields."""
    from pipelines.physics.constants import C0

    try:
        h, v = float(truth["depth_below_antenna"]), float(truth["velocity"])
    except (KeyError, TypeError, ValueError):
        return float("nan")
    if not (depth > 0 and v > 0 and h >= depth):
        return float("nan")
    soil_time = h / v - (h - depth) / C0
    return float((C0 * soil_time / depth) ** 2)


def prepared_bscan(bscan: np.ndarray, dt: float, detector: RoiDetectorConfig) -> np.ndarray:
    """The B-scan preprocessed as ``detector`` preprocesses it (float64, same shape)."""
    b = np.asarray(bscan, dtype=np.float64)
    return preprocess(b, dt, detector.preprocess) if detector.preprocess is not None else b


def crops_from(prepared: np.ndarray, boxes, size: int = CROP_SIZE, spec: CropSpec | None = None,
               reference: float | None = None) -> np.ndarray:
    """The classifier's crops of boxes (exclusive ends) of a preprocessed B-scan
    (:func:`prepared_bscan`): float32 (n, size, size) in [0, 1], or (n, n_planes, size, size)
    with a several-plane ``spec`` (default: :class:`~pipelines.classifier.crops.CropSpec`'s).
    ``reference``: the raw B-scan's :func:`~pipelines.classifier.crops.direct_wave_reference`,
    which an "amplitude" plane needs. The one crop path: training (:func:`build_crops`), the
    survey perceptor and ``acgpr detect`` all cut here."""
    spec = spec if spec is not None else CropSpec()
    boxes = list(boxes)
    if not boxes:
        return np.zeros((0, *spec.shape(size)), dtype=np.float32)
    return np.stack([roi_crop(prepared, b, size, spec, reference) for b in boxes])


def crop_reference(bscan: np.ndarray, spec: CropSpec | None) -> float | None:
    """The raw ``bscan``'s direct-wave reference when ``spec`` has an "amplitude" plane, else None."""
    return direct_wave_reference(bscan) if spec is not None and spec.needs_reference else None


def classifier_input(bscan: np.ndarray, dt: float, detector: RoiDetectorConfig, box: Box | None = None,
                     size: int = CROP_SIZE, spec: CropSpec | None = None
                     ) -> tuple[np.ndarray, Box | None, RoiResult | None]:
    """What the classifier sees for one B-scan (n_traces, n_samples), sample interval dt (s).

    With ``box=None`` the detector is run and its box used; pass ``box`` (exclusive ends) to
    crop a given one instead. Returns (crop float32 (size, size) in [0, 1] (``spec``'s shape:
    (n_planes, size, size) for several planes), the box used or None when the detector found
    none (then the crop is None too), the detector's result or None when a box was given). Use
    this in every consumer (training, ``acgpr detect``, the survey environment) so they all see
    the same crops; ``spec`` is the classifier's (``classifier.json``'s crop entry).
    """
    result = None
    if box is None:
        result = detect_roi(bscan, dt, detector)
        box = result.box
        if box is None:
            return None, None, result
    crop = crops_from(prepared_bscan(bscan, dt, detector), [box], size, spec, crop_reference(bscan, spec))[0]
    return crop, box, result


@dataclass
class CropSet:
    """Crops of one split: ``crops`` float32 (N, size, size) in [0, 1] (or (N, n_planes,
    size, size)), ``labels`` int64 (N,)
    indices into :data:`CLASSES`, ``meta`` a dict of (N,) arrays (:data:`META_COLUMNS`);
    ``truth_crops``: the same B-scans cut with the truth box (only when asked for);
    ``features``: float64 (N, F) :func:`pipelines.classifier.separability.crop_features` of
    the truth box of every B-scan (the separability diagnostic), or None."""

    crops: np.ndarray
    labels: np.ndarray
    meta: dict[str, np.ndarray] = field(default_factory=dict)
    truth_crops: np.ndarray | None = None
    features: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def subset(self, mask: np.ndarray) -> "CropSet":
        return CropSet(self.crops[mask], self.labels[mask], {k: v[mask] for k, v in self.meta.items()},
                       None if self.truth_crops is None else self.truth_crops[mask],
                       None if self.features is None else self.features[mask])


class _Builder:
    """Accumulates crops and metadata rows of one split."""

    def __init__(self, keep_truth: bool = False):
        self.keep_truth = keep_truth
        self.truth_crops: list[np.ndarray] = []
        self.crops: list[np.ndarray] = []
        self.labels: list[int] = []
        self.rows: dict[str, list] = {k: [] for k in META_COLUMNS}
        self.features: list[np.ndarray] = []

    def add(self, crop: np.ndarray, label: int, row: dict, truth_crop: np.ndarray | None = None,
            features: np.ndarray | None = None) -> None:
        self.crops.append(crop.astype(np.float32, copy=False))
        if features is not None:
            self.features.append(features)
        if self.keep_truth:
            self.truth_crops.append(truth_crop.astype(np.float32, copy=False))
        self.labels.append(label)
        for k in META_COLUMNS:
            self.rows[k].append(row[k])

    def finish(self, shape: tuple[int, ...]) -> CropSet:
        crops = np.stack(self.crops) if self.crops else np.zeros((0, *shape), np.float32)
        meta = {k: np.asarray(v) for k, v in self.rows.items()}
        truth = None
        if self.keep_truth:
            truth = np.stack(self.truth_crops) if self.truth_crops else np.zeros((0, *shape), np.float32)
        feats = np.stack(self.features) if self.features and len(self.features) == len(self.crops) else None
        return CropSet(crops, np.asarray(self.labels, dtype=np.int64), meta, truth, feats)


def build_crops(dataset, detector: RoiDetectorConfig, crop_source: str = "detected",
                splits: Iterable[str] = ("train", "val", "test"), size: int = CROP_SIZE,
                on_record: Callable[[], None] | None = None,
                truth_crops_for: Iterable[str] = (), features: bool = False,
                spec: CropSpec | None = None) -> dict[str, CropSet]:
    """Crops of every B-scan of ``dataset`` (a :class:`pipelines.generate.dataset.Dataset`) in ``splits``,
    in one pass over the shards. Returns split -> :class:`CropSet` (empty ones included).

    detector: the (calibrated) detector config; crop_source: "detected" or "truth" (module
    doc); on_record: called once per B-scan read (progress); truth_crops_for: splits whose
    :class:`CropSet` also keeps the truth-box crop of every B-scan (``truth_crops``), to tell
    the classifier's errors from the detector's; features: also compute
    :func:`~pipelines.classifier.separability.crop_features` of every truth box; spec: the
    crops' planes and rows (default: one "shape" plane, rows resized).
    """
    spec = spec if spec is not None else CropSpec()
    if crop_source not in CROP_SOURCES:
        raise ValueError(f"crop_source must be one of {', '.join(CROP_SOURCES)}, got {crop_source!r}")
    keep = set(truth_crops_for)
    builders = {s: _Builder(s in keep) for s in splits}
    for rec in dataset.records():
        if on_record is not None:
            on_record()
        split = str(rec.scene["split"])
        if split not in builders:
            continue
        material = str(rec.scene["material"])
        if material not in CLASSES:
            raise ValueError(f"scene {rec.scene['scene_id']}: unknown material {material!r} "
                             f"(the classifier knows {', '.join(CLASSES)})")
        tbox = truth_box(rec.truth)
        result = detect_roi(rec.bscan, rec.dt, detector)
        found = result.box is not None
        if crop_source == "detected" and found:
            box, source = result.box, "detected"
        else:
            box, source = tbox, "truth"
        image = prepared_bscan(rec.bscan, rec.dt, detector)
        ref = crop_reference(rec.bscan, spec)
        crop = crops_from(image, [box], size, spec, ref)[0]
        truth_crop = None
        if split in keep:
            truth_crop = crop if box == tbox else crops_from(image, [tbox], size, spec, ref)[0]
        t0, s0, t1, s1 = (int(v) for v in box)
        row = {
            "scene_id": int(rec.scene["scene_id"]), "split": split, "medium": str(rec.scene["medium"]),
            "material": material, "fill": str(rec.scene["fill"]), "surface": str(rec.scene["surface"]),
            "frequency": float(rec.frequency), "freq_index": int(rec.freq_index),
            "depth": float(rec.scene["depth"]), "diameter": float(rec.scene["diameter"]),
            "sand": float(rec.scene["sand"]), "clay": float(rec.scene["clay"]),
            "in_window": bool(rec.truth.get("in_window", True)),
            "soil_eps": soil_permittivity(rec.truth, float(rec.scene["depth"])),
            "box_trace0": t0, "box_sample0": s0, "box_trace1": t1, "box_sample1": s1,
            "box_traces": t1 - t0, "box_samples": s1 - s0, "box_area": (t1 - t0) * (s1 - s0),
            "box_source": source, "detector_found": found,
            "fallback": crop_source == "detected" and not found,
            "apex_hit": apex_hit(result.box, float(rec.truth["apex_trace"]), float(rec.truth["apex_sample"])),
            "iou": box_iou(result.box, tbox),
        }
        crop_feats = crop_features(rec.bscan, image, box)
        row.update({f"crop_{name}": float(crop_feats[FEATURES.index(name)]) for name in BASELINE_FEATURES})
        feats = crop_features(rec.bscan, image, tbox) if features else None
        builders[split].add(crop, CLASSES.index(material), row, truth_crop, feats)
    return {s: b.finish(spec.shape(size)) for s, b in builders.items()}


def detector_config_from_dict(d: dict) -> RoiDetectorConfig:
    """Rebuild a :class:`RoiDetectorConfig` from ``dataclasses.asdict`` output (e.g. the
    ``detector`` entry of classifier.json); unknown keys are an error."""
    d = dict(d)
    pre = d.pop("preprocess", None)
    known = {f.name for f in dataclasses.fields(RoiDetectorConfig)}
    extra = set(d) - known
    if extra:
        raise ValueError(f"unknown detector field(s): {', '.join(sorted(extra))}")
    pre_cfg = None
    if pre is not None:
        pknown = {f.name for f in dataclasses.fields(PreprocessConfig)}
        pextra = set(pre) - pknown
        if pextra:
            raise ValueError(f"unknown preprocess field(s): {', '.join(sorted(pextra))}")
        pre_cfg = PreprocessConfig(**pre)
    return RoiDetectorConfig(**d, preprocess=pre_cfg)


__all__ = ["CLASSES", "CROP_SOURCES", "META_COLUMNS", "CropSet", "build_crops", "classifier_input", "crop_reference",
           "crops_from", "detector_config_from_dict", "prepared_bscan", "soil_permittivity", "truth_box"]
