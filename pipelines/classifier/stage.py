"""The ``train-classifier`` stage: data/<run>/scenes + data/<run>/roi/roi.json -> data/<run>/classifier/.

Outputs (DESIGN sections 2 and 6):

- ``model.pt``: ``torch.save`` of the :class:`MaterialCNN` state_dict only (load it with
  :func:`load_classifier`, which uses ``torch.load(..., weights_only=True)``);
- ``classifier.json``: class names, crop size, network sizes, the detector config used for
  the crops, the training config, the dataset manifest's sha256, the selected epoch;
- ``history.csv``: per epoch train/val loss and accuracy;
- ``metrics.json``: on the test split (the val split when the dataset has no test scenes,
  said in ``evaluated_split`` and ``note``): accuracy, per-class precision/recall, confusion
  matrix, metal-vs-non-metal accuracy, accuracy per medium / material / frequency / fill /
  surface, accuracy versus RoI size per medium and material (the paper's Fig. 9), PVC vs
  concrete accuracy per burial-depth bin (and per medium and depth bin), the detector's hit
  rates on the crops, and ``separability``: a logistic regression on physical features of
  the truth boxes (:mod:`pipelines.classifier.separability`), on the evaluated split and
  cross-validated by scene on train + val, to tell the data's limits from the network's;
  where physics blurs the classes (:mod:`pipelines.classifier.contrast`): PVC vs concrete per
  fill and, for solid pipes, per soil-permittivity band, metal vs non-metal per fill and
  diameter, and ``physics``: the pipes' reflection coefficients in the soils of every split
  and how far metal and non-metal echo amplitudes overlap; ``learning_curve``: the same
  network trained on fractions of the training scenes (``classifier.learning_curve``);
- ``confusion.png``, ``fig9_accuracy_vs_roi.png``, ``learning_curve.png``;
- ``manifest.json``: config, inputs (dataset manifest sha256, roi.json sha256), outputs,
  timings and counts. A current manifest skips the stage; ``force`` redoes it.

The scenes are split train/val/test by ``generate`` (by scene, stratified): every B-scan of a
scene, at every frequency, is in that scene's split. The epoch is selected on val only.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from pipelines.artefacts import (ArtefactError, read_stage_manifest, save_json, save_png, sha256_of, stage_is_current,
                                 write_stage_manifest)
from pipelines.config import ConfigError, PipelineConfig, config_dict
from pipelines.dataset import Dataset
from pipelines.roi.detector import RoiDetectorConfig

from .contrast import SOIL_BANDS, amplitude_overlap, contrast_table, soil_bands
from .crops import CROP_SIZE
from .data import CLASSES, CROP_SOURCES, build_crops, detector_config_from_dict
from .model import MaterialCNN
from .train import evaluate, train_classifier

STAGE = "train-classifier"
STAGE_DIR = "classifier"
ROI_JSON = Path("roi") / "roi.json"
MODEL = "model.pt"
META = "classifier.json"
HISTORY = "history.csv"
METRICS = "metrics.json"
CONFUSION_PNG = "confusion.png"
FIG9_PNG = "fig9_accuracy_vs_roi.png"
LEARNING_CURVE_PNG = "learning_curve.png"
OUTPUTS = (MODEL, META, HISTORY, METRICS, CONFUSION_PNG, FIG9_PNG, LEARNING_CURVE_PNG)

# Tests only: with this variable set to 1 and no roi.json, the stage uses RoiDetectorConfig()
# defaults (recorded as such in classifier.json and the manifest). Never set it for real runs.
TEST_DEFAULT_ROI_ENV = "ACGPR_TEST_DEFAULT_ROI"

AREA_BINS = 4  # Fig. 9: RoI-size bins (quantiles of the evaluated crops' box areas)
DEPTH_BINS = 4  # PVC vs concrete: equal bins over the generated depth range
DIAMETER_BINS = 3  # metal vs non-metal per fill: equal bins over the generated diameter range


# --- the detector --------------------------------------------------------------------------

def load_detector(run_dir: Path, dataset_sha256: str | None = None) -> tuple[RoiDetectorConfig, float, float, str]:
    """(detector config, a, b, roi.json sha256) of ``run_dir``'s build-roi stage; a detector
    calibrated on another dataset than ``dataset_sha256`` (the manifest's sha) is refused."""
    path = run_dir / ROI_JSON
    if not path.exists():
        if os.environ.get(TEST_DEFAULT_ROI_ENV) == "1":
            d = RoiDetectorConfig()
            return d, d.a, d.b, "defaults (test)"
        raise ArtefactError(f"{path}: no calibrated RoI detector; run `acgpr build-roi --run {run_dir.name}` first")
    try:
        from pipelines.roi.stage import load_roi_detector
    except ImportError as exc:
        raise ArtefactError(f"{path} exists but this acgpr cannot read it (no build-roi stage: {exc})") from exc
    detector, a, b = load_roi_detector(run_dir, dataset_sha256=dataset_sha256)
    return detector, float(a), float(b), sha256_of(path)


# --- metrics -------------------------------------------------------------------------------

def _acc(correct: np.ndarray) -> float | None:
    return float(correct.mean()) if correct.size else None


def metal_vs_nonmetal(pred: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Per crop (N,) bool: the prediction is right about metal vs non-metal (class indices)."""
    metal = CLASSES.index("metal")
    return (np.asarray(pred) == metal) == (np.asarray(labels) == metal)


def _group_accuracy(correct: np.ndarray, keys: np.ndarray) -> dict[str, dict]:
    out = {}
    for k in sorted(set(keys.tolist()), key=str):
        m = keys == k
        out[str(k)] = {"accuracy": _acc(correct[m]), "n": int(m.sum())}
    return out


def _freq_label(f: float) -> str:
    return f"{f / 1e6:g} MHz"


def _bin_labels(edges: np.ndarray, fmt: str) -> list[str]:
    return [f"[{fmt.format(lo)}, {fmt.format(hi)}{']' if i == len(edges) - 2 else ')'}"
            for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:]))]


def _digitize(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Bin index in [0, len(edges) - 2] (the last bin is closed)."""
    return np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)


def area_edges(areas: np.ndarray, n_bins: int = AREA_BINS) -> np.ndarray:
    """Bin edges of RoI areas (stored trace x sample cells): quantiles, duplicates dropped."""
    if areas.size == 0:
        return np.array([0.0, 1.0])
    edges = np.unique(np.round(np.quantile(areas.astype(np.float64), np.linspace(0, 1, n_bins + 1))))
    if edges.size < 2:
        edges = np.array([edges[0], edges[0] + 1.0])
    return edges


def classification_metrics(probs: np.ndarray, labels: np.ndarray, meta: dict[str, np.ndarray],
                           depth_range: tuple[float, float], media: tuple[str, ...] | None = None,
                           n_area_bins: int = AREA_BINS, n_depth_bins: int = DEPTH_BINS,
                           diameter_range: tuple[float, float] | None = None) -> dict:
    """All metrics of the module doc for probabilities (N, 3) against labels (N,); ``media``:
    the media of the Fig. 9 panels (default: those present), absent ones with n = 0."""
    n = int(labels.shape[0])
    pred = probs.argmax(1)
    correct = pred == labels
    k = len(CLASSES)
    cm = np.zeros((k, k), dtype=np.int64)
    np.add.at(cm, (labels, pred), 1)
    per_class = {}
    for i, name in enumerate(CLASSES):
        tp, support, predicted = int(cm[i, i]), int(cm[i].sum()), int(cm[:, i].sum())
        precision = tp / predicted if predicted else None
        recall = tp / support if support else None
        f1 = (2 * precision * recall / (precision + recall)
              if precision is not None and recall is not None and precision + recall > 0 else None)
        per_class[name] = {"precision": precision, "recall": recall, "f1": f1, "support": support}
    metal_ok = metal_vs_nonmetal(pred, labels)

    medium, material = meta["medium"], meta["material"]
    areas = meta["box_area"].astype(np.float64)
    edges = area_edges(areas, n_area_bins)
    area_bin = _digitize(areas, edges)
    fig9: dict[str, dict] = {}
    for med in (list(media) if media is not None else sorted(set(medium.tolist()))):
        fig9[med] = {}
        for mat in CLASSES:
            m = (medium == med) & (material == mat)
            fig9[med][mat] = [{"bin": j, "accuracy": _acc(correct[m & (area_bin == j)]),
                               "n": int((m & (area_bin == j)).sum())} for j in range(len(edges) - 1)]

    # PVC vs concrete: among PVC and concrete crops, the more probable of the two classes.
    ip, ic = CLASSES.index("pvc"), CLASSES.index("concrete")
    nm = (labels == ip) | (labels == ic)
    binary_pred = np.where(probs[:, ip] >= probs[:, ic], ip, ic)
    pc_ok = binary_pred == labels
    d_edges = np.linspace(float(depth_range[0]), float(depth_range[1]), n_depth_bins + 1)
    depth = meta["depth"].astype(np.float64)
    d_bin = _digitize(depth, d_edges)
    pvc_concrete_depth = []
    for j in range(n_depth_bins):
        m = nm & (d_bin == j)
        pvc_concrete_depth.append({"depth_m": [float(d_edges[j]), float(d_edges[j + 1])],
                                   "accuracy": _acc(pc_ok[m]), "n": int(m.sum()),
                                   "three_class_accuracy": _acc(correct[m])})
    pvc_concrete_medium_depth = {}
    for med in sorted(set(medium.tolist())):
        rows = []
        for j in range(n_depth_bins):
            m = nm & (d_bin == j) & (medium == med)
            rows.append({"depth_m": [float(d_edges[j]), float(d_edges[j + 1])], "accuracy": _acc(pc_ok[m]),
                         "n": int(m.sum())})
        pvc_concrete_medium_depth[str(med)] = rows
    pvc_concrete_depth_freq = {}
    for f in sorted(set(meta["frequency"].tolist())):
        rows = []
        for j in range(n_depth_bins):
            m = nm & (d_bin == j) & (meta["frequency"] == f)
            rows.append({"depth_m": [float(d_edges[j]), float(d_edges[j + 1])], "accuracy": _acc(pc_ok[m]),
                         "n": int(m.sum())})
        pvc_concrete_depth_freq[_freq_label(f)] = rows

    # Where physics blurs the classes (pipelines.classifier.contrast): PVC vs concrete by fill and, for solid
    # pipes, by the soil's permittivity band; metal vs non-metal by fill and diameter.
    fill = meta["fill"].astype(str)
    pvc_concrete_fill = _group_accuracy(pc_ok[nm], fill[nm])
    solid_nm = nm & (fill == "solid")
    pvc_concrete_band = None
    if "soil_eps" in meta:
        band = soil_bands(meta["soil_eps"].astype(np.float64))
        pvc_concrete_band = [{"band": label, "accuracy": _acc(pc_ok[solid_nm & (band == j)]),
                              "n": int((solid_nm & (band == j)).sum())} for j, label in enumerate(SOIL_BANDS)]
    diameter = meta["diameter"].astype(np.float64)
    dia_lo, dia_hi = diameter_range if diameter_range is not None else (
        (float(diameter.min()), float(diameter.max())) if n else (0.0, 1.0))
    dia_edges = np.linspace(dia_lo, dia_hi, DIAMETER_BINS + 1)
    dia_bin = _digitize(diameter, dia_edges)
    metal_fill_diameter = {}
    for f in sorted(set(fill.tolist())):
        metal_fill_diameter[f] = [{"diameter_m": [float(dia_edges[j]), float(dia_edges[j + 1])],
                                   "accuracy": _acc(metal_ok[(fill == f) & (dia_bin == j)]),
                                   "n": int(((fill == f) & (dia_bin == j)).sum())} for j in range(DIAMETER_BINS)]

    freq_labels = np.array([_freq_label(f) for f in meta["frequency"]]) if n else np.array([], dtype=str)
    detected = meta["box_source"] == "detected"
    return {
        "n": n,
        "accuracy": _acc(correct),
        "metal_vs_nonmetal_accuracy": _acc(metal_ok),
        "pvc_vs_concrete_accuracy": _acc(pc_ok[nm]),
        "per_class": per_class,
        "confusion_matrix": {"classes": list(CLASSES), "rows": "true class", "columns": "predicted class",
                             "counts": cm.tolist()},
        "per_medium": _group_accuracy(correct, medium),
        "per_material": _group_accuracy(correct, material),
        "per_frequency": _group_accuracy(correct, freq_labels),
        "per_fill": _group_accuracy(correct, meta["fill"]),
        "per_surface": _group_accuracy(correct, meta["surface"]),
        "per_medium_material": {med: _group_accuracy(correct[medium == med], material[medium == med])
                                for med in sorted(set(medium.tolist()))},
        "per_medium_frequency": {med: _group_accuracy(correct[medium == med], freq_labels[medium == med])
                                 for med in sorted(set(medium.tolist()))},
        "metal_vs_nonmetal_per_medium": _group_accuracy(metal_ok, medium),
        "metal_vs_nonmetal_per_fill": _group_accuracy(metal_ok, meta["fill"]),
        "metal_vs_nonmetal_per_medium_fill": {med: _group_accuracy(metal_ok[medium == med], meta["fill"][medium == med])
                                              for med in sorted(set(medium.tolist()))},
        "in_window": _group_accuracy(correct, np.where(meta["in_window"], "apex in window",
                                                       "apex after the window")),
        "by_crop": _group_accuracy(correct, np.where(detected & meta["apex_hit"], "detected, apex inside",
                                                     np.where(detected, "detected, apex outside",
                                                              "truth box (fallback or crop_source=truth)"))),
        "fig9_accuracy_vs_roi": {"dimension": "RoI box area in stored cells (traces x samples)",
                                 "bin_edges": edges.tolist(), "bin_labels": _bin_labels(edges, "{:g}"),
                                 "per_medium": fig9},
        "pvc_vs_concrete_per_depth": pvc_concrete_depth,
        "pvc_vs_concrete_per_depth_frequency": pvc_concrete_depth_freq,
        "pvc_vs_concrete_per_medium_depth": pvc_concrete_medium_depth,
        "pvc_vs_concrete_per_fill": pvc_concrete_fill,
        "pvc_vs_concrete_solid_per_soil_band": pvc_concrete_band,
        "metal_vs_nonmetal_per_fill_diameter": metal_fill_diameter,
        "detector": {"found_rate": _acc(meta["detector_found"]), "apex_hit_rate": _acc(meta["apex_hit"]),
                     "fallback_rate": _acc(meta["fallback"]),
                     "mean_iou": float(meta["iou"].mean()) if n else None},
    }


SEPARABILITY_KEYS = ("n", "accuracy", "metal_vs_nonmetal_accuracy", "pvc_vs_concrete_accuracy", "per_class",
                     "confusion_matrix", "per_medium", "per_fill", "metal_vs_nonmetal_per_medium",
                     "metal_vs_nonmetal_per_fill",
                     "pvc_vs_concrete_per_depth", "pvc_vs_concrete_per_medium_depth")
SEPARABILITY_FOLDS = 5


def separability_metrics(train, eval_set, depth_range: tuple[float, float], media=None, pool=None,
                         folds: int = SEPARABILITY_FOLDS) -> dict | None:
    """The separability diagnostic (:mod:`pipelines.classifier.separability`): a logistic
    regression on physical features of the truth boxes, fitted on ``train``, scored on
    ``eval_set`` (both :class:`CropSet` with ``features``); None without features.

    pool: a further CropSet (e.g. train + val) scored by ``folds``-fold cross-validation grouped
    by scene (every B-scan predicted by a model that never saw its scene): four to five times
    as many B-scans as the test split, for the per-medium-and-depth breakdown."""
    from .separability import FEATURES, fit_logistic, predict_logistic

    if train.features is None or eval_set.features is None or not len(train) or not len(eval_set):
        return None
    model = fit_logistic(train.features, train.labels, len(CLASSES))
    m = classification_metrics(predict_logistic(model, eval_set.features), eval_set.labels, eval_set.meta,
                               depth_range, media)
    out = {"what": "multinomial logistic regression on physical features of the ground-truth box "
                   "(fitted on the training split): does the data itself separate the classes?",
           "features": list(FEATURES), **{k: m[k] for k in SEPARABILITY_KEYS}}
    if pool is not None and pool.features is not None and len(pool) >= 2 * folds:
        scenes = np.unique(pool.meta["scene_id"])
        fold_of = {int(sc): i % folds for i, sc in enumerate(np.random.default_rng(0).permutation(scenes))}
        fold = np.array([fold_of[int(sc)] for sc in pool.meta["scene_id"]])
        probs = np.zeros((len(pool), len(CLASSES)))
        for f in range(folds):
            held = fold == f
            if held.any() and (~held).any():
                mdl = fit_logistic(pool.features[~held], pool.labels[~held], len(CLASSES))
                probs[held] = predict_logistic(mdl, pool.features[held])
        cv = classification_metrics(probs, pool.labels, pool.meta, depth_range, media)
        out["cross_validated"] = {"what": f"the same regression, {folds}-fold cross-validation grouped by scene "
                                          "on the training and validation splits (not the test split)",
                                  **{k: cv[k] for k in SEPARABILITY_KEYS}}
    return out


def physics_metrics(crops) -> dict:
    """The echo-contrast physics of every B-scan in ``crops`` (a CropSet with ``features``):
    :func:`~pipelines.classifier.contrast.contrast_table` per medium and
    :func:`~pipelines.classifier.contrast.amplitude_overlap` of the truth boxes' peaks."""
    from .separability import FEATURES

    out = {"what": ("normal-incidence reflection coefficients of the pipes' tops in the soil around them "
                    "(soil eps_r from the truth travel time) and how far the echo amplitude overlaps "
                    "between metal and non-metal pipes; all splits"),
           "contrast": contrast_table(crops.meta["soil_eps"].astype(np.float64), crops.meta["medium"])}
    if crops.features is not None:
        out["amplitude_overlap"] = amplitude_overlap(crops.features[:, FEATURES.index("log_peak")],
                                                     crops.labels == CLASSES.index("metal"), crops.meta["fill"])
    return out


def scene_subset(crops, fraction: float, seed: int) -> np.ndarray:
    """Boolean mask (N,) of the B-scans of a seeded ``fraction`` of each material's scenes in ``crops``
    (at least one scene per material present)."""
    rng = np.random.default_rng(seed)
    keep = np.zeros(len(crops), dtype=bool)
    for c in np.unique(crops.labels):
        scenes = np.unique(crops.meta["scene_id"][crops.labels == c])
        k = max(1, int(round(fraction * len(scenes))))
        chosen = rng.choice(scenes, size=k, replace=False)
        keep |= np.isin(crops.meta["scene_id"], chosen) & (crops.labels == c)
    return keep


def learning_curve(train, val, eval_set, ccfg, say: Callable[[str], None]) -> list[dict]:
    """Train the same network on each ``ccfg.learning_curve`` fraction of the training scenes
    (:func:`scene_subset`; the same validation split selects the epoch) and score it on
    ``eval_set``: one row per fraction with fraction, scenes, bscans, accuracy and
    metal_vs_nonmetal_accuracy. The stage's own model is the point at fraction 1."""
    rows = []
    for fraction in sorted(ccfg.learning_curve):
        mask = scene_subset(train, fraction, ccfg.seed)
        sub = train.subset(mask)
        say(f"learning curve: {fraction:g} of the training scenes ({len(sub)} B-scans)")
        model, _ = train_classifier(sub.crops, sub.labels, val.crops, val.labels, ccfg, n_classes=len(CLASSES))
        _, acc, p = evaluate(model, eval_set.crops, eval_set.labels)
        rows.append({"fraction": float(fraction), "scenes": int(len(np.unique(sub.meta["scene_id"]))),
                     "bscans": len(sub), "accuracy": acc,
                     "metal_vs_nonmetal_accuracy": float(metal_vs_nonmetal(p.argmax(1), eval_set.labels).mean())})
    return rows


def _diagnostic_set(*sets):
    """The non-empty CropSets of ``sets`` as one, for the diagnostics that read only labels,
    metadata and features: the crops themselves are not copied (an (N, 0, 0) placeholder;
    at the paper's scale they are ~660 MB) and truth crops are dropped."""
    from .data import CropSet

    parts = [c for c in sets if len(c)] or list(sets[:1])
    feats = (np.concatenate([c.features for c in parts]) if all(c.features is not None for c in parts)
             else None)
    labels = np.concatenate([c.labels for c in parts])
    return CropSet(np.zeros((len(labels), 0, 0), np.float32), labels,
                   {k: np.concatenate([c.meta[k] for c in parts]) for k in parts[0].meta}, None, feats)


# --- figures -------------------------------------------------------------------------------

def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_confusion(cm: np.ndarray, path: Path, title: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.2, 3.8), dpi=120)
    rows = cm.sum(1, keepdims=True)
    frac = np.divide(cm, rows, out=np.zeros(cm.shape, float), where=rows > 0)
    ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            ax.text(j, i, f"{cm[i, j]}\n{frac[i, j]:.0%}", ha="center", va="center",
                    color="white" if frac[i, j] > 0.6 else "black", fontsize=9)
    ax.set_xticks(range(len(CLASSES)), CLASSES)
    ax.set_yticks(range(len(CLASSES)), CLASSES)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def plot_fig9(metrics: dict, path: Path, title: str) -> None:
    """Accuracy versus RoI size: one panel per medium (paper order), one line per material."""
    plt = _pyplot()
    f9 = metrics["fig9_accuracy_vs_roi"]
    order = [m for m in ("dry_sand", "wet_sand", "pavement", "heterogeneous") if m in f9["per_medium"]]
    order += [m for m in f9["per_medium"] if m not in order]
    panels = max(4, len(order))
    cols = 2
    fig, axes = plt.subplots(math.ceil(panels / cols), cols, figsize=(9, 6.5), dpi=110, sharex=True, sharey=True)
    axes = np.atleast_1d(axes).ravel()
    edges = np.asarray(f9["bin_edges"], dtype=float)
    centres = 0.5 * (edges[:-1] + edges[1:])
    for ax_i, ax in enumerate(axes):
        if ax_i >= len(order):
            ax.set_visible(ax_i < 4)
            ax.set_title("(no crops)", fontsize=9)
            continue
        med = order[ax_i]
        empty = not any(r["n"] for mat in CLASSES for r in f9["per_medium"][med][mat])
        if empty:
            ax.text(0.5, 0.5, "no crops", transform=ax.transAxes, ha="center", va="center", color="grey")
        for mat, marker in zip(CLASSES, ("o", "s", "^")):
            rows = f9["per_medium"][med][mat]
            x = [centres[r["bin"]] for r in rows if r["accuracy"] is not None]
            y = [100 * r["accuracy"] for r in rows if r["accuracy"] is not None]
            ax.plot(x, y, marker=marker, label=mat)
        ax.set_title(f"({'abcdefgh'[ax_i]}) {med.replace('_', ' ')}", fontsize=10)
        ax.set_ylim(-5, 105)
        ax.set_xlim(edges[0], edges[-1])
        ax.set_xlabel(f9["dimension"], fontsize=8)
        ax.set_ylabel("accuracy (%)")
        ax.grid(alpha=0.3)
        if not empty:
            ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def plot_learning_curve(metrics: dict, path: Path, title: str) -> None:
    """Three-class and metal-vs-non-metal accuracy (%) against the number of training scenes:
    the ``learning_curve`` points of ``metrics`` and the full training set (``training_scenes``),
    on a log axis."""
    plt = _pyplot()
    curve = list(metrics.get("learning_curve") or [])
    x = [r["scenes"] for r in curve] + [metrics["training_scenes"]]
    fig, ax = plt.subplots(figsize=(5.2, 3.6), dpi=120)
    lines = (("accuracy", "three-class", "o"), ("metal_vs_nonmetal_accuracy", "metal vs non-metal", "s"))
    for key, label, marker in lines:
        y = [100 * r[key] for r in curve] + [100 * metrics[key]]
        ax.plot(x, y, marker=marker, label=label)
    ax.set_xscale("log")
    ax.set_xticks(x, [str(int(v)) for v in x])
    ax.minorticks_off()
    ax.set_xlabel("training scenes")
    ax.set_ylabel(f"accuracy on {metrics['n']} {metrics['evaluated_split']} B-scans (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def _savefig(fig, path: Path) -> None:
    save_png(fig, path)


def _write_history(history: list[dict], path: Path) -> None:
    buf = io.StringIO()
    cols = ["epoch", "train_loss", "train_acc", "val_loss", "val_acc", "seconds", "improved"]
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    for row in history:
        w.writerow({k: (f"{row[k]:.6g}" if isinstance(row[k], float) else row[k]) for k in cols})
    tmp = path.with_name(f".{path.name}.part")
    tmp.write_text(buf.getvalue())
    os.replace(tmp, path)


# --- the stage -----------------------------------------------------------------------------

def _check_config(ccfg) -> None:
    if ccfg.crop_source not in CROP_SOURCES:
        raise ConfigError(f"classifier.crop_source must be one of {', '.join(CROP_SOURCES)} "
                          f"(got '{ccfg.crop_source}')")
    for name in ("epochs", "batch_size", "patience", "hidden"):
        if getattr(ccfg, name) < 1:
            raise ConfigError(f"classifier.{name} must be at least 1 (got {getattr(ccfg, name)})")
    if not ccfg.learning_rate > 0:
        raise ConfigError(f"classifier.learning_rate must be positive (got {ccfg.learning_rate})")
    if not 0 <= ccfg.dropout < 1:
        raise ConfigError(f"classifier.dropout must be in [0, 1) (got {ccfg.dropout})")
    if any(not 0 < f < 1 for f in ccfg.learning_curve):
        raise ConfigError(f"classifier.learning_curve fractions must lie in (0, 1) (got {list(ccfg.learning_curve)})")
    if ccfg.shift_pixels < 0 or ccfg.shift_pixels >= CROP_SIZE // 2:
        raise ConfigError(f"classifier.shift_pixels must be in [0, {CROP_SIZE // 2}) (got {ccfg.shift_pixels})")


def run_train_classifier(cfg: PipelineConfig, run_dir: str | Path, force: bool = False,
                         log: Callable[[str], None] | None = None) -> dict:
    """Run the stage for ``run_dir`` (= data/<run>); returns a summary dict (``skipped``,
    ``metrics``, ``stage_dir``, timings, counts). Raises ArtefactError / ConfigError with one
    clear sentence for a missing or bad input."""
    say = log or (lambda msg: None)
    run_dir = Path(run_dir)
    ccfg = cfg.classifier
    _check_config(ccfg)
    dataset = Dataset(run_dir)
    detector, a, b, roi_sha = load_detector(run_dir, dataset.manifest_sha256)
    stage_dir = run_dir / STAGE_DIR
    config = config_dict(ccfg)
    inputs = {"dataset_manifest": dataset.manifest_sha256, "roi": roi_sha}
    if not force and stage_is_current(stage_dir, config, inputs):
        metrics = json.loads((stage_dir / METRICS).read_text())
        manifest = read_stage_manifest(stage_dir, STAGE, f"--run {run_dir.name}")
        say(f"{stage_dir}: current (same config and inputs); skipped (use --force to redo)")
        return {"skipped": True, "stage_dir": str(stage_dir), "metrics": metrics,
                "timings": manifest.get("timings", {}), "counts": manifest.get("counts", {})}

    t_start = time.perf_counter()
    n_bscans = int(dataset.manifest.get("counts", {}).get("bscans", 0))
    seen = [0]

    def tick() -> None:
        seen[0] += 1
        if n_bscans and (seen[0] % 500 == 0 or seen[0] == n_bscans):
            say(f"crops: {seen[0]}/{n_bscans} B-scans")

    sets = build_crops(dataset, detector, ccfg.crop_source, on_record=tick,
                       truth_crops_for=("val", "test") if ccfg.crop_source == "detected" else (), features=True)
    t_crops = time.perf_counter() - t_start
    train, val, test = sets["train"], sets["val"], sets["test"]
    counts = {s: len(c) for s, c in sets.items()}
    say(f"crops ({ccfg.crop_source} boxes): train {counts['train']}, val {counts['val']}, "
        f"test {counts['test']} in {t_crops:.1f} s")
    if not len(train):
        raise ArtefactError(f"{dataset.scenes_dir}: the dataset has no training scenes; regenerate it "
                            "with a larger generate.scenes_per_material or generate.split[0] > 0")
    if len(test):
        eval_split, eval_set, note = "test", test, "evaluated on the held-out test split"
    elif len(val):
        eval_split, eval_set = "val", val
        note = ("the dataset has no test split: metrics are on the validation split, which also "
                "selected the epoch, so they are optimistic")
        say(f"warning: {note}")
    else:
        raise ArtefactError(f"{dataset.scenes_dir}: the dataset has neither test nor validation scenes, "
                            "so the classifier cannot be evaluated; regenerate it with generate.split "
                            "giving val/test a share")

    t1 = time.perf_counter()
    model, history = train_classifier(train.crops, train.labels, val.crops, val.labels, ccfg,
                                      n_classes=len(CLASSES), log=say)
    t_train = time.perf_counter() - t1
    best = max(history, key=lambda r: (r["val_acc"], -r["val_loss"]) if len(val)
               else (r["train_acc"], -r["train_loss"]))
    _, _, probs = evaluate(model, eval_set.crops, eval_set.labels)
    depth_range = tuple(dataset.config["generate"]["depth"])
    diameter_range = tuple(dataset.config["generate"]["diameter"])
    media = tuple(dataset.config["generate"].get("media", ())) or None
    metrics = classification_metrics(probs, eval_set.labels, eval_set.meta, depth_range, media,
                                     diameter_range=diameter_range)
    val_metrics = None
    if len(val) and eval_split != "val":
        vl, va, vp = evaluate(model, val.crops, val.labels)
        val_metrics = {"accuracy": va, "loss": vl,
                       "metal_vs_nonmetal_accuracy": float(metal_vs_nonmetal(vp.argmax(1), val.labels).mean())}
    on_truth = None
    if eval_set.truth_crops is not None:
        _, _, tp = evaluate(model, eval_set.truth_crops, eval_set.labels)
        tpred = tp.argmax(1)
        on_truth = {"what": "the same model on truth-box crops of the same B-scans (tells classifier "
                            "errors from detector errors)",
                    "accuracy": float((tpred == eval_set.labels).mean()),
                    "metal_vs_nonmetal_accuracy": float(metal_vs_nonmetal(tpred, eval_set.labels).mean())}
    pool = _diagnostic_set(train, val) if eval_split != "val" else train
    separability = separability_metrics(train, eval_set, depth_range, media, pool=pool)
    physics = physics_metrics(_diagnostic_set(train, val, test))
    curve = learning_curve(train, val, eval_set, ccfg, say) if ccfg.learning_curve else None
    metrics = {"evaluated_split": eval_split, "note": note, "crop_source": ccfg.crop_source,
               "selected_epoch": best["epoch"], "epochs_run": len(history),
               "selected_by": "validation accuracy" if len(val) else "training accuracy (no validation split)",
               "val": val_metrics, "on_truth_crops": on_truth, "separability": separability, "physics": physics,
               "learning_curve": curve, "counts": counts,
               "training_scenes": int(len(np.unique(train.meta["scene_id"]))),
               **metrics}

    stage_dir.mkdir(parents=True, exist_ok=True)
    tmp = stage_dir / f".{MODEL}.part"
    torch.save(model.state_dict(), tmp)
    os.replace(tmp, stage_dir / MODEL)
    meta = {
        "classes": list(CLASSES),
        "crop_size": CROP_SIZE,
        "model": {"architecture": "MaterialCNN (paper Table II)", "n_classes": len(CLASSES),
                  "dropout": ccfg.dropout, "hidden": ccfg.hidden, "input": [1, CROP_SIZE, CROP_SIZE],
                  "output": "logits (softmax for probabilities)"},
        "crop": {"source": ccfg.crop_source, "input": "pipelines.classifier.data.classifier_input",
                 "grayscale": "x / (2 max|x|) + 0.5 of the preprocessed box, resized with cv2 INTER_AREA",
                 "box": ("the calibrated detector's box (detect_roi with the detector below, including its "
                         f"refine = {detector.refine!r} step)") if ccfg.crop_source == "detected"
                        else "the ground-truth box"},
        "detector": asdict(detector), "detector_a": a, "detector_b": b, "roi_sha256": roi_sha,
        "training": config,
        "dataset_manifest_sha256": dataset.manifest_sha256,
        "dataset_config_hash": dataset.config_hash,
        "selected_epoch": best["epoch"],
        "evaluated_split": eval_split,
    }
    save_json(stage_dir / META, meta)
    _write_history(history, stage_dir / HISTORY)
    save_json(stage_dir / METRICS, metrics)
    title = f"{run_dir.name}: {eval_split} split, {ccfg.crop_source} RoIs, n = {metrics['n']}"
    plot_confusion(np.asarray(metrics["confusion_matrix"]["counts"]), stage_dir / CONFUSION_PNG,
                   f"{title}\naccuracy {metrics['accuracy']:.1%}")
    plot_fig9(metrics, stage_dir / FIG9_PNG, f"Classification accuracy vs RoI size ({title})")
    plot_learning_curve(metrics, stage_dir / LEARNING_CURVE_PNG, f"Learning curve ({title})")
    timings = {"crops_s": t_crops, "train_s": t_train, "total_s": time.perf_counter() - t_start}
    write_stage_manifest(stage_dir, STAGE, config, inputs, list(OUTPUTS), timings=timings,
                         counts={**counts, "fallbacks": {s: int(c.meta["fallback"].sum()) if len(c) else 0
                                                         for s, c in sets.items()}},
                         metrics={"evaluated_split": eval_split, "accuracy": metrics["accuracy"],
                                  "metal_vs_nonmetal_accuracy": metrics["metal_vs_nonmetal_accuracy"]})
    say(f"wrote {stage_dir} in {timings['total_s']:.1f} s")
    return {"skipped": False, "stage_dir": str(stage_dir), "metrics": metrics, "timings": timings,
            "counts": counts}


# --- loading -------------------------------------------------------------------------------

def load_classifier(run_dir: str | Path) -> tuple[MaterialCNN, dict]:
    """(the trained :class:`MaterialCNN` in eval mode, the classifier.json dict) of ``run_dir``.

    ``meta["detector_config"]`` is the :class:`RoiDetectorConfig` the crops were made with
    (feed it to :func:`pipelines.classifier.data.classifier_input`). Raises ArtefactError for a
    missing model, a corrupt file, or a state_dict that does not fit the recorded architecture.
    """
    run_dir = Path(run_dir)
    stage_dir = run_dir / STAGE_DIR
    model_path, meta_path = stage_dir / MODEL, stage_dir / META
    hint = f"run `acgpr train-classifier --run {run_dir.name}` first"
    if not model_path.exists():
        raise ArtefactError(f"{model_path}: no trained classifier; {hint}")
    if not meta_path.exists():
        raise ArtefactError(f"{meta_path}: missing (the classifier stage did not finish); {hint}")
    try:
        meta = json.loads(meta_path.read_text())
        spec = meta["model"]
        n_classes, dropout, hidden = int(spec["n_classes"]), float(spec["dropout"]), int(spec["hidden"])
        classes = list(meta["classes"])
        crop_size = int(meta["crop_size"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ArtefactError(f"{meta_path}: unreadable or incomplete classifier metadata ({exc})") from exc
    if crop_size != CROP_SIZE or len(classes) != n_classes:
        raise ArtefactError(f"{meta_path}: crop size {crop_size} / {len(classes)} classes do not fit "
                            f"this acgpr's {CROP_SIZE} x {CROP_SIZE} MaterialCNN with {n_classes} outputs")
    try:
        state = torch.load(model_path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, pickle refused, garbage bytes
        raise ArtefactError(f"{model_path}: corrupt or not a PyTorch state_dict ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else ''}); {hint} --force") from exc
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ArtefactError(f"{model_path}: not a state_dict of tensors; {hint} --force")
    model = MaterialCNN(n_classes=n_classes, dropout=dropout, hidden=hidden)
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    got = {k: tuple(v.shape) for k, v in state.items()}
    if expected != got:
        missing = sorted(set(expected) - set(got))
        bad = sorted(k for k in set(expected) & set(got) if expected[k] != got[k])
        what = (f"shape of {bad[0]} is {got[bad[0]]}, expected {expected[bad[0]]}" if bad
                else f"missing {missing[0]}" if missing else f"unexpected {sorted(set(got) - set(expected))[0]}")
        raise ArtefactError(f"{model_path}: checkpoint from another config (does not match the MaterialCNN "
                            f"of {meta_path.name}: {what}); {hint} --force")
    model.load_state_dict(state)
    model.eval()
    try:
        meta["detector_config"] = detector_config_from_dict(meta["detector"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtefactError(f"{meta_path}: bad detector entry ({exc})") from exc
    return model, meta


__all__ = ["STAGE", "classification_metrics", "load_classifier", "load_detector", "run_train_classifier",
           "separability_metrics"]
