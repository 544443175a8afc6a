"""Metrics of the material classifier: accuracy, per class precision and recall, confusion,
breakdowns by medium, material, frequency, fill, surface, RoI size (the paper's Fig. 9), the
physics breakdowns (PVC vs concrete by depth, fill and soil band; metal vs non-metal by fill and
diameter), the separability diagnostic (a logistic regression on truth-box features) and the
echo-contrast physics. Pure functions of arrays (docs/design.md section 6)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .contrast import SOIL_BANDS, amplitude_overlap, contrast_table, soil_bands
from pipelines.vocabulary import CLASSES

AREA_BINS = 4  # Fig. 9: RoI-size bins (quantiles of the evaluated crops' box areas)
DEPTH_BINS = 4  # PVC vs concrete: equal bins over the generated depth range
DIAMETER_BINS = 3  # metal vs non-metal per fill: equal bins over the generated diameter range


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
    metal_ok = metal_vs_nonmetal(pred, labels)
    medium, material = meta["medium"], meta["material"]
    edges, fig9 = _fig9_accuracy_vs_roi(correct, medium, material, meta["box_area"], media, n_area_bins)

    # PVC vs concrete: among PVC and concrete crops, the more probable of the two classes.
    ip, ic = CLASSES.index("pvc"), CLASSES.index("concrete")
    nm = (labels == ip) | (labels == ic)
    binary_pred = np.where(probs[:, ip] >= probs[:, ic], ip, ic)
    pc_ok = binary_pred == labels
    depth_tables = _pvc_concrete_depth_tables(nm, pc_ok, correct, medium, meta, depth_range, n_depth_bins)
    blur_tables = _physics_blur_tables(nm, pc_ok, metal_ok, meta, n, diameter_range)

    freq_labels = np.array([_freq_label(f) for f in meta["frequency"]]) if n else np.array([], dtype=str)
    detected = meta["box_source"] == "detected"
    return {
        "n": n,
        "accuracy": _acc(correct),
        "metal_vs_nonmetal_accuracy": _acc(metal_ok),
        "pvc_vs_concrete_accuracy": _acc(pc_ok[nm]),
        "per_class": _per_class(cm),
        "confusion_matrix": {"classes": list(CLASSES), "rows": "true class", "columns": "predicted class",
                             "counts": cm.tolist()},
        **_group_breakdowns(correct, metal_ok, medium, material, freq_labels, detected, meta),
        "fig9_accuracy_vs_roi": {"dimension": "RoI box area in stored cells (traces x samples)",
                                 "bin_edges": edges.tolist(), "bin_labels": _bin_labels(edges, "{:g}"),
                                 "per_medium": fig9},
        **depth_tables,
        **blur_tables,
        "detector": {"found_rate": _acc(meta["detector_found"]), "apex_hit_rate": _acc(meta["apex_hit"]),
                     "fallback_rate": _acc(meta["fallback"]),
                     "mean_iou": float(meta["iou"].mean()) if n else None},
    }


def _per_class(cm: np.ndarray) -> dict[str, dict]:
    """Precision, recall, F1 (None where undefined) and support per class of the confusion
    matrix ``cm`` (rows true, columns predicted)."""
    per_class = {}
    for i, name in enumerate(CLASSES):
        tp, support, predicted = int(cm[i, i]), int(cm[i].sum()), int(cm[:, i].sum())
        precision = tp / predicted if predicted else None
        recall = tp / support if support else None
        f1 = (2 * precision * recall / (precision + recall)
              if precision is not None and recall is not None and precision + recall > 0 else None)
        per_class[name] = {"precision": precision, "recall": recall, "f1": f1, "support": support}
    return per_class


def _fig9_accuracy_vs_roi(correct: np.ndarray, medium: np.ndarray, material: np.ndarray, box_area: np.ndarray,
                          media: tuple[str, ...] | None, n_area_bins: int) -> tuple[np.ndarray, dict[str, dict]]:
    """Fig. 9: (the RoI-area bin edges (stored cells), per medium and material the accuracy
    and count per area bin)."""
    areas = box_area.astype(np.float64)
    edges = area_edges(areas, n_area_bins)
    area_bin = _digitize(areas, edges)
    fig9: dict[str, dict] = {}
    for med in (list(media) if media is not None else sorted(set(medium.tolist()))):
        fig9[med] = {}
        for mat in CLASSES:
            m = (medium == med) & (material == mat)
            fig9[med][mat] = [{"bin": j, "accuracy": _acc(correct[m & (area_bin == j)]),
                               "n": int((m & (area_bin == j)).sum())} for j in range(len(edges) - 1)]
    return edges, fig9


def _pvc_concrete_depth_tables(nm: np.ndarray, pc_ok: np.ndarray, correct: np.ndarray, medium: np.ndarray,
                               meta: dict[str, np.ndarray], depth_range: tuple[float, float],
                               n_depth_bins: int) -> dict[str, Any]:
    """PVC vs concrete accuracy (``pc_ok`` over the PVC and concrete crops ``nm``) per depth
    bin (m; ``n_depth_bins`` equal bins over ``depth_range``): overall (with the three-class
    accuracy), per frequency and per medium."""
    d_edges = np.linspace(float(depth_range[0]), float(depth_range[1]), n_depth_bins + 1)
    depth = meta["depth"].astype(np.float64)
    d_bin = _digitize(depth, d_edges)

    def per_depth(mask: np.ndarray, three_class: bool = False) -> list[dict]:
        rows = []
        for j in range(n_depth_bins):
            m = mask & (d_bin == j)
            row = {"depth_m": [float(d_edges[j]), float(d_edges[j + 1])], "accuracy": _acc(pc_ok[m]), "n": int(m.sum())}
            if three_class:
                row["three_class_accuracy"] = _acc(correct[m])
            rows.append(row)
        return rows

    pvc_concrete_depth = per_depth(nm, three_class=True)
    pvc_concrete_medium_depth = {str(med): per_depth(nm & (medium == med)) for med in sorted(set(medium.tolist()))}
    pvc_concrete_depth_freq = {_freq_label(f): per_depth(nm & (meta["frequency"] == f))
                               for f in sorted(set(meta["frequency"].tolist()))}
    return {"pvc_vs_concrete_per_depth": pvc_concrete_depth,
            "pvc_vs_concrete_per_depth_frequency": pvc_concrete_depth_freq,
            "pvc_vs_concrete_per_medium_depth": pvc_concrete_medium_depth}


def _physics_blur_tables(nm: np.ndarray, pc_ok: np.ndarray, metal_ok: np.ndarray, meta: dict[str, np.ndarray],
                         n: int, diameter_range: tuple[float, float] | None) -> dict[str, Any]:
    """Where physics blurs the classes (pipelines.classifier.contrast): PVC vs concrete by fill
    and, for solid pipes, by the soil's permittivity band (None without ``soil_eps``); metal vs
    non-metal by fill and diameter bin (m; equal bins over ``diameter_range``, default the
    crops' own range)."""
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
    return {"pvc_vs_concrete_per_fill": pvc_concrete_fill,
            "pvc_vs_concrete_solid_per_soil_band": pvc_concrete_band,
            "metal_vs_nonmetal_per_fill_diameter": metal_fill_diameter}


def _group_breakdowns(correct: np.ndarray, metal_ok: np.ndarray, medium: np.ndarray, material: np.ndarray,
                      freq_labels: np.ndarray, detected: np.ndarray, meta: dict[str, np.ndarray]) -> dict[str, Any]:
    """Three-class and metal-vs-non-metal accuracy per scene factor and pair of factors, per
    apex position (in / after the window) and per crop source (detected box, apex in or out;
    truth box)."""
    media = sorted(set(medium.tolist()))
    return {
        "per_medium": _group_accuracy(correct, medium),
        "per_material": _group_accuracy(correct, material),
        "per_frequency": _group_accuracy(correct, freq_labels),
        "per_fill": _group_accuracy(correct, meta["fill"]),
        "per_surface": _group_accuracy(correct, meta["surface"]),
        "per_medium_material": {med: _group_accuracy(correct[medium == med], material[medium == med])
                                for med in media},
        "per_medium_frequency": {med: _group_accuracy(correct[medium == med], freq_labels[medium == med])
                                 for med in media},
        "metal_vs_nonmetal_per_medium": _group_accuracy(metal_ok, medium),
        "metal_vs_nonmetal_per_fill": _group_accuracy(metal_ok, meta["fill"]),
        "metal_vs_nonmetal_per_medium_fill": {med: _group_accuracy(metal_ok[medium == med], meta["fill"][medium == med])
                                              for med in media},
        "in_window": _group_accuracy(correct, np.where(meta["in_window"], "apex in window",
                                                       "apex after the window")),
        "by_crop": _group_accuracy(correct, np.where(detected & meta["apex_hit"], "detected, apex inside",
                                                     np.where(detected, "detected, apex outside",
                                                              "truth box (fallback or crop_source=truth)"))),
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
