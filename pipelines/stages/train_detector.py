"""The ``train-detector`` stage: the learned B-scan detector, pretrained on simulated walls and
fine-tuned on P-GPR, with the experiment that says what the simulator is worth.

``run_train_detector(cfg, run_dir)`` reads the wall dataset ``run_dir/scenes`` (``acgpr
generate --preset pgpr``) and P-GPR's train and val splits, and writes ``run_dir/detector/``:

- ``model.npz`` + ``model_card.md``: the shipped candidate, (c) below (numpy weights,
  :mod:`.model_file`); ``metrics.json``: every experiment's P-GPR val metrics
  (:func:`pipelines.detector.metrics.detection_report`), training histories and times;
  ``examples.png``; ``manifest.json`` (config, inputs' hashes, outputs' hashes).

Experiments, all scored on P-GPR val (the test split is never read):

- (a) ``sim_only``: pretraining on the simulated train walls, checkpoint chosen on the
  simulated val walls: zero real labels;
- (b) ``real_only``: the same network from random weights on P-GPR train for the steps of
  both phases together (equal compute);
- (c) ``sim_then_real``: (a) fine-tuned on P-GPR train;
- (c) with a fraction of P-GPR train (``real_fractions``): does pretraining save labels?
- (d) ``entropy``: the paper's Renyi-entropy RoI detector (``detect_rois``, detector
  defaults: it was never fitted to walls), every box labelled with the majority class steel
  and scored by r_i, for the same metrics.

Every learned model's checkpoint (fine-tuning phases) and score threshold (the maximum F1 at
IoU 0.5) are chosen on P-GPR val, so its val numbers are a selection's, not a held-out test's.

With ``detector.pretrain_steps = 0`` (the ``pgpr-long`` preset) there is no simulation: no wall
dataset is read, the shipped model is (b) ``real_only`` trained for ``finetune_steps`` at
``finetune_lr``, and the fewer-labels experiments are real-only too. With ``detector.init_model``
as well (the ``finetune`` preset: a user's own labels in ``detector.pgpr_root``) that training
starts from a model file's weights (:mod:`pipelines.detector.warm_start`) and is recorded as
``fine_tuned``; ``detector.replay_root`` mixes a second labelled folder's train images into the
draws (what the starting model was trained on, so that it is kept).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from pipelines.layout import DETECTOR_DIR, MANIFEST, RunLayout, SCENES_DIR
from pipelines.artefacts import ArtefactError, save_json, sha256_of, stage_is_current, write_stage_manifest
from pipelines.config import ConfigError, PipelineConfig, config_dict

from pipelines.detector.metrics import detection_report
from pipelines.detector.model_file import save_detector
from pipelines.vocabulary import DETECTOR_CLASSES
from pipelines.detector.pgpr import load_split
from pipelines.readers.pgpr import default_pgpr_root

OUTPUTS = ("model.npz", "model_card.md", "metrics.json", "examples.png")

__all__ = ["run_train_detector", "choose_threshold", "entropy_predictions", "ship_model", "rescore_stage"]


def choose_threshold(preds, truths, grid=np.round(np.arange(0.05, 0.951, 0.025), 3)) -> float:
    """The score threshold with the highest F1 of precision and recall at IoU 0.5. When several
    neighbouring thresholds tie (a small or easy validation set), the middle of the longest run
    of them: the threshold farthest from where F1 drops on either side, not the run's lowest edge
    (which would keep every weak box the set happened not to hold). F1 = 0 everywhere: the lowest."""
    from pipelines.detector.metrics import precision_recall

    f1 = np.zeros(len(grid))
    for i, t in enumerate(grid):
        pr = precision_recall(preds, truths, len(DETECTOR_CLASSES), float(t), 0.5)
        p, r = pr["precision"] or 0.0, pr["recall"] or 0.0
        f1[i] = 2 * p * r / (p + r) if p + r > 0 else 0.0
    if f1.max() <= 0:  # nothing right at any threshold: keep the most boxes to look at
        return float(grid[0])
    return float(grid[_middle_of_longest_run(f1 >= f1.max() - 1e-12)])


def _middle_of_longest_run(on: np.ndarray) -> int:
    """Index of the middle (the lower of two middles) of the longest run of True in ``on`` (the first such run)."""
    best, start, best_len = 0, None, 0
    for i, v in enumerate(list(on) + [False]):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start > best_len:
                best, best_len = start + (i - start - 1) // 2, i - start
            start = None
    return best


def entropy_predictions(images) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(d): the paper's entropy RoIs of each image (rows = time) with detector defaults; class
    steel; score r_i (0 when none)."""
    from pipelines.roi.detector import RoiDetectorConfig, detect_rois, roi_reward

    out = []
    for im in images:
        bscan = im.image.T.astype(np.float64)  # (traces, samples)
        rois = detect_rois(bscan, 8e-9 / bscan.shape[1], RoiDetectorConfig(), max_rois=20)
        boxes = np.array([[r.box[0], r.box[1], r.box[2], r.box[3]] for r in rois], dtype=np.float64).reshape(-1, 4)
        scores = np.array([roi_reward(r) for r in rois], dtype=np.float64)
        if scores.size and scores.max() > 0:
            scores = scores / scores.max()
        out.append((boxes, np.zeros(len(boxes), dtype=np.int64), scores))
    return out


def _predict_all(model, images, flip: bool = False, box_nms_iou: float = 0.0, column_scales=(1.0,)):
    """Predictions (boxes, classes, scores >= 0.01) of a trained CenterNet on every image, through
    the numpy inference ``acgpr detect`` uses (weights exported as they are shipped; per-class box
    suppression at ``box_nms_iou``, 0: none; boxes of ``column_scales`` fused)."""
    from pipelines.detector.model_file import DetectorModel
    from pipelines.detector.numpy_net import export_weights

    m = DetectorModel(export_weights(model.state_dict()), {"classes": list(DETECTOR_CLASSES), "score_threshold": 0.01,
                                                           "box_nms_iou": box_nms_iou,
                                                           "column_scales": list(column_scales), **_input_meta(model)})
    return _predictions(m, images, flip)


def _predictions(m, images, flip: bool | None = None) -> list:
    """(boxes, classes, scores >= 0.01) of a model file's model ``m`` on every image, decoded as
    its meta says (``flip``: the mirror average, None: the meta's)."""
    from pipelines.detector.infer import detect_image

    return [(d.boxes, d.classes, d.scores) for d in (detect_image(m, im.image, 0.01, flip_average=flip)
                                                      for im in images)]


def _input_meta(model) -> dict:
    """The model file's meta that says how to feed and decode ``model``: its box head and input planes."""
    return {"box_head": model.box_head, "background_plane": model.stem[0].in_channels == 2}


def _score(model, images) -> tuple[dict, float, bool]:
    """The P-GPR report of ``model`` at its best operating point on ``images`` (the val split):
    with or without the left-right mirror average, whichever gives the higher mAP@0.5, and the
    score threshold of the highest F1, decoded as the shipped model is (box suppression at
    BOX_NMS_IOU, the boxes of DEFAULT_TTA_SCALES fused). Returns (report, threshold, flip_average)."""
    from pipelines.detector.infer import BOX_NMS_IOU, DEFAULT_TTA_SCALES

    truths = [(im.boxes, im.classes) for im in images]
    best = None
    for flip in (False, True):
        preds = _predict_all(model, images, flip, BOX_NMS_IOU, DEFAULT_TTA_SCALES)
        thr = choose_threshold(preds, truths)
        rep = detection_report(preds, truths, DETECTOR_CLASSES, thr)
        rep["flip_average"] = flip
        if best is None or (rep["map50"] or 0) > (best[0]["map50"] or 0):
            best = (rep, thr, flip)
    return best


def _subset(images, fraction: float, seed: int):
    rng = np.random.default_rng(seed)
    k = max(1, int(round(fraction * len(images))))
    keep = sorted(rng.choice(len(images), size=k, replace=False).tolist())
    return [images[i] for i in keep]


def _sim_val_images(records, seed: int, n: int = 48):
    """Fixed renderings of the simulated val walls (a real-label-free checkpoint choice)."""
    from pipelines.detector.pgpr import PgprImage
    from pipelines.detector.render import render_record

    rng = np.random.default_rng(seed)
    out = []
    for k in range(min(n, 4 * len(records))):
        r = records[k % len(records)]
        img, boxes, classes = render_record(r["traces"], r["spacing"], r["dt"], r["boxes_m"], r["classes"], rng)
        out.append(PgprImage(img, boxes, classes, f"sim{r['scene_id']}_{k}", "sim"))
    return out


def _f(v) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _scales_note(meta: dict) -> str:
    """The card's words on the model's decoding beyond one detection: column scales, box suppression."""
    scales, nms = meta.get("column_scales", [1.0]), meta.get("box_nms_iou", 0)
    out = f", boxes of column scales {', '.join(f'{f:g}' for f in scales)} fused" if list(scales) != [1.0] else ""
    return out + (f", per-class box suppression at IoU {nms:g}" if nms else "")


PGPR_CREDIT = ("P-GPR: Yue, Qin, Zhu, Ye, Wang, 'P-GPR: a Ground Penetrating Radar Dataset for Pipeline Detection', "
               "CIKM '26; licensed CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/).")


def _data_lines(meta: dict) -> list[str]:
    """The card's "Training data" bullets."""
    t = meta["training"]
    real_only, init, labels = t["pretrain_steps"] == 0, t.get("init_model"), t.get("labels", "P-GPR")
    if init:
        lines = [f"- Starting point: the detector model `{init}` (its own card says what it was trained on; the "
                 f"shipped one: P-GPR, 191 images). {PGPR_CREDIT} The shipped model's weights are derived from "
                 "P-GPR, and so are these.",
                 f"- Fine-tuning: the train split of {labels} ({t['real_images']} images), batch norms frozen at the "
                 "starting model's (pipelines.detector.warm_start)."]
    else:
        lines = [("- No simulation pretraining: trained from random weights (with all 191 images simulation "
                  "pretraining gave nothing at the short schedule nor at the long one, docs/results.md "
                  "section 5)." if real_only else
                  f"- Pretraining: {t['sim_records']} simulated indoor walls (acgpr generate --preset pgpr: "
                  "reinforced concrete with one or two rebar layers, lightweight brick with mortar joints, plaster and "
                  "tile layers, water-filled PPR pipes and air-filled PVC conduits, 1.6 GHz), rendered with randomised "
                  "column spacing, gain, polarity, noise, banding, blur and gray mapping."),
                 f"- {'Training' if real_only else 'Fine-tuning'}: {labels} train split ({t['real_images']} images). "
                 f"{PGPR_CREDIT} These weights are derived from it."]
    if t.get("replay_images"):
        lines.append(f"- Replayed: {t['replay_images']} train images of {t['replay_labels']}, "
                     f"{t['replay_fraction']:.0%} of the training draws.")
    if t.get("instrument_lines"):
        lines.append(f"- Other instruments: {t['instrument_lines']} simulated lab-slab rebar rows recorded by 1-2.6 GHz "
                     f"instrument profiles and read as field files (pipelines.detector.instruments), "
                     f"{t.get('instrument_fraction', 0):.0%} of the training draws.")
    lines.append("- No downloaded weights: the network starts from " +
                 ("the model file's weights." if init else "random initialisation."))
    return lines


def _card(meta: dict, metrics: dict, cmd: str) -> str:
    c = metrics["experiments"][metrics["shipped"]]["val"]
    o = c["one_to_one_iou30"]
    t = meta["training"]
    real_only, labels = t["pretrain_steps"] == 0, t.get("labels", "P-GPR")
    head = {"dense": "dense box head (distances to the four sides, GIoU loss)",
            "dense_iou": "dense box head (distances to the four sides, GIoU loss) with an IoU branch in the score"
            }.get(meta.get("box_head"), "CenterNet size and offset head")
    how = (f"fine-tuned on {labels}" if t.get("init_model") else
           "P-GPR " + ("trained" if real_only else "fine-tuned"))
    lines = [f"# acgpr B-scan detector (CenterNet, {how})", "",
             "What: boxes around hyperbolas in 8-bit GPR B-scan images (256 rows over 8 ns, columns along the "
             "line), class steel (rebar) or pipe, with a score. Network: a compact CenterNet heatmap with a "
             f"{head}{', a background-removed second input plane' if meta.get('background_plane') else ''}.", "",
             "## Training data", "", *_data_lines(meta), "",
             "## Made by", "", f"`{cmd}`", "",
             f"acgpr commit {t.get('commit', 'unknown')}, {t['written']}; {t['seconds']:.0f} s of training on "
             f"{t['machine']} ({'' if real_only else str(t['pretrain_steps']) + ' pretraining + '}"
             f"{t['finetune_steps']} {'' if real_only else 'fine-tuning '}steps"
             f"{', weights averaged (EMA ' + str(t['ema_decay']) + ')' if t.get('ema_decay') else ''}).", "",
             f"## {labels} val ({metrics.get('images', 56)} images; checkpoint and threshold chosen on it)", "",
             f"Score threshold {meta['score_threshold']:.3f}"
             f"{' (the image and its left-right mirror averaged)' if meta.get('flip_average') else ''}"
             f"{_scales_note(meta)}: "
             f"precision {_f(c['precision'])}, recall "
             f"{_f(c['recall'])} at IoU 0.5; mAP@0.5 {_f(c['map50'])}, mAP@[0.5:0.95] {_f(c['map50_95'])}; "
             f"one-to-one at IoU 0.3: recall {_f(o['recall'])}, precision {_f(o['precision'])}, steel vs pipe "
             f"on matched boxes {_f(o['class_accuracy'])}.", "",
             "| class | precision | recall | AP@0.5 | AP@[0.5:0.95] |", "|---|---|---|---|---|"]
    for name, v in c["per_class"].items():
        lines.append(f"| {name} | {_f(v['precision'])} | {_f(v['recall'])} | {_f(v['ap50'])} | {_f(v['ap50_95'])} |")
    lines += ["", f"Limits: trained on one indoor site's two 1.6 GHz devices{'' if real_only else ' and on simulated walls'}"
              f"{' and simulated rebar rows' if t.get('instrument_lines') else ''}"
              f"{' before the fine-tuning on ' + labels if t.get('init_model') else ''}; other antennas, media and "
              "time windows need a B-scan resampled to 256 rows over 8 ns "
              "(acgpr detect does that from a file's header) and may need fine-tuning.", ""]
    return "\n".join(lines)


def _plot_examples(model, images, threshold: float, out: Path, flip: bool = False, n: int = 4) -> None:
    from matplotlib.patches import Rectangle

    from pipelines.artefacts import save_png
    from pipelines.plotting import new_figure

    picks = images[:n]
    fig = new_figure(11, 2.4 * len(picks))
    axes = np.atleast_1d(fig.subplots(len(picks), 1))
    from pipelines.detector.infer import BOX_NMS_IOU, DEFAULT_TTA_SCALES

    preds = _predict_all(model, picks, flip, BOX_NMS_IOU, DEFAULT_TTA_SCALES)
    for ax, im, (b, c, s) in zip(axes, picks, preds):
        ax.imshow(im.image, cmap="gray", vmin=0, vmax=255, aspect="auto", interpolation="nearest")
        for box in im.boxes:
            ax.add_patch(Rectangle((box[0], box[1]), box[2] - box[0], box[3] - box[1], fill=False, color="yellow",
                                   lw=0.8, ls="--"))
        for box, cl, sc in zip(b, c, s):
            if sc >= threshold:
                ax.add_patch(Rectangle((box[0], box[1]), box[2] - box[0], box[3] - box[1], fill=False,
                                       color="tab:red" if cl == 0 else "tab:green", lw=1.2))
                ax.text(box[0], box[1] - 2, f"{DETECTOR_CLASSES[cl]} {sc:.2f}", color="white", fontsize=6)
        ax.set_title(f"{im.name}: labels dashed yellow, detections (steel red, pipe green)", fontsize=8)
    fig.tight_layout()
    save_png(fig, out, dpi=90)


def _git_commit() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                              cwd=Path(__file__).parent).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_train_detector(cfg: PipelineConfig, run_dir: str | Path, force: bool = False,
                       log: Callable[[str], None] | None = None, command: str = "acgpr train-detector") -> dict:
    """Train and score the detector (module doc); returns a summary dict."""
    import torch

    from pipelines.detector.numpy_net import export_weights

    say = log or (lambda _m: None)
    dcfg = cfg.detector
    run_dir = Path(run_dir)
    scenes = RunLayout(run_dir).scenes
    root = _check_sources(cfg, run_dir, scenes)
    init = _init_model(dcfg)
    real_only = dcfg.pretrain_steps == 0
    stage_dir = run_dir / DETECTOR_DIR
    stage_cfg = {"detector": config_dict(dcfg), "walls": config_dict(cfg.walls)}
    inputs = {"pgpr_train_val": _pgpr_digest(root)}
    if not real_only:
        inputs[f"{SCENES_DIR}/{MANIFEST}"] = sha256_of(scenes / MANIFEST)
    if init is not None:
        inputs["init_model"] = sha256_of(init.path)
    replay_root = Path(dcfg.replay_root)
    if dcfg.replay_root:
        if not replay_root.is_dir():
            raise ArtefactError(f"{replay_root}: detector.replay_root is not a folder")
        inputs["replay_train_val"] = _pgpr_digest(replay_root)
    if not force and stage_is_current(stage_dir, stage_cfg, inputs):
        say(f"{stage_dir}: current for this dataset and config; nothing to do (--force retrains)")
        return {"stage_dir": stage_dir, "skipped": True,
                "metrics": json.loads((stage_dir / "metrics.json").read_text())}
    if dcfg.threads:
        torch.set_num_threads(dcfg.threads)
    t_start = time.perf_counter()
    data = _load_images(None if real_only else scenes, root, say)
    data.instrument_lines = instrument_lines(dcfg, stage_dir, say)
    if dcfg.replay_root:
        data.replay = load_split(replay_root, "train")
        say(f"replay: {len(data.replay)} train images of {_labels_name(replay_root)} at {dcfg.replay_fraction:.0%}")
    runs = _Trainings(dcfg, data, say, init)
    if real_only:
        t_pre, shipped = 0.0, "fine_tuned" if init is not None else "real_only"
        model_c, t_c, thr_c, flip_c = runs.real_only_all()
    else:
        t_pre, shipped = runs.pretrain(), "sim_then_real"
        stage_dir.mkdir(parents=True, exist_ok=True)
        torch.save(runs.pre_state, stage_dir / "pretrained.pt")  # the sim-only model, for further fine-tuning runs
        model_c, t_c, thr_c, flip_c = runs.finetune_all(t_pre)
    if dcfg.experiments:
        runs.label_experiments(t_pre)
    runs.experiments["entropy"] = _entropy_experiment(data.real_val)
    total = time.perf_counter() - t_start
    metrics = {"split": "val", "pgpr_root": str(root), "images": len(data.real_val), "experiments": runs.experiments,
               "shipped": shipped, "score_threshold": thr_c,
               "note": "checkpoints (fine-tuning) and score thresholds were chosen on this split",
               "seconds": round(total, 1)}
    stage_dir.mkdir(parents=True, exist_ok=True)
    (stage_dir / "manifest.json").unlink(missing_ok=True)
    meta = _model_meta(runs, model_c, thr_c, flip_c, t_pre + t_c, shipped)
    meta["training"]["labels"] = _labels_name(root)
    if data.replay:
        meta["training"].update(replay_images=len(data.replay), replay_labels=_labels_name(replay_root),
                                replay_fraction=dcfg.replay_fraction)
    if init is not None:
        meta["training"]["init_model"] = "shipped" if dcfg.init_model == "shipped" else init.path.name
    save_detector(stage_dir / "model.npz", export_weights(model_c.state_dict()), meta)
    (stage_dir / "model_card.md").write_text(_card(meta, metrics, command))
    save_json(stage_dir / "metrics.json", metrics)
    _plot_examples(model_c, data.real_val, thr_c, stage_dir / "examples.png", flip_c)
    write_stage_manifest(stage_dir, "train-detector", stage_cfg, inputs, list(OUTPUTS),
                         timings={"total_s": round(total, 1), "pretrain_s": round(t_pre, 1), "finetune_s": round(t_c, 1)})
    return {"stage_dir": stage_dir, "skipped": False, "metrics": metrics}


def _check_sources(cfg: PipelineConfig, run_dir: Path, scenes: Path) -> Path:
    """The P-GPR root, after checking that the config is of the wall family and that the wall
    dataset ``scenes`` and P-GPR are there (ConfigError, ArtefactError otherwise)."""
    if cfg.generate.family != "wall":
        raise ConfigError("train-detector trains on the wall family: use --preset pgpr (generate.family = wall)")
    if cfg.detector.pretrain_steps and not (scenes / "manifest.json").exists():
        raise ArtefactError(f"{scenes}: no complete wall dataset; run `acgpr generate --preset {cfg.preset} "
                            f"--run {run_dir.name}` first")
    dcfg = cfg.detector
    root = Path(dcfg.pgpr_root) if dcfg.pgpr_root else default_pgpr_root()
    if not root.is_dir():
        raise ArtefactError(f"{root}: P-GPR not found (set detector.pgpr_root or $ACGPR_PGPR_ROOT)")
    return root


def _init_model(dcfg):
    """The model file ``detector.init_model`` names (None when empty), after checking that the
    section's network fields are the file's (ConfigError naming those that differ)."""
    if not dcfg.init_model:
        return None
    from pipelines.detector.model_file import load_detector
    from pipelines.detector.warm_start import architecture_of

    model = load_detector(None if dcfg.init_model == "shipped" else dcfg.init_model)
    arch = architecture_of(model)
    diffs = [f"detector.{k} = {getattr(dcfg, k)!r}, the file {getattr(arch, k)!r}"
             for k in ("box_head", "background_plane", "capacity", "width") if getattr(dcfg, k) != getattr(arch, k)]
    if diffs:
        raise ConfigError(f"{model.path}: detector.init_model's network differs from the [detector] section "
                          f"({'; '.join(diffs)}): set those fields to the file's")
    if arch.n_classes != len(DETECTOR_CLASSES):
        raise ConfigError(f"{model.path}: {arch.n_classes} classes, the detector trains {len(DETECTOR_CLASSES)}")
    return model


def _labels_name(root: Path) -> str:
    """How the card names the labelled images: "P-GPR" for P-GPR's root, else the folder's path."""
    return "P-GPR" if root.resolve() == default_pgpr_root().resolve() else f"`{root}`"


@dataclass
class _TrainingData:
    """The stage's training and scoring data."""

    sim_train: list  # simulated wall records, :func:`~pipelines.generate.walls.wall_records`
    sim_val: list  # the same, val split (the last 4 train walls when it is empty)
    real_train: list  # P-GPR train images, :func:`~pipelines.detector.pgpr.load_split`
    real_val: list  # P-GPR val images
    instrument_lines: list = field(default_factory=list)  # :func:`~pipelines.detector.instruments.instrument_examples`
    replay: list = field(default_factory=list)  # the train images of ``detector.replay_root``


def _load_images(scenes: Path | None, root: Path, say: Callable[[str], None]) -> _TrainingData:
    """The simulated walls of ``scenes`` (none when None) and P-GPR's train and val images under
    ``root``, saying how many."""
    from pipelines.generate.walls import wall_records

    sim_train = wall_records(scenes, "train") if scenes is not None else []
    sim_val = (wall_records(scenes, "val") or sim_train[-4:]) if scenes is not None else []
    real_train, real_val = load_split(root, "train"), load_split(root, "val")
    say(f"simulated walls: {len(sim_train)} train, {len(sim_val)} val; {_labels_name(root)}: {len(real_train)} train, "
        f"{len(real_val)} val images")
    return _TrainingData(sim_train, sim_val, real_train, real_val)


def instrument_lines(dcfg, stage_dir: Path, say: Callable[[str], None]) -> list:
    """The ``detector.instrument_lines`` simulated lines of other instruments
    (:func:`pipelines.detector.instruments.instrument_examples`, seed ``detector.seed``), read from
    ``stage_dir`` when a file of the same count and seed is there, else simulated and kept there."""
    from pipelines.detector.instruments import instrument_examples, load_examples, save_examples

    if not dcfg.instrument_lines:
        return []
    path = stage_dir / f"instrument_lines_{dcfg.instrument_lines}_seed{dcfg.seed}.npz"
    if path.exists():
        lines = load_examples(path)
        say(f"{path}: {len(lines)} simulated instrument lines")
        return lines
    t = time.perf_counter()
    lines = instrument_examples(dcfg.instrument_lines, dcfg.seed, log=say)
    stage_dir.mkdir(parents=True, exist_ok=True)
    save_examples(path, lines)
    say(f"simulated {len(lines)} instrument lines in {time.perf_counter() - t:.0f} s -> {path}")
    return lines


class _Trainings:
    """The experiments' trainings, each scored on P-GPR val as it ends; ``experiments`` holds
    their records (metrics.json's), by name, in the order they ran."""

    def __init__(self, dcfg, data: _TrainingData, say: Callable[[str], None], init=None):
        from pipelines.detector.train import DetectorRun

        self.dcfg, self.data, self.say, self.init = dcfg, data, say, init  # init: a DetectorModel to start from
        self.pre_cfg = DetectorRun(dcfg, steps=dcfg.pretrain_steps, learning_rate=dcfg.pretrain_lr, seed=dcfg.seed)
        self.fine_cfg = DetectorRun(dcfg, steps=dcfg.finetune_steps, learning_rate=dcfg.finetune_lr,
                                    seed=dcfg.seed + 1)
        self.experiments: dict[str, dict] = {}
        self.pre_state: dict | None = None  # the pretrained weights (state dict), set by :meth:`pretrain`

    def record(self, name: str, model, history, seconds: float, what: str) -> tuple[float, bool]:
        """Score ``model`` on P-GPR val and keep it under ``name``; returns (threshold, flip_average)."""
        rep, thr, flip = _score(model, self.data.real_val)
        self.experiments[name] = {"what": what, "val": rep, "history": history, "train_seconds": round(seconds, 1)}
        self.say(f"{name}: val mAP@0.5 {rep['map50']:.3f}, P {rep['precision'] or 0:.3f} R {rep['recall'] or 0:.3f} "
                 f"at score {thr:.3f}{' (mirror averaged)' if flip else ''} ({seconds:.0f} s)")
        return thr, flip

    def pretrain(self) -> float:
        """(a): pretraining on the simulated walls, recorded as ``sim_only``; keeps its weights in
        ``pre_state``. Returns its training time in seconds."""
        from pipelines.detector.train import SimSource, train_detector

        self.say(f"(a) pretraining on simulated walls, {self.pre_cfg.steps} steps")
        t = time.perf_counter()
        sim_model, h_pre = train_detector(SimSource(self.data.sim_train), self.pre_cfg,
                                          _sim_val_images(self.data.sim_val, self.dcfg.seed), log=self.say)
        t_pre = time.perf_counter() - t
        self.record("sim_only", sim_model, h_pre, t_pre, "simulation only: pretrained on simulated walls, checkpoint "
                                                         "chosen on simulated val walls; zero real labels")
        self.pre_state = {k: v.clone() for k, v in sim_model.state_dict().items()}
        return t_pre

    def source(self, images):
        """``images`` as a training source, with the simulated instrument lines mixed in at
        ``instrument_fraction`` and the replayed images at ``replay_fraction`` when there are any."""
        from pipelines.detector.train import ImageSource, MixedSource

        parts, weights = [ImageSource(images)], [1.0]
        if self.data.instrument_lines:
            parts.append(ImageSource(self.data.instrument_lines))
            weights.append(self.dcfg.instrument_fraction)
        if self.data.replay:
            parts.append(ImageSource(self.data.replay))
            weights.append(self.dcfg.replay_fraction)
        if len(parts) == 1:
            return parts[0]
        weights[0] = 1.0 - sum(weights[1:])
        return MixedSource(parts, weights)

    def finetune(self, images, seed_offset: int = 0):
        """The pretrained network fine-tuned on ``images``: (model, history)."""
        from pipelines.detector.train import new_model, train_detector

        m = new_model(self.dcfg)
        m.load_state_dict(self.pre_state)
        return train_detector(self.source(images), replace(self.fine_cfg, seed=self.fine_cfg.seed + seed_offset),
                              self.data.real_val, model=m, log=self.say)

    def real_only(self, images, seed_offset: int = 0):
        """The network from random weights trained on ``images`` for the steps of both phases: (model, history)."""
        from pipelines.detector.train import train_detector

        source = self.source(images)
        run = replace(self.fine_cfg, steps=self.pre_cfg.steps + self.fine_cfg.steps,
                      learning_rate=self.dcfg.pretrain_lr, seed=self.fine_cfg.seed + seed_offset)
        return train_detector(source, run, self.data.real_val, log=self.say)

    def finetune_all(self, t_pre: float) -> tuple[Any, float, float, bool]:
        """(c): fine-tuning on all P-GPR train images, recorded as ``sim_then_real`` (the shipped
        model). Returns (model, fine-tuning seconds, score threshold, flip_average)."""
        self.say(f"(c) fine-tuning on P-GPR train, {self.fine_cfg.steps} steps")
        t = time.perf_counter()
        model_c, h_c = self.finetune(self.data.real_train)
        t_c = time.perf_counter() - t
        thr_c, flip_c = self.record("sim_then_real", model_c, h_c, t_pre + t_c, "pretrained on simulated walls, "
                                                                                "fine-tuned on all P-GPR train images")
        return model_c, t_c, thr_c, flip_c

    def real_only_all(self) -> tuple[Any, float, float, bool]:
        """(b) without simulation (``pretrain_steps`` = 0): random weights (or the ``init`` model
        file's) trained on all train images for ``finetune_steps`` at ``finetune_lr``, recorded as
        ``real_only`` (``fine_tuned``), the shipped model. Returns (model, seconds, score threshold,
        flip_average)."""
        from pipelines.detector.train import train_detector
        from pipelines.detector.warm_start import model_from_file

        start = model_from_file(self.init) if self.init is not None else None
        self.say(f"(b) {'from ' + str(self.init.path) if start is not None else 'real only, from random weights'}, "
                 f"{self.fine_cfg.steps} steps")
        t = time.perf_counter()
        model, hist = train_detector(self.source(self.data.real_train), self.fine_cfg, self.data.real_val, model=start,
                                     log=self.say)
        sec = time.perf_counter() - t
        if start is not None:
            thr, flip = self.record("fine_tuned", model, hist, sec, f"{self.init.path.name} fine-tuned on all train "
                                                                    "images (batch norms frozen)")
        else:
            thr, flip = self.record("real_only", model, hist, sec, "random weights, trained on all P-GPR train images "
                                                                   "(no simulation)")
        return model, sec, thr, flip

    def label_experiments(self, t_pre: float) -> None:
        """(b) real only on all P-GPR train images, then (c) and (b) on each of ``real_fractions`` of
        them; without simulation (``pretrain_steps`` = 0) only (b) on the fractions."""
        real_train = self.data.real_train
        if not self.dcfg.pretrain_steps:
            from pipelines.detector.train import ImageSource, train_detector

            for frac in self.dcfg.real_fractions:
                sub = _subset(real_train, frac, self.dcfg.seed + int(frac * 1000))
                self.say(f"(b) real only on {len(sub)} P-GPR train images ({frac:g})")
                t = time.perf_counter()
                run = replace(self.fine_cfg, seed=self.fine_cfg.seed + int(frac * 1000))
                mb, hb = train_detector(ImageSource(sub), run, self.data.real_val, log=self.say)
                self.record(f"real_only_{frac:g}", mb, hb, time.perf_counter() - t,
                            f"random weights, trained on {len(sub)} of {len(real_train)} P-GPR train images")
            return
        self.say(f"(b) real only, from random weights, {self.pre_cfg.steps + self.fine_cfg.steps} steps")
        t = time.perf_counter()
        model_b, h_b = self.real_only(real_train)
        self.record("real_only", model_b, h_b, time.perf_counter() - t, "random weights, trained on all P-GPR train "
                                                                        "images for the steps of both phases")
        for frac in self.dcfg.real_fractions:
            sub = _subset(real_train, frac, self.dcfg.seed + int(frac * 1000))
            self.say(f"(c) fine-tuning on {len(sub)} P-GPR train images ({frac:g})")
            t = time.perf_counter()
            m, h = self.finetune(sub, seed_offset=int(frac * 1000))
            self.record(f"sim_then_real_{frac:g}", m, h, t_pre + time.perf_counter() - t,
                        f"pretrained on simulated walls, fine-tuned on {len(sub)} of {len(real_train)} P-GPR train "
                        "images")
            self.say(f"(b) real only on the same {len(sub)} images")
            t = time.perf_counter()
            mb, hb = self.real_only(sub, seed_offset=int(frac * 1000))
            self.record(f"real_only_{frac:g}", mb, hb, time.perf_counter() - t,
                        f"random weights, trained on the same {len(sub)} P-GPR train images")


def _entropy_experiment(real_val) -> dict:
    """(d): the paper's entropy RoI detector on P-GPR val, at its best-F1 score threshold."""
    preds_d = entropy_predictions(real_val)
    truths = [(im.boxes, im.classes) for im in real_val]
    thr_d = choose_threshold(preds_d, truths)
    return {"what": "the paper's Renyi-entropy RoI detector (detect_rois, detector defaults), "
                    "every box class steel, score r_i / max r_i of the image",
            "val": detection_report(preds_d, truths, DETECTOR_CLASSES, thr_d)}


def _model_meta(runs: _Trainings, model_c, thr_c: float, flip_c: bool, seconds: float,
                shipped: str = "sim_then_real") -> dict:
    """model.npz's metadata of the shipped model ``model_c`` (``seconds``: its training time;
    ``shipped``: its experiment's name)."""
    from pipelines.detector.infer import BOX_NMS_IOU, DEFAULT_TTA_SCALES

    return {"classes": list(DETECTOR_CLASSES), "score_threshold": thr_c, "flip_average": flip_c,
            "box_nms_iou": BOX_NMS_IOU, "column_scales": list(DEFAULT_TTA_SCALES), "width": model_c.width, "stride": 4, "image_rows": 256, **_input_meta(model_c),
            "training": {"sim_records": len(runs.data.sim_train), "real_images": len(runs.data.real_train),
                         "seconds": seconds, "written": time.strftime("%Y-%m-%d"), "commit": _git_commit(),
                         "machine": "2 CPU cores", "pretrain_steps": runs.pre_cfg.steps,
                         "finetune_steps": runs.fine_cfg.steps, "ema_decay": runs.dcfg.ema_decay,
                         "instrument_lines": len(runs.data.instrument_lines),
                         "instrument_fraction": runs.dcfg.instrument_fraction,
                         "val_map50": runs.experiments[shipped]["val"]["map50"]}}


def rescore_stage(stage_dir: str | Path, command: str, say: Callable[[str], None] = lambda msg: None) -> dict:
    """Re-score a trained stage's model on P-GPR val as the stage would score it today, without
    retraining: its box suppression set to :data:`~pipelines.detector.infer.BOX_NMS_IOU` and its
    column scales to ``DEFAULT_TTA_SCALES``, the score threshold chosen again (highest F1) with the
    model's mirror average; ``model.npz``, the card,
    ``metrics.json`` (the shipped experiment's val report) and the manifest rewritten. For a
    change of decoding (the weights are the stage's, so a retraining at the same config and
    seed gives the same). Returns the new val report."""
    from pipelines.detector.infer import BOX_NMS_IOU, DEFAULT_TTA_SCALES
    from pipelines.detector.model_file import DetectorModel, load_detector, save_detector

    stage_dir = Path(stage_dir)
    needed = ("manifest.json", "metrics.json", "model.npz", "model_card.md")
    missing = [n for n in needed if not (stage_dir / n).is_file()]
    if missing:
        raise ArtefactError(f"{stage_dir}: no trained detector stage to re-score (missing {', '.join(missing)}); "
                            "train it first with acgpr train-detector")
    manifest = json.loads((stage_dir / "manifest.json").read_text())
    metrics = json.loads((stage_dir / "metrics.json").read_text())
    model = load_detector(stage_dir / "model.npz")
    meta = {k: v for k, v in model.meta.items() if k not in ("format", "version")}
    meta["box_nms_iou"], meta["column_scales"] = BOX_NMS_IOU, list(DEFAULT_TTA_SCALES)
    val = load_split(Path(metrics["pgpr_root"]), "val")
    truths = [(im.boxes, im.classes) for im in val]
    preds = _predictions(DetectorModel(model.weights, meta), val)
    meta["score_threshold"] = thr = choose_threshold(preds, truths)
    rep = detection_report(preds, truths, DETECTOR_CLASSES, thr)
    rep["flip_average"] = bool(meta.get("flip_average", False))
    metrics["experiments"][metrics["shipped"]]["val"] = rep
    metrics["score_threshold"] = thr
    metrics["rescored"] = {"box_nms_iou": BOX_NMS_IOU, "column_scales": list(DEFAULT_TTA_SCALES), "command": command, "written": time.strftime("%Y-%m-%d"),
                           "commit": _git_commit()}
    old_card = (stage_dir / "model_card.md").read_text()
    made_by = old_card.split("## Made by", 1)[1].split("`")[1] if "## Made by" in old_card else "unknown"
    save_detector(stage_dir / "model.npz", model.weights, meta)
    (stage_dir / "model_card.md").write_text(_card(meta, metrics, made_by) + f"\nRe-scored without retraining "
                                             f"(per-class box suppression at IoU {BOX_NMS_IOU}, the boxes of column "
                                             f"scales {', '.join(f'{f:g}' for f in DEFAULT_TTA_SCALES)} fused, the "
                                             f"threshold chosen again on val): `{command}`, acgpr commit {_git_commit()}.\n")
    save_json(stage_dir / "metrics.json", metrics)
    write_stage_manifest(stage_dir, "train-detector", manifest["config"], manifest["inputs"], list(OUTPUTS),
                         timings=manifest.get("timings", {}))
    say(f"{stage_dir}: re-scored: threshold {thr:.3f}, P-GPR val mAP@0.5 {_f(rep['map50'])}, P {_f(rep['precision'])}, "
        f"R {_f(rep['recall'])}")
    return rep


def ship_model(stage_dir: str | Path) -> Path:
    """Copy a trained stage's model and card into the package (the default of ``acgpr detect``)."""
    import shutil

    from pipelines.detector.model_file import MODELS_DIR, SHIPPED, load_detector

    stage_dir = Path(stage_dir)
    load_detector(stage_dir / "model.npz")  # refuse to ship anything else
    MODELS_DIR.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(stage_dir / "model.npz", MODELS_DIR / SHIPPED)
    shutil.copyfile(stage_dir / "model_card.md", MODELS_DIR / "MODEL_CARD.md")
    return MODELS_DIR / SHIPPED


def _pgpr_digest(root: Path) -> str:
    """sha256 over P-GPR's train and val file names and sizes (cheap; a changed file changes it)."""
    import hashlib

    h = hashlib.sha256()
    for split in ("train", "val"):
        for sub in ("images", "labels"):
            folder = root / split / sub
            for p in sorted(folder.iterdir()) if folder.is_dir() else []:
                h.update(f"{split}/{sub}/{p.name}:{p.stat().st_size}\n".encode())
    return h.hexdigest()
