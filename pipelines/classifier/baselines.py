"""Trivial baselines beside the CNN: what accuracy needs no learning of images at all.

* ``majority``: always the most frequent class of the training split (for metal vs non-metal,
  the more frequent of those two groups; for PVC vs concrete, the more frequent of the two).
* ``physical_logistic``: a multinomial logistic regression
  (:func:`pipelines.classifier.separability.fit_logistic`) on three physical features of the
  very box the CNN crops (:data:`~pipelines.classifier.separability.BASELINE_FEATURES`: the
  echo's peak amplitude over the direct wave, log10; its polarity against the direct wave's;
  the box's first sample over the record, a proxy of the apex time), fitted on the training
  split and scored on the evaluated one.

A classifier that does not beat both has learned nothing beyond echo strength, sign and depth.
"""

from __future__ import annotations

import numpy as np

from pipelines.vocabulary import CLASSES

from .data import CropSet
from .separability import BASELINE_FEATURES, fit_logistic, predict_logistic

__all__ = ["baseline_metrics", "baseline_features"]


def baseline_features(crops: CropSet) -> np.ndarray:
    """float64 (N, 3): the :data:`BASELINE_FEATURES` of each crop's box (meta ``crop_*``)."""
    return np.column_stack([crops.meta[f"crop_{name}"].astype(np.float64) for name in BASELINE_FEATURES]) \
        if len(crops) else np.zeros((0, len(BASELINE_FEATURES)))


def _scores(probs: np.ndarray, labels: np.ndarray) -> dict:
    """Accuracies of class probabilities (N, 3) as the stage scores the CNN's: three-class,
    metal vs non-metal, and PVC vs concrete (the larger of the two on the non-metal crops)."""
    if not len(labels):
        return {"accuracy": None, "metal_vs_nonmetal_accuracy": None, "pvc_vs_concrete_accuracy": None}
    pred = probs.argmax(1)
    metal, ip, ic = CLASSES.index("metal"), CLASSES.index("pvc"), CLASSES.index("concrete")
    nonmetal = labels != metal
    binary = np.where(probs[:, ip] >= probs[:, ic], ip, ic)
    return {"accuracy": float((pred == labels).mean()),
            "metal_vs_nonmetal_accuracy": float(((pred == metal) == (labels == metal)).mean()),
            "pvc_vs_concrete_accuracy": float((binary[nonmetal] == labels[nonmetal]).mean()) if nonmetal.any()
            else None}


def baseline_metrics(train: CropSet, eval_set: CropSet) -> dict:
    """Both baselines (module doc), fitted on ``train``, scored on ``eval_set``."""
    counts = np.bincount(train.labels, minlength=len(CLASSES))
    majority = int(np.argmax(counts))
    scores = _scores(np.eye(len(CLASSES))[np.full(len(eval_set), majority)], eval_set.labels)
    # each task's own majority: metal vs non-metal answers the more frequent of the two groups
    metal = CLASSES.index("metal")
    says_metal = counts[metal] > counts.sum() - counts[metal]
    truth_metal = eval_set.labels == metal
    scores["metal_vs_nonmetal_accuracy"] = float((truth_metal == says_metal).mean()) if len(eval_set) else None
    ip, ic = CLASSES.index("pvc"), CLASSES.index("concrete")
    nonmetal = ~truth_metal
    pick = ip if counts[ip] >= counts[ic] else ic
    scores["pvc_vs_concrete_accuracy"] = float((eval_set.labels[nonmetal] == pick).mean()) if nonmetal.any() else None
    out = {"majority": {"class": CLASSES[majority], "binary_class": "metal" if says_metal else "non-metal",
                        **scores}}
    model = fit_logistic(baseline_features(train), train.labels, len(CLASSES))
    probs = predict_logistic(model, baseline_features(eval_set))
    out["physical_logistic"] = {"features": [f"{name} of the cropped box" for name in BASELINE_FEATURES],
                                **_scores(probs, eval_set.labels)}
    return out
