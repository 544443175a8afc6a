"""The ``train-classifier`` stage: data/<run>/scenes + data/<run>/roi/roi.json -> data/<run>/classifier/.

Outputs (docs/design.md section 2 and 6):

- ``model.pt``: ``torch.save`` of the :class:`MaterialCNN` state_dict only (load it with
  :func:`load_classifier`, which uses ``torch.load(..., weights_only=True)``);
- ``classifier.json``: class names, crop size, the crops' planes and rows (``crop``:
  ``channels``, ``crop_rows``; an older file without them means one "shape" plane, rows
  resized), network sizes, the detector config used for the crops, the training config, the dataset manifest's sha256, the selected epoch;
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
  ``calibration``: the temperature T fitted on val (:mod:`pipelines.classifier.calibration`),
  the evaluated split's expected calibration error, NLL and reliability bins before and after
  and ``calibration.fusion``: the independence correction tau fitted on val's scenes (each
  seen at several frequencies) and, on the evaluated split's scenes, the accuracy and NLL of
  one view against the views fused (T and tau are also in ``classifier.json``, where the
  agents' perceptor reads them: its probabilities are calibrated, its belief fuses with tau);
  ``survey_windows`` (with ``classifier.survey_sites`` > 0,
  :mod:`pipelines.survey.windows`): the survey sites' window crops that joined the
  training crops, per split their window accuracy and the oracle / r_i x confidence success
  shares, and ``calibration``: the temperature fitted on the val windows (then the epoch is
  selected on the val windows and classifier.json's temperature is this one);
- ``predictions.csv``: per crop of the evaluated split its scene, frequency and probabilities
  (and the same model's on the truth-box crops), for the report's separability section;
- ``confusion.png``, ``fig9_accuracy_vs_roi.png``, ``learning_curve.png``, ``reliability.png``
  (when a val split was there to fit T);
- ``manifest.json``: config, inputs (dataset manifest sha256, roi.json sha256), outputs,
  timings and counts. A current manifest skips the stage; ``force`` redoes it.

The scenes are split train/val/test by ``generate`` (by scene, stratified): every B-scan of a
scene, at every frequency, is in that scene's split. The epoch is selected on val only.
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from pipelines.layout import CLASSIFIER_DIR, CLASSIFIER_HISTORY, CLASSIFIER_META, CLASSIFIER_MODEL, CLASSIFIER_PREDICTIONS, CONFUSION_PNG, FIG9_PNG, LEARNING_CURVE_PNG, METRICS, RELIABILITY_PNG
from pipelines.artefacts import (ArtefactError, read_stage_manifest, save_json, sha256_of, stage_is_current,
                                 write_stage_manifest)
from pipelines.config import ClassifierConfig, PipelineConfig, config_dict
from pipelines.generate.dataset import Dataset, with_dataset_config
from pipelines.roi.detector import RoiDetectorConfig
from pipelines.scenes.world import stored_ranges

from pipelines.classifier.baselines import baseline_metrics
from pipelines.classifier.calibration import apply_temperature, calibration_report, fusion_report
from pipelines.classifier.figures import plot_confusion, plot_fig9, plot_learning_curve, plot_reliability
from pipelines.classifier.metrics import classification_metrics, metal_vs_nonmetal, physics_metrics, separability_metrics
from pipelines.classifier.crops import CROP_SIZE, CropSpec
from pipelines.classifier.data import CropSet, build_crops, detector_config_from_dict
from pipelines.vocabulary import CLASSES
from pipelines.classifier.model import MaterialCNN
from pipelines.survey.windows import build_window_sets, window_config, window_metrics
from pipelines.classifier.train import evaluate, train_classifier

STAGE = "train-classifier"
ROI_JSON = Path("roi") / "roi.json"
OUTPUTS = (CLASSIFIER_MODEL, CLASSIFIER_META, CLASSIFIER_HISTORY, METRICS, CLASSIFIER_PREDICTIONS, CONFUSION_PNG, FIG9_PNG,
           LEARNING_CURVE_PNG)



# --- the detector --------------------------------------------------------------------------

def load_detector(run_dir: Path, dataset_sha256: str | None = None) -> tuple[RoiDetectorConfig, float, float, str]:
    """(detector config, a, b, roi.json sha256) of ``run_dir``'s build-roi stage; a detector
    calibrated on another dataset than ``dataset_sha256`` (the manifest's sha) is refused."""
    path = run_dir / ROI_JSON
    if not path.exists():
        raise ArtefactError(f"{path}: no calibrated RoI detector; run `acgpr build-roi --run {run_dir.name}` first")
    try:
        from pipelines.stages.build_roi import load_roi_detector
    except ImportError as exc:
        raise ArtefactError(f"{path} exists but this acgpr cannot read it (no build-roi stage: {exc})") from exc
    detector, a, b = load_roi_detector(run_dir, dataset_sha256=dataset_sha256)
    return detector, float(a), float(b), sha256_of(path)


# --- metrics -------------------------------------------------------------------------------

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


def learning_curve(train, val, eval_set, ccfg, say: Callable[[str], None], windows: dict | None = None) -> list[dict]:
    """Train the same network on each ``ccfg.learning_curve`` fraction of the training scenes
    (:func:`scene_subset`; the same validation set selects the epoch) and score it on
    ``eval_set``: one row per fraction with fraction, scenes, bscans, accuracy and
    metal_vs_nonmetal_accuracy. The stage's own model is the point at fraction 1. With
    survey ``windows`` (split -> WindowSet) the training windows of the chosen scenes join
    each fraction's crops and the val windows select the epoch, as for the stage's model
    (each row then also has ``windows``)."""
    rows = []
    select_x, select_y = val.crops, val.labels
    if windows is not None and len(windows["val"]):
        select_x, select_y = windows["val"].crops, windows["val"].labels
    for fraction in sorted(ccfg.learning_curve):
        mask = scene_subset(train, fraction, ccfg.seed)
        sub = train.subset(mask)
        x, y, extra = sub.crops, sub.labels, {}
        if windows is not None:
            tw = windows["train"]
            keep = np.isin(tw.scene, np.unique(sub.meta["scene_id"]))
            x, y = np.concatenate([x, tw.crops[keep]]), np.concatenate([y, tw.labels[keep]])
            extra = {"windows": int(keep.sum())}
        say(f"learning curve: {fraction:g} of the training scenes ({len(sub)} B-scans"
            + (f", {extra['windows']} survey windows)" if extra else ")"))
        model, _ = train_classifier(x, y, select_x, select_y, ccfg, n_classes=len(CLASSES))
        _, acc, p = evaluate(model, eval_set.crops, eval_set.labels)
        rows.append({"fraction": float(fraction), "scenes": int(len(np.unique(sub.meta["scene_id"]))),
                     "bscans": len(sub), **extra, "accuracy": acc,
                     "metal_vs_nonmetal_accuracy": float(metal_vs_nonmetal(p.argmax(1), eval_set.labels).mean())})
    return rows


def _diagnostic_set(*sets):
    """The non-empty CropSets of ``sets`` as one, for the diagnostics that read only labels,
    metadata and features: the crops themselves are not copied (an (N, 0, 0) placeholder;
    at the paper's scale they are ~660 MB) and truth crops are dropped."""
    from pipelines.classifier.data import CropSet

    parts = [c for c in sets if len(c)] or list(sets[:1])
    feats = (np.concatenate([c.features for c in parts]) if all(c.features is not None for c in parts)
             else None)
    labels = np.concatenate([c.labels for c in parts])
    return CropSet(np.zeros((len(labels), 0, 0), np.float32), labels,
                   {k: np.concatenate([c.meta[k] for c in parts]) for k in parts[0].meta}, None, feats)


def survey_window_report(model, windows: dict, eval_split: str, detect_threshold: float) -> dict:
    """``metrics.json``'s ``survey_windows``: :func:`window_metrics` of ``model`` on each split's
    windows and ``calibration``: the temperature fitted on the val windows with the
    ``eval_split`` windows' ECE before and after (absent without both)."""
    probs = {s: evaluate(model, w.crops, w.labels)[2] for s, w in windows.items()}
    out = {s: window_metrics(probs[s], w, detect_threshold) for s, w in windows.items()}
    ev = windows[eval_split]
    if eval_split != "val" and len(windows["val"]) and len(ev):
        out["calibration"] = calibration_report(probs["val"], windows["val"].labels, probs[eval_split], ev.labels)
    return out


# --- figures -------------------------------------------------------------------------------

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

def _no_training_scenes(dataset: Dataset) -> ArtefactError:
    """The error for a dataset without training scenes (raised before and after cropping)."""
    return ArtefactError(f"{dataset.scenes_dir}: the dataset has no training scenes; regenerate it "
                         "with a larger generate.scenes_per_material or generate.split[0] > 0")


def _no_evaluation_scenes(dataset: Dataset) -> ArtefactError:
    """The error for a dataset with neither val nor test scenes (raised before and after cropping)."""
    return ArtefactError(f"{dataset.scenes_dir}: the dataset has neither test nor validation scenes, "
                         "so the classifier cannot be evaluated; regenerate it with generate.split "
                         "giving val/test a share")


def _check_dataset_splits(dataset: Dataset) -> None:
    """Raise ArtefactError unless ``dataset`` has training scenes and val or test scenes."""
    if dataset.count("train") == 0:
        raise _no_training_scenes(dataset)
    if dataset.count("val") == 0 and dataset.count("test") == 0:
        raise _no_evaluation_scenes(dataset)


def _stage_config(cfg: PipelineConfig) -> dict:
    """The config the manifest records: the classifier section, plus the survey windows'
    settings when ``classifier.survey_sites`` > 0."""
    config = config_dict(cfg.classifier)
    if cfg.classifier.survey_sites:
        config["survey_windows"] = window_config(cfg)
    return config


def _skipped_summary(stage_dir: Path, run_dir: Path, say: Callable[[str], None]) -> dict:
    """The summary of a current stage (its metrics.json and manifest timings / counts), said as skipped."""
    metrics = json.loads((stage_dir / METRICS).read_text())
    manifest = read_stage_manifest(stage_dir, STAGE, f"--run {run_dir.name}")
    say(f"{stage_dir}: current (same config and inputs); skipped (use --force to redo)")
    return {"skipped": True, "stage_dir": str(stage_dir), "metrics": metrics,
            "timings": manifest.get("timings", {}), "counts": manifest.get("counts", {})}


def _crop_sets(dataset: Dataset, detector: RoiDetectorConfig, ccfg: ClassifierConfig,
               say: Callable[[str], None]) -> dict:
    """split -> CropSet of ``dataset``'s B-scans cut with ``detector`` (``ccfg.crop_source``
    boxes, with features; truth crops too for val and test when the boxes are detected),
    saying the progress every 500 B-scans."""
    n_bscans = int(dataset.manifest.get("counts", {}).get("bscans", 0))
    seen = [0]

    def tick() -> None:
        seen[0] += 1
        if n_bscans and (seen[0] % 500 == 0 or seen[0] == n_bscans):
            say(f"crops: {seen[0]}/{n_bscans} B-scans")

    return build_crops(dataset, detector, ccfg.crop_source, on_record=tick,
                       truth_crops_for=("val", "test") if ccfg.crop_source == "detected" else (), features=True,
                       spec=CropSpec.from_config(ccfg))


def _evaluation_split(dataset: Dataset, sets: dict, say: Callable[[str], None]) -> tuple[str, CropSet, str]:
    """(split name, CropSet, note) the metrics are on: test, else val (with a warning said);
    ArtefactError when ``sets`` has no training crops or neither test nor val crops."""
    train, val, test = sets["train"], sets["val"], sets["test"]
    if not len(train):
        raise _no_training_scenes(dataset)
    if len(test):
        return "test", test, "evaluated on the held-out test split"
    if len(val):
        note = ("the dataset has no test split: metrics are on the validation split, which also "
                "selected the epoch, so they are optimistic")
        say(f"warning: {note}")
        return "val", val, note
    raise _no_evaluation_scenes(dataset)


def _training_data(run_dir: Path, cfg: PipelineConfig, detector: RoiDetectorConfig, a: float, b: float,
                   train: CropSet, val: CropSet, say: Callable[[str], None],
                   workers: int) -> tuple[dict | None, float, tuple, tuple]:
    """(survey windows split -> WindowSet or None, seconds spent cutting them, (train_x, train_y),
    (select_x, select_y)): the training crops, joined by the training windows when
    ``classifier.survey_sites`` > 0, and the crops that select the epoch (val's, or the val
    windows when there are any)."""
    windows, t_windows = None, 0.0
    train_x, train_y, select_x, select_y = train.crops, train.labels, val.crops, val.labels
    if cfg.classifier.survey_sites:
        t_w = time.perf_counter()
        windows = build_window_sets(Dataset(run_dir), cfg, detector, a, b, CLASSES, say, workers=workers)
        t_windows = time.perf_counter() - t_w
        train_x = np.concatenate([train.crops, windows["train"].crops])
        train_y = np.concatenate([train.labels, windows["train"].labels])
        if len(windows["val"]):
            select_x, select_y = windows["val"].crops, windows["val"].labels
    return windows, t_windows, (train_x, train_y), (select_x, select_y)


def _selected_epoch(history: list[dict], has_val: bool) -> dict:
    """The history row of the selected epoch: best val accuracy (then lowest val loss), or
    the training figures when there is no val split."""
    return max(history, key=lambda r: (r["val_acc"], -r["val_loss"]) if has_val
               else (r["train_acc"], -r["train_loss"]))


def _generate_ranges(dataset: Dataset) -> tuple[tuple, tuple, tuple | None]:
    """(depth range, diameter range, media or None) of ``dataset``'s generate config."""
    depth_range, diameter_range = stored_ranges(dataset.config["generate"])
    media = tuple(dataset.config["generate"].get("media", ())) or None
    return depth_range, diameter_range, media


def _val_and_calibration(model: MaterialCNN, val: CropSet, eval_set: CropSet, eval_split: str, probs: np.ndarray,
                         say: Callable[[str], None]) -> tuple[dict, dict]:
    """(val accuracy / loss / metal-vs-non-metal accuracy, calibration report): the temperature
    fitted on val's probabilities applied to ``probs`` (eval_set's, (N, classes)) and the
    fusion of a scene's views, said in one line."""
    vl, va, vp = evaluate(model, val.crops, val.labels)
    val_metrics = {"accuracy": va, "loss": vl,
                   "metal_vs_nonmetal_accuracy": float(metal_vs_nonmetal(vp.argmax(1), val.labels).mean())}
    calibration = calibration_report(vp, val.labels, probs, eval_set.labels)
    t = calibration["temperature"]
    calibration["fusion"] = fusion_report(apply_temperature(vp, t), val.labels, val.meta["scene_id"],
                                          apply_temperature(probs, t), eval_set.labels,
                                          eval_set.meta["scene_id"], metal_class=CLASSES.index("metal"))
    fu = calibration["fusion"]
    say(f"temperature {t:.2f} (fitted on val): {eval_split} ECE "
        f"{calibration['ece_before']:.3f} -> {calibration['ece_after']:.3f}; views of a scene fused with "
        f"tau {fu['tempering']:.2f}: accuracy {fu['one_view']['accuracy']:.3f} (one view) -> "
        f"{fu['fused_tau']['accuracy']:.3f} fused; metal vs non-metal {fu['one_view']['metal_vs_nonmetal_accuracy']:.3f}"
        f" -> {fu['fused_tau']['metal_vs_nonmetal_accuracy']:.3f}")
    return val_metrics, calibration


def _on_truth_crops(model: MaterialCNN, eval_set: CropSet) -> dict | None:
    """``metrics.json``'s ``on_truth_crops``: the model's accuracy on the truth-box crops of
    the evaluated B-scans (None when there are none, i.e. truth boxes were the crops)."""
    if eval_set.truth_crops is None:
        return None
    _, _, tp = evaluate(model, eval_set.truth_crops, eval_set.labels)
    tpred = tp.argmax(1)
    return {"what": "the same model on truth-box crops of the same B-scans (tells classifier "
                    "errors from detector errors)",
            "accuracy": float((tpred == eval_set.labels).mean()),
            "metal_vs_nonmetal_accuracy": float(metal_vs_nonmetal(tpred, eval_set.labels).mean())}


def _survey_windows(model: MaterialCNN, windows: dict | None, eval_split: str, detect_threshold: float,
                    say: Callable[[str], None]) -> dict | None:
    """:func:`survey_window_report` when there are survey ``windows`` (None otherwise), said in one line."""
    survey = survey_window_report(model, windows, eval_split, detect_threshold) if windows else None
    if survey:
        wc = survey.get("calibration")
        say(f"survey windows: accuracy val {survey['val'].get('accuracy', float('nan')):.3f}, "
            f"{eval_split} {survey[eval_split].get('accuracy', float('nan')):.3f}"
            + (f"; temperature {wc['temperature']:.2f} (fitted on val windows): ECE {wc['ece_before']:.3f} -> "
               f"{wc['ece_after']:.3f}" if wc else ""))
    return survey


def _stage_metrics(cfg: PipelineConfig, dataset: Dataset, model: MaterialCNN, sets: dict, history: list[dict],
                   best: dict, evaluation: tuple[str, CropSet, str], windows: dict | None,
                   say: Callable[[str], None]) -> tuple[dict, dict | None]:
    """(the ``metrics.json`` dict, the calibration report or None without a separate val split)
    of ``model`` on ``evaluation`` = (split, CropSet, note), with the diagnostics and the
    learning curve (which trains further networks)."""
    ccfg = cfg.classifier
    train, val, test = sets["train"], sets["val"], sets["test"]
    eval_split, eval_set, note = evaluation
    _, _, probs = evaluate(model, eval_set.crops, eval_set.labels)
    depth_range, diameter_range, media = _generate_ranges(dataset)
    metrics = classification_metrics(probs, eval_set.labels, eval_set.meta, depth_range, media,
                                     diameter_range=diameter_range)
    val_metrics, calibration = None, None
    if len(val) and eval_split != "val":
        val_metrics, calibration = _val_and_calibration(model, val, eval_set, eval_split, probs, say)
    on_truth = _on_truth_crops(model, eval_set)
    survey = _survey_windows(model, windows, eval_split, cfg.survey.detect_threshold, say)
    pool = _diagnostic_set(train, val) if eval_split != "val" else train
    separability = separability_metrics(train, eval_set, depth_range, media, pool=pool)
    baselines = baseline_metrics(train, eval_set)
    physics = physics_metrics(_diagnostic_set(train, val, test))
    curve = learning_curve(train, val, eval_set, ccfg, say, windows) if ccfg.learning_curve else None
    metrics = {"evaluated_split": eval_split, "note": note, "crop_source": ccfg.crop_source,
               "selected_epoch": best["epoch"], "epochs_run": len(history),
               "selected_by": ("validation accuracy on the val sites' survey windows" if survey and survey["val"]["n"]
                               else "validation accuracy" if len(val) else "training accuracy (no validation split)"),
               "survey_windows": survey,
               "val": val_metrics, "calibration": calibration, "on_truth_crops": on_truth, "baselines": baselines, "separability": separability,
               "physics": physics,
               "learning_curve": curve, "counts": {s: len(c) for s, c in sets.items()},
               "training_scenes": int(len(np.unique(train.meta["scene_id"]))),
               **metrics}
    return metrics, calibration


def _classifier_meta(ccfg: ClassifierConfig, detector: RoiDetectorConfig, a: float, b: float, roi_sha: str,
                     config: dict, dataset: Dataset, best: dict, metrics: dict, calibration: dict | None) -> dict:
    """``classifier.json``: what :func:`load_classifier` and the agents' perceptor need (classes,
    crop, network, detector, temperature and fusion tempering) and what the model came from."""
    survey = metrics["survey_windows"]
    spec = CropSpec.from_config(ccfg)
    return {
        "classes": list(CLASSES),
        "crop_size": CROP_SIZE,
        "model": {"architecture": "MaterialCNN (paper Table II)", "n_classes": len(CLASSES),
                  "dropout": ccfg.dropout, "hidden": ccfg.hidden, "in_channels": spec.n_planes,
                  "input": [spec.n_planes, CROP_SIZE, CROP_SIZE], "output": "logits (softmax for probabilities)"},
        "crop": {"source": ccfg.crop_source, "input": "pipelines.classifier.data.classifier_input",
                 **spec.meta(),
                 "grayscale": "x / (2 max|x|) + 0.5 of the preprocessed box, resized with cv2 INTER_AREA",
                 "planes": "pipelines.classifier.crops (module doc): shape = the grayscale above of the cut; "
                           "amplitude = 0.5 + 0.5 sign(a) max(0, 1 + 20 log10|a| / amplitude_range_db), a = the "
                           "cut over the raw B-scan's direct-wave reference; crop_rows stored = stored_lead "
                           "samples above the box's top onwards, one stored sample a row",
                 "box": ("the calibrated detector's box (detect_roi with the detector below, including its "
                         f"refine = {detector.refine!r} step)") if ccfg.crop_source == "detected"
                        else "the ground-truth box"},
        "detector": asdict(detector), "detector_a": a, "detector_b": b, "roi_sha256": roi_sha,
        "training": config,
        "dataset_manifest_sha256": dataset.manifest_sha256,
        "dataset_config_hash": dataset.config_hash,
        "selected_epoch": best["epoch"],
        "evaluated_split": metrics["evaluated_split"],
        "temperature": (survey["calibration"]["temperature"] if survey and survey.get("calibration")
                        else calibration["temperature"] if calibration else 1.0),
        "temperature_fitted_on": ("val survey windows" if survey and survey.get("calibration")
                                  else "val B-scan crops" if calibration else None),
        "fusion_tempering": calibration["fusion"]["tempering"] if calibration else 1.0,
    }


def _write_predictions(stage_dir: Path, model: MaterialCNN, evaluation: tuple[str, CropSet, str],
                       crop_source: str) -> None:
    """``predictions.csv``: one row per crop of the evaluated split (split, scene_id, frequency,
    material, fill, crop_source, box_source, the probabilities ``p_<class>``; with truth-box
    crops beside detected ones also ``truth_p_<class>``, the same model on them), so the
    separability section (:mod:`pipelines.evaluate.separability`) can join each crop's scene facts."""
    split, eval_set, _ = evaluation
    _, _, probs = evaluate(model, eval_set.crops, eval_set.labels)
    truth = None if eval_set.truth_crops is None else evaluate(model, eval_set.truth_crops, eval_set.labels)[2]
    meta = eval_set.meta
    cols = ["split", "scene_id", "frequency", "material", "fill", "crop_source", "box_source"]
    cols += [f"p_{c}" for c in CLASSES] + ([f"truth_p_{c}" for c in CLASSES] if truth is not None else [])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for i in range(len(eval_set)):
        w.writerow([split, int(meta["scene_id"][i]), repr(float(meta["frequency"][i])), meta["material"][i],
                    meta["fill"][i], crop_source, meta["box_source"][i]]
                   + [f"{v:.6g}" for v in probs[i]] + ([f"{v:.6g}" for v in truth[i]] if truth is not None else []))
    tmp = stage_dir / f".{CLASSIFIER_PREDICTIONS}.part"
    tmp.write_text(buf.getvalue())
    os.replace(tmp, stage_dir / CLASSIFIER_PREDICTIONS)


def _write_model(stage_dir: Path, model: MaterialCNN) -> None:
    """``model.pt``: the state_dict, written atomically (``stage_dir`` is created)."""
    stage_dir.mkdir(parents=True, exist_ok=True)
    tmp = stage_dir / f".{CLASSIFIER_MODEL}.part"
    torch.save(model.state_dict(), tmp)
    os.replace(tmp, stage_dir / CLASSIFIER_MODEL)


def _write_figures(stage_dir: Path, run_name: str, crop_source: str, metrics: dict, calibration: dict | None) -> None:
    """The confusion matrix, Fig. 9, the learning curve and (with a calibration) the reliability diagram."""
    title = f"{run_name}: {metrics['evaluated_split']} split, {crop_source} RoIs, n = {metrics['n']}"
    plot_confusion(np.asarray(metrics["confusion_matrix"]["counts"]), stage_dir / CONFUSION_PNG,
                   f"{title}\naccuracy {metrics['accuracy']:.1%}")
    plot_fig9(metrics, stage_dir / FIG9_PNG, f"Classification accuracy vs RoI size ({title})")
    plot_learning_curve(metrics, stage_dir / LEARNING_CURVE_PNG, f"Learning curve ({title})")
    if calibration:
        plot_reliability(calibration, stage_dir / RELIABILITY_PNG, f"Reliability ({title})")


def _write_manifest(stage_dir: Path, config: dict, inputs: dict, timings: dict, sets: dict,
                    windows: dict | None, metrics: dict, calibration: dict | None) -> None:
    """``manifest.json``: config, inputs, outputs, ``timings`` (seconds), crop / window /
    fallback counts per split and the headline metrics."""
    counts = {s: len(c) for s, c in sets.items()}
    outputs = list(OUTPUTS) + ([RELIABILITY_PNG] if calibration else [])
    write_stage_manifest(stage_dir, STAGE, config, inputs, outputs, timings=timings,
                         counts={**counts, **({"survey_windows": {k: len(w) for k, w in windows.items()}}
                                              if windows else {}), "fallbacks": {s: int(c.meta["fallback"].sum()) if len(c) else 0
                                                         for s, c in sets.items()}},
                         metrics={"evaluated_split": metrics["evaluated_split"], "accuracy": metrics["accuracy"],
                                  "metal_vs_nonmetal_accuracy": metrics["metal_vs_nonmetal_accuracy"]})


def run_train_classifier(cfg: PipelineConfig, run_dir: str | Path, force: bool = False,
                         log: Callable[[str], None] | None = None, workers: int = 1) -> dict:
    """Run the stage for ``run_dir`` (= data/<run>); returns a summary dict (``skipped``,
    ``metrics``, ``stage_dir``, timings, counts). ``workers``: processes that cut the survey
    windows (the result does not depend on it). Raises ArtefactError / ConfigError with one
    clear sentence for a missing or bad input."""
    say = log or (lambda msg: None)
    run_dir = Path(run_dir)
    cfg = with_dataset_config(cfg, run_dir)
    ccfg = cfg.classifier
    dataset = Dataset(run_dir)
    _check_dataset_splits(dataset)
    detector, a, b, roi_sha = load_detector(run_dir, dataset.manifest_sha256)
    stage_dir = run_dir / CLASSIFIER_DIR
    config = _stage_config(cfg)
    inputs = {"dataset_manifest": dataset.manifest_sha256, "roi": roi_sha}
    if not force and stage_is_current(stage_dir, config, inputs):
        return _skipped_summary(stage_dir, run_dir, say)

    t_start = time.perf_counter()
    sets = _crop_sets(dataset, detector, ccfg, say)
    t_crops = time.perf_counter() - t_start
    counts = {s: len(c) for s, c in sets.items()}
    say(f"crops ({ccfg.crop_source} boxes): train {counts['train']}, val {counts['val']}, "
        f"test {counts['test']} in {t_crops:.1f} s")
    evaluation = _evaluation_split(dataset, sets, say)
    windows, t_windows, (train_x, train_y), (select_x, select_y) = _training_data(
        run_dir, cfg, detector, a, b, sets["train"], sets["val"], say, workers)

    t1 = time.perf_counter()
    model, history = train_classifier(train_x, train_y, select_x, select_y, ccfg, n_classes=len(CLASSES), log=say)
    t_train = time.perf_counter() - t1
    best = _selected_epoch(history, bool(len(sets["val"])))
    metrics, calibration = _stage_metrics(cfg, dataset, model, sets, history, best, evaluation, windows, say)

    _write_model(stage_dir, model)
    save_json(stage_dir / CLASSIFIER_META,
              _classifier_meta(ccfg, detector, a, b, roi_sha, config, dataset, best, metrics, calibration))
    _write_history(history, stage_dir / CLASSIFIER_HISTORY)
    save_json(stage_dir / METRICS, metrics)
    _write_predictions(stage_dir, model, evaluation, ccfg.crop_source)
    _write_figures(stage_dir, run_dir.name, ccfg.crop_source, metrics, calibration)
    timings = {"crops_s": t_crops, "survey_windows_s": t_windows, "train_s": t_train,
               "total_s": time.perf_counter() - t_start}
    _write_manifest(stage_dir, config, inputs, timings, sets, windows, metrics, calibration)
    say(f"wrote {stage_dir} in {timings['total_s']:.1f} s")
    return {"skipped": False, "stage_dir": str(stage_dir), "metrics": metrics, "timings": timings,
            "counts": counts}


# --- loading -------------------------------------------------------------------------------

def load_classifier(run_dir: str | Path) -> tuple[MaterialCNN, dict]:
    """(the trained :class:`MaterialCNN` in eval mode, the classifier.json dict) of ``run_dir``.

    ``meta["detector_config"]`` is the :class:`RoiDetectorConfig` the crops were made with and
    ``meta["crop_spec"]`` the :class:`~pipelines.classifier.crops.CropSpec` of their planes and
    rows (feed both to :func:`pipelines.classifier.data.classifier_input`; a classifier.json
    without ``crop.channels`` / ``crop.crop_rows``, written before they existed, means the
    defaults). Raises ArtefactError for a missing model, a corrupt file, a bad crop entry, or a
    state_dict that does not fit the recorded architecture.
    """
    run_dir = Path(run_dir)
    stage_dir = run_dir / CLASSIFIER_DIR
    model_path, meta_path = stage_dir / CLASSIFIER_MODEL, stage_dir / CLASSIFIER_META
    hint = f"run `acgpr train-classifier --run {run_dir.name}` first"
    if not model_path.exists():
        raise ArtefactError(f"{model_path}: no trained classifier; {hint}")
    if not meta_path.exists():
        raise ArtefactError(f"{meta_path}: missing (the classifier stage did not finish); {hint}")
    meta = read_classifier_meta(meta_path)
    try:
        state = torch.load(model_path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, pickle refused, garbage bytes
        raise ArtefactError(f"{model_path}: corrupt or not a PyTorch state_dict ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else ''}); {hint} --force") from exc
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ArtefactError(f"{model_path}: not a state_dict of tensors; {hint} --force")
    return classifier_from_state(state, meta, model_path, meta_path, f"{hint} --force"), meta


def read_classifier_meta(meta_path: str | Path) -> dict:
    """A ``classifier.json`` (a run's or a site bank's copy) checked against this acgpr's
    MaterialCNN, with ``crop_spec`` (:class:`~pipelines.classifier.crops.CropSpec`) and
    ``detector_config`` (:class:`RoiDetectorConfig`) added; ArtefactError naming the file."""
    meta_path = Path(meta_path)
    try:
        meta = json.loads(meta_path.read_text())
        spec = meta["model"]
        int(spec["n_classes"]), float(spec["dropout"]), int(spec["hidden"])
        classes = list(meta["classes"])
        crop_size = int(meta["crop_size"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ArtefactError(f"{meta_path}: unreadable or incomplete classifier metadata ({exc})") from exc
    try:
        crop_spec = CropSpec.from_meta(meta.get("crop"))
        in_channels = int(meta["model"].get("in_channels", crop_spec.n_planes))  # older files: one plane
    except (ValueError, TypeError, AttributeError) as exc:
        raise ArtefactError(f"{meta_path}: bad crop entry ({exc})") from exc
    if in_channels != crop_spec.n_planes:
        raise ArtefactError(f"{meta_path}: the model takes {in_channels} input planes but the crop entry "
                            f"names {crop_spec.n_planes} ({', '.join(crop_spec.planes)})")
    if crop_size != CROP_SIZE or len(classes) != int(spec["n_classes"]):
        raise ArtefactError(f"{meta_path}: crop size {crop_size} / {len(classes)} classes do not fit "
                            f"this acgpr's {CROP_SIZE} x {CROP_SIZE} MaterialCNN with {spec['n_classes']} outputs")
    try:
        meta["detector_config"] = detector_config_from_dict(meta["detector"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtefactError(f"{meta_path}: bad detector entry ({exc})") from exc
    meta["crop_spec"] = crop_spec
    return meta


def classifier_from_state(state: dict, meta: dict, model_path: str | Path, meta_path: str | Path,
                          redo: str) -> MaterialCNN:
    """The :class:`MaterialCNN` of ``meta`` (:func:`read_classifier_meta`) with the weights
    ``state`` (name -> tensor), in eval mode; ArtefactError naming ``model_path`` (and ending in
    ``redo``) when the weights do not fit the recorded architecture."""
    spec = meta["model"]
    model = MaterialCNN(n_classes=int(spec["n_classes"]), dropout=float(spec["dropout"]), hidden=int(spec["hidden"]),
                        in_channels=meta["crop_spec"].n_planes)
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    got = {k: tuple(v.shape) for k, v in state.items()}
    if expected != got:
        missing = sorted(set(expected) - set(got))
        bad = sorted(k for k in set(expected) & set(got) if expected[k] != got[k])
        what = (f"shape of {bad[0]} is {got[bad[0]]}, expected {expected[bad[0]]}" if bad
                else f"missing {missing[0]}" if missing else f"unexpected {sorted(set(got) - set(expected))[0]}")
        raise ArtefactError(f"{model_path}: checkpoint from another config (does not match the MaterialCNN "
                            f"of {Path(meta_path).name}: {what}); {redo}")
    model.load_state_dict(state)
    model.eval()
    return model


__all__ = ["STAGE", "classification_metrics", "load_classifier", "load_detector", "run_train_classifier",
           "separability_metrics"]
