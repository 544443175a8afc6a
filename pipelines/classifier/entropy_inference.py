"""The paper's detector and the material classifier on one recorded B-scan: the path of
``acgpr detect --detector entropy`` (docs/design.md sections 5, 6).

:func:`detect_and_classify` runs the calibrated detector (:func:`~pipelines.roi.detector.detect_rois`,
several hyperbolas) on one B-scan, cuts each RoI with the classifier's own crop path
(:func:`pipelines.classifier.data.crops_from`, on the B-scan preprocessed as its training crops
were, with their planes and rows: :func:`crop_image`, :func:`classifier_crops`) and gives the
class probabilities, the confidence r_m (:func:`~pipelines.classifier.reward.confidence_reward`)
and the RoI reward r_i;
:func:`plot_detection` draws it like the paper's Fig. 5.

The classifier is any ``torch.nn.Module`` mapping (batch, n_planes, 64, 64) crops in [0, 1] to
logits over ``meta["classes"]`` (acgpr's: "metal", "pvc", "concrete").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipelines.artefacts import ArtefactError
from pipelines.artefacts import save_png as _save_png
from pipelines.plotting import new_figure as _figure
from pipelines.config import ConfigError
from pipelines.roi.detector import RoiDetectorConfig, RoiResult, detect_roi, detect_rois, roi_reward
from pipelines.roi.preprocess import preprocess
from pipelines.classifier.data import crop_reference, crops_from

__all__ = ["RoiFinding", "Findings", "nominal_dt", "crop_image", "classifier_crops", "class_probabilities",
           "detect_and_classify",
           "plot_detection", "show_bscan", "draw_box", "PGPR_TIME_WINDOW"]

Box = tuple[int, int, int, int]

PGPR_TIME_WINDOW = 8e-9  # s: P-GPR's 8 ns record over the image height (its README)


# ----------------------------------------------------------------------------- one B-scan


def nominal_dt(dt: float | None, n_samples: int, config: RoiDetectorConfig) -> float:
    """The sample interval to run the detector with: ``dt`` when the file gave one.

    An image has no time axis. The detector uses dt only in the time-varying gain; a power
    gain with its default reference (the record length) does not depend on it, so any dt
    will do and the record is taken as 1 s long (dt = 1 / n_samples). An exponential gain,
    or a power gain with a reference time, needs the real dt: ConfigError then.
    """
    if dt is not None:
        return float(dt)
    p = config.preprocess
    if p is not None and (p.gain_kind == "exp" or (p.gain_kind == "power" and p.gain_t_ref is not None)):
        raise ConfigError(f"the detector's {p.gain_kind} gain needs the image's time axis: give the record "
                          f"length (--time-window NS)")
    return 1.0 / max(1, int(n_samples))


def crop_image(bscan: np.ndarray, dt: float, detector_config: RoiDetectorConfig, meta: dict | None) -> np.ndarray:
    """The array the classifier's crops are cut from: the B-scan preprocessed as the crops it
    was trained on were (:func:`pipelines.classifier.data.prepared_bscan` with
    ``meta["detector_config"]``, the detector recorded in classifier.json, which
    ``load_classifier`` puts there), or with ``detector_config`` when the metadata has none.
    float64, same shape as ``bscan``."""
    from pipelines.classifier.data import prepared_bscan

    det = (meta or {}).get("detector_config")
    return prepared_bscan(bscan, dt, det if isinstance(det, RoiDetectorConfig) else detector_config)


def classifier_crops(bscan: np.ndarray, dt: float, detector_config: RoiDetectorConfig, meta: dict | None,
                     boxes) -> np.ndarray:
    """The classifier's crops of ``boxes`` of the raw ``bscan``: cut from :func:`crop_image`
    with the planes and rows of ``meta["crop_spec"]`` (classifier.json's, which
    ``load_classifier`` puts there; default one "shape" plane, rows resized), an "amplitude"
    plane read against ``bscan``'s direct wave. float32 (n, 64, 64) or (n, n_planes, 64, 64)."""
    from pipelines.classifier.crops import CropSpec

    spec = (meta or {}).get("crop_spec")
    spec = spec if isinstance(spec, CropSpec) else CropSpec()
    return crops_from(crop_image(bscan, dt, detector_config, meta), boxes, spec=spec,
                      reference=crop_reference(bscan, spec))


def class_probabilities(classifier, crops: np.ndarray, batch: int = 256) -> np.ndarray:
    """Softmax of ``classifier`` on crops (n, 64, 64) or (n, n_planes, 64, 64) in [0, 1];
    float64 (n, n_classes). The module is run in eval mode and left in the mode it was in."""
    import torch

    x = np.asarray(crops, dtype=np.float32)
    if x.shape[0] == 0:
        return np.zeros((0, 0))
    was = classifier.training
    classifier.eval()
    out = []
    try:
        with torch.no_grad():
            for i in range(0, x.shape[0], batch):
                xb = x[i : i + batch]
                logits = classifier(torch.from_numpy(np.ascontiguousarray(xb[:, None] if xb.ndim == 3 else xb)))
                out.append(torch.softmax(logits.float(), dim=1).cpu().numpy().astype(np.float64))
    finally:
        classifier.train(was)
    return np.concatenate(out, axis=0)


@dataclass(frozen=True)
class RoiFinding:
    """One RoI: its box (trace0, sample0, trace1, sample1; ends exclusive), the detector's
    result (curves, thresholds), r_i, and, with a classifier, the class probabilities
    (class name -> p), the most likely material and the confidence r_m = log N - H(p)."""

    box: Box
    result: RoiResult
    r_i: float
    probabilities: dict[str, float] | None = None
    material: str | None = None
    confidence: float | None = None

    def summary(self) -> dict:
        """JSON-ready: box as x0, y0, x1, y1 with x = trace and y = sample (x1, y1 exclusive)."""
        tr0, s0, tr1, s1 = self.box
        return {"box": {"x0": tr0, "y0": s0, "x1": tr1, "y1": s1}, "material": self.material,
                "probabilities": self.probabilities, "confidence": self.confidence, "r_i": self.r_i,
                "delta_time": self.result.delta_time, "delta_trace": self.result.delta_trace}


@dataclass(frozen=True)
class Findings:
    """Everything :func:`detect_and_classify` found on one B-scan.

    bscan: the input (n_traces, n_samples); processed: after the detector's preprocessing;
    dt: the sample interval used; rois: the RoIs, strongest first (may be empty);
    overview: single-RoI :func:`detect_roi` on the whole image (its curves are what
    Fig. 5 shows when no RoI was found); classes: the classifier's class names (or ()).
    """

    bscan: np.ndarray
    processed: np.ndarray
    dt: float
    rois: list[RoiFinding]
    overview: RoiResult
    classes: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)


def detect_and_classify(
    bscan: np.ndarray,
    dt: float,
    config: RoiDetectorConfig,
    a: float = 1.0,
    b: float = 1.0,
    classifier=None,
    meta: dict | None = None,
    max_rois: int = 5,
) -> Findings:
    """RoIs of ``bscan`` (n_traces, n_samples) with ``config`` (up to ``max_rois``, see
    :func:`detect_rois`), r_i with weights a, b, and, when ``classifier`` is given, each RoI's
    material probabilities over ``meta["classes"]`` and confidence r_m."""
    x = np.asarray(bscan, dtype=np.float64)
    if x.ndim != 2 or min(x.shape) < 2:
        raise ValueError(f"RoI detection needs a B-scan of at least 2 traces x 2 samples, got shape {x.shape}")
    processed = preprocess(x, dt, config.preprocess) if config.preprocess is not None else x
    results = detect_rois(x, dt, config, max_rois=max_rois)
    overview = detect_roi(x, dt, config)
    classes: tuple[str, ...] = tuple((meta or {}).get("classes", ()))
    probs = None
    if classifier is not None and results:
        probs = class_probabilities(classifier, classifier_crops(x, dt, config, meta, [r.box for r in results]))
        if not classes:
            classes = tuple(f"class{i}" for i in range(probs.shape[1]))
        if probs.shape[1] != len(classes):
            raise ArtefactError(f"the classifier gives {probs.shape[1]} classes but its metadata names "
                                f"{len(classes)} ({', '.join(classes)})")
    from pipelines.classifier.reward import confidence_reward

    rois = []
    for i, r in enumerate(results):
        ri = roi_reward(r, a=a, b=b)
        if probs is None:
            rois.append(RoiFinding(r.box, r, ri))  # type: ignore[arg-type]
        else:
            p = probs[i]
            rois.append(RoiFinding(r.box, r, ri, {c: float(v) for c, v in zip(classes, p)},  # type: ignore[arg-type]
                                   classes[int(np.argmax(p))], float(confidence_reward(p))))
    return Findings(x, processed, float(dt), rois, overview, classes)


# ----------------------------------------------------------------------------- figures


def show_bscan(ax, img: np.ndarray) -> None:
    n_traces, n_samples = img.shape
    lim = float(np.percentile(np.abs(img), 99.5)) if img.size else 1.0
    lim = lim if lim > 0 else 1.0
    ax.imshow(img.T, aspect="auto", cmap="gray", vmin=-lim, vmax=lim, interpolation="nearest",
              extent=(-0.5, n_traces - 0.5, n_samples - 0.5, -0.5))


def draw_box(ax, box: Box, color: str, style: str = "-", lw: float = 1.5, label: str | None = None) -> None:
    from matplotlib.patches import Rectangle

    tr0, s0, tr1, s1 = box
    ax.add_patch(Rectangle((tr0 - 0.5, s0 - 0.5), tr1 - tr0, s1 - s0, fill=False, edgecolor=color,
                           linestyle=style, linewidth=lw))
    if label:
        n_samples = abs(ax.get_ylim()[0] - ax.get_ylim()[1])
        n_traces = abs(ax.get_xlim()[1] - ax.get_xlim()[0])
        above = s0 > 0.08 * n_samples  # room above the box; else write inside its top edge
        right = tr0 > 0.7 * n_traces  # near the right edge: align the label with the box's right side
        ax.text(tr1 - 0.5 if right else tr0 - 0.5, s0 - 1.0 if above else s0 + 1.0, label,
                va="bottom" if above else "top", ha="right" if right else "left", color="white", fontsize=7,
                clip_on=True,
                bbox={"facecolor": color, "alpha": 0.75, "pad": 1, "edgecolor": "none"})


_COLOURS = ("tab:red", "tab:orange", "gold", "tab:pink", "tab:purple", "tab:brown", "tab:olive")


def plot_detection(found: Findings, out: str | Path, title: str = "", dt_known: bool = True) -> Path:
    """The paper's Fig. 5 for one B-scan: (A) E(w) over traces with its two Otsu thresholds,
    (B) E(tau) over time (one curve per RoI, each on its RoI's traces, with its two
    thresholds; the whole image's when there is no RoI), (C) the preprocessed B-scan with the
    RoI boxes (material and confidence when classified). dt_known=False (an image without a
    time axis) labels the time axis in rows instead of dt. Returns the PNG path."""
    n_traces, n_samples = found.bscan.shape
    fig = _figure(10.0, 6.5)
    gs = fig.add_gridspec(2, 2, width_ratios=(4, 1.3), height_ratios=(1.2, 3), hspace=0.08, wspace=0.06)
    ax_w = fig.add_subplot(gs[0, 0])
    ax_b = fig.add_subplot(gs[1, 0], sharex=ax_w)
    ax_t = fig.add_subplot(gs[1, 1], sharey=ax_b)
    ax_info = fig.add_subplot(gs[0, 1])
    ax_info.set_axis_off()

    ov = found.overview
    w_curve = found.rois[0].result.entropy_trace if found.rois else ov.entropy_trace
    w_thr = found.rois[0].result.thresholds_trace if found.rois else ov.thresholds_trace
    ax_w.plot(np.arange(n_traces), w_curve, color="black", lw=1.0)
    for t, style in zip(w_thr, ("--", "-")):
        ax_w.axhline(t, color="tab:blue", ls=style, lw=0.9)
    ax_w.set_ylabel("E(w) (nats)", fontsize=8)
    ax_w.set_title("(A) Renyi entropy over the scan axis; Otsu thresholds t1 (dashed), t2 (solid)", fontsize=8)
    ax_w.tick_params(labelbottom=False, labelsize=7)

    show_bscan(ax_b, found.processed)
    items = found.rois or []
    for i, roi in enumerate(items):
        c = _COLOURS[i % len(_COLOURS)]
        lab = f"#{i + 1}" + (f" {roi.material} {max(roi.probabilities.values()):.2f}" if roi.material else "")
        draw_box(ax_b, roi.box, c, label=lab)  # r_m and r_i are in the panel beside the entropy curve
        ax_w.axvspan(roi.box[0] - 0.5, roi.box[2] - 0.5, color=c, alpha=0.15)
        r = roi.result
        ax_t.plot(r.entropy_time, np.arange(n_samples), color=c, lw=1.0)
        for t, style in zip(r.thresholds_time, ("--", "-")):
            ax_t.axvline(t, color=c, ls=style, lw=0.8)
    if not items:
        ax_t.plot(ov.entropy_time, np.arange(n_samples), color="black", lw=1.0)
        for t, style in zip(ov.thresholds_time, ("--", "-")):
            ax_t.axvline(t, color="tab:blue", ls=style, lw=0.8)
        ax_b.text(0.5, 0.5, "no RoI", color="tab:red", transform=ax_b.transAxes, ha="center", fontsize=14)
    ax_b.set_xlim(-0.5, n_traces - 0.5)
    ax_b.set_ylim(n_samples - 0.5, -0.5)
    ax_b.set_xlabel("trace", fontsize=8)
    ax_b.set_ylabel(f"time sample (dt = {found.dt * 1e12:.4g} ps)" if dt_known else "time sample (image row)",
                    fontsize=8)
    ax_b.tick_params(labelsize=7)
    ax_b.set_title("(C) preprocessed B-scan with the RoI boxes", fontsize=8, loc="left")
    ax_t.set_xlabel("E(tau) (nats)", fontsize=8)
    ax_t.set_title("(B) entropy over time", fontsize=8)
    ax_t.tick_params(labelleft=False, labelsize=7)
    lines = [title] if title else []
    lines.append(f"{n_traces} traces x {n_samples} samples")
    lines.append(f"{len(items)} RoI(s)")
    for i, roi in enumerate(items[:6]):
        tr0, s0, tr1, s1 = roi.box
        s = f"#{i + 1}: x {tr0}-{tr1}, y {s0}-{s1}, r_i {roi.r_i:.2f}"
        if roi.material is not None:
            s += f"\n    {roi.material} p {max(roi.probabilities.values()):.2f}, r_m {roi.confidence:.2f}"
        lines.append(s)
    ax_info.text(0.02, 0.98, "\n".join(lines), va="top", ha="left", fontsize=7, transform=ax_info.transAxes,
                 family="monospace")
    fig.subplots_adjust(left=0.07, right=0.98, top=0.95, bottom=0.08)
    return _save_png(fig, Path(out))


