"""Figures of the train-classifier stage: the confusion matrix, accuracy vs RoI size per medium
and material (the paper's Fig. 9), the learning curve and the reliability diagram."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipelines.artefacts import save_png

from pipelines.vocabulary import CLASSES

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


def plot_reliability(calibration: dict, path: Path, title: str) -> None:
    """Accuracy against mean top-class confidence per bin, before and after temperature scaling
    (``calibration`` as :func:`pipelines.classifier.calibration.calibration_report` returns);
    the diagonal is perfect calibration, marker area ~ the bin's count."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.4, 4.0), dpi=120)
    lo = calibration["reliability_before"][0]["low"]
    ax.plot([lo, 1], [lo, 1], color="0.6", lw=0.8, ls="--", label="perfect calibration")
    for key, ece, label, marker in (("reliability_before", "ece_before", "raw", "o"),
                                    ("reliability_after", "ece_after",
                                     f"T = {calibration['temperature']:.2f}", "s")):
        bins = [b for b in calibration[key] if b["count"]]
        ax.plot([b["confidence"] for b in bins], [b["accuracy"] for b in bins], marker=marker, lw=1,
                label=f"{label} (ECE {calibration[ece]:.3f})")
        ax.scatter([b["confidence"] for b in bins], [b["accuracy"] for b in bins],
                   s=[4 + 2 * b["count"] for b in bins], alpha=0.25)
    ax.set_xlim(lo, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("mean confidence of the predicted class")
    ax.set_ylabel("accuracy")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def _savefig(fig, path: Path) -> None:
    save_png(fig, path)
