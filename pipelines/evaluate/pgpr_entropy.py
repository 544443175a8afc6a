"""The paper's entropy detector and the simulation-trained classifier scored on P-GPR (real
1.6 GHz B-scans, YOLO boxes of class 0 = steel (rebar), 1 = pipe): hit rates against a chance
baseline, pipe-vs-steel accuracy against the majority (docs/design.md section 9). Nothing is
fitted or chosen on P-GPR: it is a test set. Pipe-vs-steel reads "metal" as steel and every
other material as pipe (P-GPR's pipes are PPR and PVC, non-metal). :func:`plot_pgpr_examples`
draws a few images with their labelled and detected boxes. The learned detector's P-GPR
metrics are :func:`pipelines.evaluate.experiments.learned_detector_pgpr`.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..artefacts import ArtefactError
from ..artefacts import save_png as _save_png
from ..plotting import new_figure as _figure
from ..roi.detector import RoiDetectorConfig, detect_rois, roi_reward
from ..readers.pgpr import read_yolo_rows
from ..readers.bscan import load_bscan
from ..vocabulary import DETECTOR_CLASSES, IMAGE_SUFFIXES
from ..roi.metrics import apex_hit, box_iou

from pipelines.classifier.entropy_inference import (PGPR_TIME_WINDOW, class_probabilities, classifier_crops, draw_box,
                                                    show_bscan)

__all__ = ["IOU_MATCH", "yolo_box", "read_yolo_labels", "pgpr_files", "evaluate_pgpr",
           "plot_pgpr_examples"]

Box = tuple[int, int, int, int]

IOU_MATCH = 0.3  # IoU at which a detected box matches a labelled one
METAL = "metal"


# ----------------------------------------------------------------------------- P-GPR


def yolo_box(cx: float, cy: float, w: float, h: float, width: int, height: int) -> Box:
    """A YOLO box (centre and size, normalised to the image) as (trace0, sample0, trace1,
    sample1) in pixels, ends exclusive: traces = columns (x), samples = rows (y). Edges are
    rounded outwards and clipped to the image; the box keeps at least one pixel."""
    eps = 1e-6  # pixels: 0.55 * 200 is 110.00000000000001, not a reason to widen the box
    x0 = max(0, min(width - 1, int(math.floor((cx - w / 2) * width + eps))))
    y0 = max(0, min(height - 1, int(math.floor((cy - h / 2) * height + eps))))
    x1 = max(x0 + 1, min(width, int(math.ceil((cx + w / 2) * width - eps))))
    y1 = max(y0 + 1, min(height, int(math.ceil((cy + h / 2) * height - eps))))
    return x0, y0, x1, y1


def read_yolo_labels(path: str | Path, width: int, height: int) -> list[tuple[int, Box, tuple[float, float]]]:
    """Labels of one image (:func:`pipelines.readers.pgpr.read_yolo_rows`): (class id, box in
    whole pixels (:func:`yolo_box`), centre (trace, sample) in pixels)."""
    return [(int(c), yolo_box(cx, cy, w, h, width, height), (cx * width, cy * height))
            for c, cx, cy, w, h in read_yolo_rows(path).tolist()]


def pgpr_files(root: str | Path, split: str = "val") -> list[tuple[Path, Path]]:
    """(image, label file) pairs of a P-GPR split ("train", "val", "test") or "all" of them,
    sorted by name."""
    root = Path(root)
    if not root.is_dir():
        raise ArtefactError(f"{root}: no P-GPR dataset directory here")
    splits = [s for s in ("train", "val", "test") if (root / s / "images").is_dir()] if split == "all" else [split]
    if not splits:
        raise ArtefactError(f"{root}: no train/val/test image folders (not a P-GPR root?)")
    pairs = []
    for s in splits:
        images = root / s / "images"
        if not images.is_dir():
            raise ArtefactError(f"{images}: no such P-GPR split folder (split '{s}')")
        for img in sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            pairs.append((img, root / s / "labels" / (img.stem + ".txt")))
    if not pairs:
        raise ArtefactError(f"{root}: no images in split '{split}'")
    return pairs


def _rate(hits: list[bool]) -> float | None:
    return float(np.mean(hits)) if hits else None


def _auc(scores_pos: np.ndarray, scores_neg: np.ndarray) -> float | None:
    """Area under the ROC curve of ``scores`` ranking positives above negatives (ties 1/2)."""
    if scores_pos.size == 0 or scores_neg.size == 0:
        return None
    from scipy.stats import rankdata

    ranks = rankdata(np.concatenate([scores_pos, scores_neg]))
    n_p, n_n = scores_pos.size, scores_neg.size
    return float((ranks[:n_p].sum() - n_p * (n_p + 1) / 2) / (n_p * n_n))


def _match_stats(labels: list[tuple[int, Box, tuple[float, float]]], boxes: list[Box], iou_threshold: float) -> dict:
    """Per label: found by centre / by IoU, best IoU; per detected box: matched by centre / IoU
    and the classes it matched."""
    lab_centre, lab_iou, lab_best = [], [], []
    for _, lb, (cx, cy) in labels:
        ious = [box_iou(d, lb) for d in boxes]
        lab_centre.append(any(apex_hit(d, cx, cy) for d in boxes))
        lab_iou.append(any(v >= iou_threshold for v in ious))
        lab_best.append(max(ious) if ious else 0.0)
    det_centre, det_iou, det_cls_centre, det_cls_iou = [], [], [], []
    for d in boxes:
        c = {cls for cls, _, (cx, cy) in labels if apex_hit(d, cx, cy)}
        i = {cls for cls, lb, _ in labels if box_iou(d, lb) >= iou_threshold}
        det_centre.append(bool(c))
        det_iou.append(bool(i))
        det_cls_centre.append(c)
        det_cls_iou.append(i)
    return {"lab_centre": lab_centre, "lab_iou": lab_iou, "lab_best": lab_best, "det_centre": det_centre,
            "det_iou": det_iou, "det_cls_centre": det_cls_centre, "det_cls_iou": det_cls_iou}


def _random_boxes(boxes: list[Box], width: int, height: int, rng: np.random.Generator) -> list[Box]:
    """The same boxes (sizes) at uniformly random positions in the image: the chance level."""
    out = []
    for tr0, s0, tr1, s1 in boxes:
        w, h = tr1 - tr0, s1 - s0
        x = int(rng.integers(0, width - w + 1))
        y = int(rng.integers(0, height - h + 1))
        out.append((x, y, x + w, y + h))
    return out


def _detection_summary(records: list[dict], iou_threshold: float) -> dict:
    """Hit rates (per class and all), precision and detection counts over image records."""
    def labs(key, cls=None):
        return [h for r in records for (c, _, _), h in zip(r["labels"], r["stats"][key]) if cls is None or c == cls]

    def dets(key):
        return [h for r in records for h in r["stats"][key]]

    out: dict[str, Any] = {"n_images": len(records), "n_detections": sum(len(r["boxes"]) for r in records),
                           "images_without_detection": sum(1 for r in records if not r["boxes"])}
    out["detections_per_image"] = out["n_detections"] / max(1, len(records))
    for name, key in (("hit_rate_centre", "lab_centre"), ("hit_rate_iou", "lab_iou"), ("mean_best_iou", "lab_best")):
        out[name] = {"all": _rate(labs(key)), **{DETECTOR_CLASSES[c]: _rate(labs(key, c)) for c in (0, 1)}}
    for name, key, ckey in (("precision_centre", "det_centre", "det_cls_centre"),
                            ("precision_iou", "det_iou", "det_cls_iou")):
        n_det = out["n_detections"]
        sets = dets(ckey)
        out[name] = {"all": _rate(dets(key)),
                     **{f"matches_{DETECTOR_CLASSES[c]}": (sum(1 for s in sets if c in s) / n_det if n_det else None)
                        for c in (0, 1)}}
    out["iou_threshold"] = iou_threshold
    return out


def evaluate_pgpr(root: str | Path, detector_config: RoiDetectorConfig, classifier, meta: dict | None,
                  split: str = "val", max_rois: int = 5, a: float = 1.0, b: float = 1.0,
                  iou_threshold: float = IOU_MATCH, limit: int | None = None, chance_draws: int = 20, seed: int = 0,
                  keep_images: bool = True) -> dict:
    """Score the detector and the classifier on a P-GPR split (module doc); nothing is tuned.

    root: the P-GPR directory (``train/``, ``val/`` with ``images/`` and ``labels/``);
    detector_config, a, b: the calibrated detector and its reward weights (``build-roi``);
    classifier, meta: the trained classifier and its metadata (``meta["classes"]``); None
    skips classification. split: "train", "val", "test" or "all"; limit: first N images only.
    Each image is read with :func:`~pipelines.readers.bscan.load_bscan` (columns = traces,
    rows = samples; global-median zero) with dt = 8 ns / height, and searched for up to
    ``max_rois`` RoIs with :func:`~pipelines.roi.detector.detect_rois`.

    Detection: a labelled box is *found by centre* when some detected box contains its
    centre, *found by IoU* when some detected box has IoU >= ``iou_threshold`` with it;
    hit rates per class (steel, pipe) and overall. Precision: the fraction of detected boxes
    that contain some label's centre (or reach the IoU), with the fractions matching a steel
    and a pipe label. ``chance``: the same metrics for the same detected boxes placed at
    uniformly random positions in their images (mean of ``chance_draws`` seeded draws): what
    the box sizes alone would score.

    Classification: every labelled box's crop (cut as in training, :func:`classifier_crops`)
    is classified; predicted "metal" = steel, any other material = pipe. Accuracy,
    balanced accuracy, per-class recall, the majority-class baseline, the AUC of p(metal)
    for steel against pipe (threshold-free), the 2 x 2 confusion matrix (rows true
    steel/pipe, columns predicted steel/pipe) and the 2 x N matrix over the classifier's
    materials. ``per_source``: the same headline numbers per file-name prefix (P-GPR's two
    devices are "AIR" and "IECAS"). Returns a JSON-ready dict (``images`` holds per-image
    labels and detections when ``keep_images``).
    """
    start = time.perf_counter()
    pairs = pgpr_files(root, split)
    if limit is not None:
        pairs = pairs[: int(limit)]
    classes: tuple[str, ...] = tuple((meta or {}).get("classes", ()))
    if classifier is not None and METAL not in classes:
        raise ArtefactError(f"the classifier's classes ({', '.join(classes) or 'none'}) have no '{METAL}': "
                            f"pipe-vs-steel needs it")
    rng = np.random.default_rng(seed)
    records, chance_records, crops, crop_true, crop_rec = _scan_images(
        pairs, detector_config, classifier, meta, max_rois, a, b, iou_threshold, chance_draws, rng)

    detection = _detection_summary(records, iou_threshold)
    if chance_draws:
        detection["chance"] = _chance_summary(chance_records, iou_threshold, chance_draws)
    out: dict[str, Any] = {
        "dataset": "P-GPR", "root": str(root), "split": split, "n_images": len(records),
        "n_labels": _label_counts(records), "max_rois": max_rois, "time_window_s": PGPR_TIME_WINDOW,
        "detection": detection,
    }
    true = np.asarray(crop_true, dtype=np.int64)
    classification, pred_pipe = _classify_crops(classifier, crops, classes, true, records, crop_rec)
    out["classification"] = classification
    out["per_source"] = _per_source(records, iou_threshold, classification, pred_pipe, true, crop_rec)
    if keep_images:
        out["images"] = [{"file": r["file"], "width": r["width"], "height": r["height"],
                          "labels": [{"class": DETECTOR_CLASSES[c], "box": list(bx)} for c, bx, _ in r["labels"]],
                          "detections": [{"box": list(bx), "r_i": ri} for bx, ri in zip(r["boxes"], r["r_i"])],
                          "predicted": r["predicted"]} for r in records]
    out["seconds"] = time.perf_counter() - start
    return out


def _scan_images(pairs: list[tuple[Path, Path]], detector_config: RoiDetectorConfig, classifier, meta: dict | None,
                 max_rois: int, a: float, b: float, iou_threshold: float, chance_draws: int,
                 rng: np.random.Generator) -> tuple[list[dict], list[list[dict]], list[np.ndarray], list[int], list[int]]:
    """Detect RoIs in every (image, label file) of ``pairs`` and cut the labelled boxes' crops.
    Returns (per image a record: file, source, size, labels, detected boxes, their r_i, match
    stats, an empty "predicted" list; per chance draw the same records with the boxes at random
    positions (``rng``, image by image and draw by draw); the crop batches (with a classifier);
    each crop's true class id; each crop's record index)."""
    records: list[dict] = []
    chance_records: list[list[dict]] = [[] for _ in range(chance_draws)]
    crops, crop_true, crop_rec = [], [], []
    for img_path, lab_path in pairs:
        bscan, _, _ = load_bscan(img_path)
        width, height = bscan.shape  # traces = columns, samples = rows
        labels = read_yolo_labels(lab_path, width, height)
        dt = PGPR_TIME_WINDOW / height
        results = detect_rois(bscan, dt, detector_config, max_rois=max_rois)
        boxes = [r.box for r in results]
        rec = {"file": str(img_path), "source": img_path.stem.split("_")[0], "width": width, "height": height,
               "labels": labels, "boxes": boxes, "r_i": [roi_reward(r, a=a, b=b) for r in results],
               "stats": _match_stats(labels, boxes, iou_threshold), "predicted": []}
        records.append(rec)
        for k in range(chance_draws):
            rb = _random_boxes(boxes, width, height, rng)
            chance_records[k].append({"labels": labels, "boxes": rb, "stats": _match_stats(labels, rb, iou_threshold)})
        if classifier is not None and labels:
            crops.append(classifier_crops(bscan, dt, detector_config, meta, [lb for _, lb, _ in labels]))
            crop_true += [c for c, _, _ in labels]
            crop_rec += [len(records) - 1] * len(labels)
    return records, chance_records, crops, crop_true, crop_rec


def _chance_summary(chance_records: list[list[dict]], iou_threshold: float, chance_draws: int) -> dict:
    """The mean over the chance draws of each hit rate and precision (None where undefined)."""
    draws = [_detection_summary(cr, iou_threshold) for cr in chance_records]
    chance = {k: {kk: (float(np.mean([d[k][kk] for d in draws])) if draws[0][k][kk] is not None
                       else None) for kk in draws[0][k]}
              for k in ("hit_rate_centre", "hit_rate_iou", "precision_centre", "precision_iou")}
    chance["draws"] = chance_draws
    return chance


def _label_counts(records: list[dict]) -> dict[str, int]:
    """Labelled boxes per class name, and "all"."""
    n_lab = {DETECTOR_CLASSES[c]: sum(1 for r in records for (cc, _, _) in r["labels"] if cc == c) for c in (0, 1)}
    n_lab["all"] = n_lab["steel"] + n_lab["pipe"]
    return n_lab


def _classify_crops(classifier, crops: list[np.ndarray], classes: tuple[str, ...], true: np.ndarray,
                    records: list[dict], crop_rec: list[int]) -> tuple[dict | None, np.ndarray]:
    """Classify the crops (appending each prediction to its image record's "predicted").
    Returns (the classification summary, or None without a classifier or crops; per crop
    whether it was predicted a pipe, i.e. not metal: bool (n_crops,))."""
    if classifier is None or not crops:
        return None, np.zeros(0, dtype=bool)
    probs = class_probabilities(classifier, np.concatenate(crops))
    if probs.shape[1] != len(classes):
        raise ArtefactError(f"the classifier gives {probs.shape[1]} classes but its metadata names "
                            f"{len(classes)} ({', '.join(classes)})")
    metal = classes.index(METAL)
    arg = probs.argmax(axis=1)
    pred_pipe = arg != metal
    for i, r in enumerate(crop_rec):
        records[r]["predicted"].append({"material": classes[int(arg[i])], "p_metal": float(probs[i, metal])})
    return _classification_summary(true, pred_pipe, probs, arg, classes, metal), pred_pipe


def _per_source(records: list[dict], iou_threshold: float, classification: dict | None, pred_pipe: np.ndarray,
                true: np.ndarray, crop_rec: list[int]) -> dict[str, Any]:
    """The headline detection numbers (and pipe-vs-steel accuracy) per file-name prefix."""
    per_source: dict[str, Any] = {}
    for src in sorted({r["source"] for r in records}):
        sub = [r for r in records if r["source"] == src]
        d = _detection_summary(sub, iou_threshold)
        entry = {"n_images": len(sub), "hit_rate_centre": d["hit_rate_centre"], "hit_rate_iou": d["hit_rate_iou"],
                 "precision_centre": d["precision_centre"]["all"], "precision_iou": d["precision_iou"]["all"]}
        if classification is not None:
            idx = np.array([records[r]["source"] == src for r in crop_rec])
            if idx.any():
                correct = pred_pipe[idx] == (true[idx] == 1)
                entry["pipe_vs_steel_accuracy"] = float(correct.mean())
                entry["n_crops"] = int(idx.sum())
        per_source[src] = entry
    return per_source


def _classification_summary(true: np.ndarray, pred_pipe: np.ndarray, probs: np.ndarray, arg: np.ndarray,
                            classes: tuple[str, ...], metal: int) -> dict:
    is_pipe = true == 1
    conf = [[int(np.sum(~is_pipe & ~pred_pipe)), int(np.sum(~is_pipe & pred_pipe))],
            [int(np.sum(is_pipe & ~pred_pipe)), int(np.sum(is_pipe & pred_pipe))]]
    recall = {"steel": _rate(list(~pred_pipe[~is_pipe])), "pipe": _rate(list(pred_pipe[is_pipe]))}
    valid = [v for v in recall.values() if v is not None]
    mat = [[int(np.sum((true == t) & (arg == j))) for j in range(len(classes))] for t in (0, 1)]
    from ..classifier.reward import confidence_reward

    r_m = np.asarray(confidence_reward(probs))
    return {
        "n": int(true.size),
        "accuracy": float(np.mean(pred_pipe == is_pipe)),
        "balanced_accuracy": float(np.mean(valid)) if valid else None,
        "recall": recall,
        "majority_baseline": float(max(is_pipe.mean(), 1 - is_pipe.mean())),
        "auc_p_metal_steel_vs_pipe": _auc(probs[~is_pipe, metal], probs[is_pipe, metal]),
        "confusion": {"rows_true": list(DETECTOR_CLASSES), "columns_predicted": list(DETECTOR_CLASSES), "matrix": conf},
        "material_confusion": {"rows_true": list(DETECTOR_CLASSES), "columns_predicted": list(classes), "matrix": mat},
        "mean_p_metal": {"steel": float(probs[~is_pipe, metal].mean()) if (~is_pipe).any() else None,
                         "pipe": float(probs[is_pipe, metal].mean()) if is_pipe.any() else None},
        "mean_confidence_r_m": float(r_m.mean()),
        "mapping": f"predicted '{METAL}' = steel, any other material = pipe",
    }


def plot_pgpr_examples(result: dict, out: str | Path, n: int = 4) -> Path:
    """A few P-GPR images of an :func:`evaluate_pgpr` result (kept ``images``), evenly spread
    over its list: labelled steel boxes (cyan, dashed), labelled pipe boxes (lime) and
    detected RoIs (red). The images are shown as read (global-median zero)."""
    images = result.get("images") or []
    if not images:
        raise ValueError("the result holds no per-image records (run evaluate_pgpr with keep_images=True)")
    n = max(1, min(int(n), len(images)))
    picks = [images[int(i)] for i in np.linspace(0, len(images) - 1, n).round().astype(int)]
    fig = _figure(11.0, 2.6 * n + 0.4)
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    for ax, rec in zip(axes, picks):
        bscan, _, _ = load_bscan(rec["file"])
        show_bscan(ax, bscan)
        for lab in rec["labels"]:
            steel = lab["class"] == "steel"
            draw_box(ax, tuple(lab["box"]), "cyan" if steel else "lime", "--" if steel else "-", lw=1.2)
        for det in rec["detections"]:
            draw_box(ax, tuple(det["box"]), "red", "-", lw=1.6)
        ax.set_xlim(-0.5, rec["width"] - 0.5)
        ax.set_ylim(rec["height"] - 0.5, -0.5)
        n_pipe = sum(1 for lab in rec["labels"] if lab["class"] == "pipe")
        ax.set_title(f"{Path(rec['file']).name}: {len(rec['labels']) - n_pipe} steel (cyan dashed), {n_pipe} pipe "
                     f"(lime) labels; {len(rec['detections'])} detected RoI(s) (red)", fontsize=8)
        ax.tick_params(labelsize=6)
        ax.set_ylabel("sample", fontsize=7)
    axes[-1].set_xlabel("trace (image column)", fontsize=7)
    fig.tight_layout()
    return _save_png(fig, Path(out))
