"""The ``build-roi`` stage: calibrate the RoI detector on the training split, score it on the
test split, draw the paper's Fig. 5 (docs/design.md section 2 and 5).

``run_build_roi(cfg, run_dir)`` reads the dataset ``run_dir/scenes`` and writes ``run_dir/roi/``:

- ``roi.json``: the calibrated detector (every :class:`RoiDetectorConfig` field, preprocessing
  included), the reward weights a and b, the grid-search table and the reward fit
  (:mod:`pipelines.roi.calibrate` says how they are chosen), and the dataset it came from;
- ``metrics.json``: hit rate (apex inside the box), IoU with the truth box, "no RoI" rate
  and mean reward r_i on the **test** split (the val split when the dataset has no test
  split, and it says so), overall and per medium, material, frequency, medium x material,
  surface and fill; the uncalibrated default detector on the same B-scans for comparison;
- ``fig5_examples.png``: Fig. 5 of the paper for a few test B-scans (one per medium): the
  preprocessed B-scan with the detected and the truth box, E(tau) and E(w) with their two
  Otsu thresholds and the low-entropy run;
- ``hit_rate_by_medium_material.png``: hit rate and mean IoU per medium x material;
- ``manifest.json``: config, the sha256 of the dataset's manifest (the input), outputs,
  versions, timings, counts. A current manifest makes the stage a no-op (``force`` redoes it).

Scoring: IoU and hits are computed on the B-scans whose apex lies in the time window
(``truth.in_window``): the others hold no hyperbola; they are counted apart
(``out_of_window``: how often the detector rightly returns no RoI, and its mean reward).

Downstream stages load the detector with :func:`load_roi_detector`.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import numpy as np

from pipelines.layout import METRICS, ROI_BARS_PNG, ROI_DIR, ROI_FIG5, ROI_JSON
from pipelines.artefacts import (ArtefactError, read_stage_manifest, save_json, save_png, sha256_of, stage_is_current,
                         write_stage_manifest)
from pipelines.config import ConfigError, PipelineConfig, config_dict
from pipelines.generate.dataset import MANIFEST as DATASET_MANIFEST
from pipelines.generate.dataset import SCENES_DIR, Dataset, with_dataset_config
from pipelines.roi.calibrate import (Calibration, CalibrationSample, calibrate, detector_config_from_dict, detector_config_to_dict,
                        select_samples, truth_box)
from pipelines.roi.detector import RoiDetectorConfig, RoiResult, detect_roi, roi_reward
from pipelines.roi.metrics import apex_hit, box_iou, centred_box, mean_box_size, whole_image_box

__all__ = ["run_build_roi", "load_roi_detector", "format_summary", "BuildRoiSummary", "score_groups",
           "ROI_DIR", "ROI_JSON"]

OUTPUTS = (ROI_JSON, METRICS, ROI_FIG5, ROI_BARS_PNG)
FORMAT = "acgpr-roi"
FORMAT_VERSION = 1
INPUT_KEY = f"{SCENES_DIR}/{DATASET_MANIFEST}"
N_EXAMPLES = 4
GROUPS = (("per_medium", ("medium",)), ("per_material", ("material",)), ("per_frequency", ("frequency",)),
          ("per_medium_material", ("medium", "material")), ("per_surface", ("surface",)), ("per_fill", ("fill",)))


@dataclass
class BuildRoiSummary:
    """What a ``run_build_roi`` call did (``skipped``: the artefacts were current)."""

    roi_dir: Path
    skipped: bool = False
    eval_split: str = "test"
    n_train_eligible: int = 0
    n_train_used: int = 0
    n_eval: int = 0
    point: dict = field(default_factory=dict)
    a: float = 1.0
    b: float = 1.0
    overall: dict = field(default_factory=dict)
    default_overall: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)


def stage_config(cfg: PipelineConfig) -> dict:
    """The part of the config the stage's artefacts depend on."""
    return {"roi": config_dict(cfg.roi)}


def refine_search(rcfg) -> dict:
    """:func:`~pipelines.roi.calibrate.refine_grid` keyword arguments of a RoiConfig."""
    return {"kinds": tuple(rcfg.refine), "mute": tuple(rcfg.refine_mute), "onset": tuple(rcfg.refine_onset),
            "before": tuple(rcfg.refine_before), "after": tuple(rcfg.refine_after),
            "lateral": tuple(rcfg.refine_lateral)}


def _freq_label(f: float) -> str:
    return f"{f / 1e6:g} MHz"


def _sample(rec) -> CalibrationSample:
    t = rec.truth
    return CalibrationSample(rec.bscan, rec.dt, truth_box(t["box_index"]), float(t["apex_trace"]),
                             float(t["apex_sample"]),
                             {"medium": rec.scene["medium"], "material": rec.scene["material"],
                              "frequency": _freq_label(rec.frequency), "surface": rec.scene["surface"],
                              "fill": rec.scene["fill"], "scene_id": int(rec.scene["scene_id"])})


# --- scoring --------------------------------------------------------------------------------------

def _group_stats(rows: list[dict]) -> dict:
    n = len(rows)
    if n == 0:
        return {"n": 0, "hit_rate": None, "mean_iou": None, "median_iou": None, "no_roi_rate": None,
                "mean_reward": None}
    iou = np.array([r["iou"] for r in rows])
    return {"n": n, "hit_rate": float(np.mean([r["hit"] for r in rows])), "mean_iou": float(iou.mean()),
            "median_iou": float(np.median(iou)), "no_roi_rate": float(np.mean([not r["detected"] for r in rows])),
            "mean_reward": float(np.mean([r["reward"] for r in rows]))}


def score_groups(rows: list[dict]) -> dict:
    """Overall and per-group statistics of per-B-scan rows (keys iou, hit, detected, reward
    and the labels medium, material, frequency, surface, fill). Pure."""
    out = {"overall": _group_stats(rows)}
    for name, keys in GROUPS:
        groups: dict[str, list[dict]] = {}
        for r in rows:
            groups.setdefault("/".join(str(r[k]) for k in keys), []).append(r)
        out[name] = {k: _group_stats(v) for k, v in sorted(groups.items())}
    return out


def _score(sample: CalibrationSample, result: RoiResult, a: float, b: float) -> dict:
    return {**sample.labels, "iou": box_iou(result.box, sample.box),
            "hit": apex_hit(result.box, sample.apex_trace, sample.apex_sample), "detected": result.detected,
            "reward": roi_reward(result, a=a, b=b)}


# --- figures --------------------------------------------------------------------------------------

def _save_figure(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    try:
        save_png(fig, path, dpi=110)
    finally:
        plt.close(fig)


def _plot_fig5(examples: list[tuple[CalibrationSample, np.ndarray, RoiResult, dict]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    n = max(1, len(examples))
    fig, axes = plt.subplots(n, 3, figsize=(13, 3.2 * n), squeeze=False,
                             gridspec_kw={"width_ratios": [1.1, 1.4, 1.0]})
    if not examples:
        for ax in axes[0]:
            ax.axis("off")
        axes[0, 1].text(0.5, 0.5, "no B-scan with its apex in the window", ha="center", va="center")
    for row, (s, img, res, score) in zip(axes, examples):
        ax, at, aw = row
        n_tr, n_s = img.shape
        vmax = float(np.max(np.abs(img))) or 1.0
        ax.imshow(img.T, aspect="auto", cmap="gray", vmin=-vmax, vmax=vmax, interpolation="nearest",
                  extent=(-0.5, n_tr - 0.5, n_s - 0.5, -0.5))
        tb = s.box
        ax.add_patch(Rectangle((tb[0] - 0.5, tb[1] - 0.5), tb[2] - tb[0], tb[3] - tb[1], fill=False, ec="lime",
                               ls="--", lw=1.5, label="truth"))
        if res.box is not None:
            db = res.box
            ax.add_patch(Rectangle((db[0] - 0.5, db[1] - 0.5), db[2] - db[0], db[3] - db[1], fill=False, ec="red",
                                   lw=1.5, label="detected"))
        ax.plot([s.apex_trace], [s.apex_sample], "x", color="yellow", ms=7, label="apex")
        ax.set_xlim(-0.5, n_tr - 0.5)
        ax.set_ylim(n_s - 0.5, -0.5)
        lab = s.labels
        ax.set_title(f"{lab['medium']} / {lab['material']} / {lab['frequency']}\n"
                     f"IoU {score['iou']:.2f}, {'hit' if score['hit'] else 'miss'}, r_i {score['reward']:.2f}",
                     fontsize=9)
        ax.set_xlabel("trace")
        ax.set_ylabel("time sample")
        ax.legend(loc="lower right", fontsize=7)
        for axc, raw, curve, thr, run, xlabel in (
                (at, res.entropy_time_raw, res.entropy_time, res.thresholds_time, res.run_time, "time sample tau"),
                (aw, res.entropy_trace_raw, res.entropy_trace, res.thresholds_trace, res.run_trace, "trace w")):
            x = np.arange(curve.size)
            axc.plot(x, raw, color="0.7", lw=0.8, label="raw")
            axc.plot(x, curve, color="k", lw=1.3, label="smoothed")
            axc.axhline(thr[0], color="tab:blue", ls="--", lw=1, label=f"Otsu t1 {thr[0]:.2f}")
            axc.axhline(thr[1], color="tab:red", ls="--", lw=1, label=f"Otsu t2 {thr[1]:.2f}")
            if run[1] > run[0]:
                axc.axvspan(run[0] - 0.5, run[1] - 0.5, color="tab:red", alpha=0.12, label="RoI run")
            axc.set_xlabel(xlabel)
            axc.set_ylabel("Renyi entropy (nats)")
            axc.legend(fontsize=7, loc="lower right")
        at.set_title("E(tau): entropy of each time row across traces", fontsize=9)
        aw.set_title("E(w): entropy of each trace across time", fontsize=9)
    fig.suptitle("RoI detection (paper Fig. 5): preprocessed B-scan, row and trace entropies, Otsu thresholds",
                 fontsize=10)
    fig.tight_layout()
    _save_figure(fig, path)


def _plot_bars(metrics: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mm = metrics["per_medium_material"]
    media = sorted({k.split("/")[0] for k in mm})
    materials = sorted({k.split("/")[1] for k in mm})
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), squeeze=False)
    width = 0.8 / max(1, len(materials))
    x = np.arange(len(media))
    for ax, key, title in ((axes[0, 0], "hit_rate", "hit rate (apex inside the box)"),
                           (axes[0, 1], "mean_iou", "mean IoU with the truth box")):
        for j, mat in enumerate(materials):
            vals = [mm.get(f"{m}/{mat}", {}).get(key) for m in media]
            ns = [mm.get(f"{m}/{mat}", {}).get("n", 0) for m in media]
            heights = [v if v is not None else 0.0 for v in vals]
            bars = ax.bar(x + (j - (len(materials) - 1) / 2) * width, heights, width, label=mat)
            for bar, n in zip(bars, ns):
                ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 0.01, f"{n}", ha="center",
                        va="bottom", fontsize=6)
        ax.set_xticks(x, media, fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle(f"RoI detector on the {metrics['split']} split ({metrics['overall']['n']} B-scans with the apex "
                 f"in the window; numbers: B-scans per bar)", fontsize=10)
    fig.tight_layout()
    _save_figure(fig, path)


# --- the stage ----------------------------------------------------------------------------------

def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="B-scan", disable=not enabled, file=sys.stderr, dynamic_ncols=True)


def _offer_example(examples: dict, s: CalibrationSample, res: RoiResult, score: dict, materials, frequencies) -> None:
    """Keep one Fig. 5 example per medium (at most N_EXAMPLES media): the j-th medium seen
    prefers material j and frequency j (cyclically), so the figure shows a variety; the first
    record with the best match wins."""
    medium = s.labels["medium"]
    if medium not in examples and len(examples) >= N_EXAMPLES:
        return
    j = list(examples).index(medium) if medium in examples else len(examples)
    want_mat = list(materials)[j % len(materials)] if materials else None
    want_f = _freq_label(list(frequencies)[j % len(frequencies)]) if frequencies else None
    match = (s.labels["material"] == want_mat) + (s.labels["frequency"] == want_f)
    if medium not in examples or match > examples[medium][0]:
        examples[medium] = (match, s, res, score)


def _eval_split(ds: Dataset) -> tuple[str, str | None]:
    if ds.count("test") > 0:
        return "test", None
    if ds.count("val") > 0:
        return "val", "the dataset has no test split: scored on the val split"
    raise ArtefactError(f"{ds.scenes_dir}: the dataset's test and val splits are empty; nothing to score the "
                        "detector on (give generate.split a test fraction)")


def _summary_from_metrics(roi_dir: Path, metrics: dict, roi: dict) -> BuildRoiSummary:
    cal = roi.get("calibration", {})
    return BuildRoiSummary(roi_dir, skipped=True, eval_split=metrics.get("split", "?"),
                           n_train_eligible=cal.get("n_train_eligible", 0), n_train_used=cal.get("n_bscans", 0),
                           n_eval=metrics.get("n_bscans", 0), point=cal.get("point", {}), a=roi.get("a", 1.0),
                           b=roi.get("b", 1.0), overall=metrics.get("overall", {}),
                           default_overall=metrics.get("default_detector", {}).get("overall", {}))


def run_build_roi(cfg: PipelineConfig, run_dir: str | Path, force: bool = False, workers: int = 1,
                  progress: bool = False, log: Callable[[str], None] | None = None) -> BuildRoiSummary:
    """Calibrate, score and draw the RoI detector of the dataset in ``run_dir`` (module doc).

    workers: processes for the calibration grid (the result does not depend on it).
    Raises ArtefactError when the dataset is missing or has nothing to score on, ConfigError
    only for impossible settings; the dataset's own generate config comes from its manifest.
    """
    t0 = time.perf_counter()
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    run_dir = Path(run_dir)
    roi_dir = run_dir / ROI_DIR
    messages: list[str] = []
    say = _collecting_log(messages, log)
    ds = Dataset(run_dir)  # ArtefactError naming `acgpr generate --run X` when missing
    cfg = with_dataset_config(cfg, run_dir)
    inputs = {INPUT_KEY: ds.manifest_sha256}
    scfg = stage_config(cfg)
    if not force and stage_is_current(roi_dir, scfg, inputs):
        return _cached_summary(roi_dir, messages, say)
    split, split_note = _eval_split(ds)
    rcfg = cfg.roi
    if workers < 1:
        raise ConfigError(f"--workers must be at least 1 (got {workers})")

    # 1. calibration on the training split
    clock = {"start": t0, "load": time.perf_counter()}
    train, n_eligible = _training_samples(ds, rcfg)
    say(_calibration_plan(len(train), n_eligible, rcfg, workers))
    clock["calibrate"] = time.perf_counter()
    cal = _calibrate(train, rcfg, workers, progress)
    det = cal.detector
    if cal.reward_fit["fallback"]:
        say("reward fit: neither term of r_i predicts the IoU on the training split; keeping a = b = 1")

    # 2. scoring on the test (or val) split, beside two trivial boxes sized on the training split
    clock["score"] = time.perf_counter()
    scores = _score_split(ds, split, det, _trivial_boxes(train), progress)
    examples = _fig5_examples(scores.examples, det)
    metrics = _metrics(split, split_note, scores, det)

    # 3. artefacts
    clock["write"] = time.perf_counter()
    _clear_manifest(roi_dir)
    save_json(roi_dir / ROI_JSON, _roi_record(ds, cal, train, n_eligible, rcfg.seed))
    save_json(roi_dir / METRICS, metrics)
    _plot_fig5(examples, roi_dir / ROI_FIG5)
    _plot_bars(metrics, roi_dir / ROI_BARS_PNG)
    clock["end"] = time.perf_counter()
    timings = _timings(started, clock, workers)
    n_scored, n_outside = len(scores.rows), len(scores.outside)
    write_stage_manifest(roi_dir, "build-roi", scfg, inputs, list(OUTPUTS), timings=timings,
                         counts={"train_eligible": n_eligible, "train_used": len(train),
                                 "eval_split": split, "eval_scored": n_scored, "eval_out_of_window": n_outside},
                         dataset_config_hash=ds.config_hash, overall=metrics["overall"])
    return BuildRoiSummary(roi_dir, False, split, n_eligible, len(train), n_scored + n_outside,
                           cal.point, det.a, det.b, metrics["overall"], metrics["default_detector"]["overall"],
                           timings, messages)


def _collecting_log(messages: list[str], log: Callable[[str], None] | None) -> Callable[[str], None]:
    """A ``say(msg)`` that appends ``msg`` to ``messages`` and passes it to ``log`` (if any)."""
    def say(msg: str) -> None:
        messages.append(msg)
        if log is not None:
            log(msg)

    return say


def _cached_summary(roi_dir: Path, messages: list[str], say: Callable[[str], None]) -> BuildRoiSummary:
    """The summary of a current ``roi_dir`` (read from its roi.json and metrics.json), saying so."""
    metrics = json.loads((roi_dir / METRICS).read_text())
    roi = json.loads((roi_dir / ROI_JSON).read_text())
    summary = _summary_from_metrics(roi_dir, metrics, roi)
    summary.messages = messages
    say(f"{roi_dir}: calibrated detector current for this dataset and config; nothing to do "
        "(--force redoes it)")
    return summary


def _training_samples(ds: Dataset, rcfg) -> tuple[list[CalibrationSample], int]:
    """The calibration samples (at most ``rcfg.max_train_bscans``, drawn with ``rcfg.seed``) of the
    training B-scans whose apex lies in the time window, and how many such B-scans there are.
    ArtefactError when there is none."""
    n_train = {"eligible": 0}

    def eligible():
        for rec in ds.records(split="train"):
            if bool(rec.truth["in_window"]):
                n_train["eligible"] += 1
                yield _sample(rec)

    train = select_samples(eligible(), rcfg.max_train_bscans, rcfg.seed)
    if not train:
        raise ArtefactError(f"{ds.scenes_dir}: the training split has no B-scan with the pipe's apex inside the "
                            "time window; nothing to calibrate the detector on")
    return train, n_train["eligible"]


def _calibration_plan(n_used: int, n_eligible: int, rcfg, workers: int) -> str:
    """The log line announcing the calibration: B-scans, grid size, workers."""
    n_configs = int(np.prod([len(v) for v in (rcfg.alphas, rcfg.smooth_samples, rcfg.smooth_traces, rcfg.gains,
                                              rcfg.thresholds)]))
    return (f"calibrating on {n_used} of {n_eligible} training B-scans (apex in the window), "
            f"{n_configs} detector configurations, {workers} worker(s)")


def _calibrate(train: list[CalibrationSample], rcfg, workers: int, progress: bool) -> Calibration:
    """The grid search and reward fit of :func:`~pipelines.roi.calibrate.calibrate` on ``train``;
    its ValueError (an impossible setting) becomes a ConfigError."""
    with _progress(len(train), "build-roi calibrate", progress) as bar:
        try:
            return calibrate(train, rcfg.alphas, rcfg.smooth_samples, rcfg.smooth_traces, rcfg.gains,
                             workers=workers, on_done=bar.update, thresholds=rcfg.thresholds,
                             refine=refine_search(rcfg))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


def _trivial_boxes(train: list[CalibrationSample]) -> dict[str, tuple]:
    """The two detection-free baseline boxes (trace0, sample0, trace1, sample1): the whole
    B-scan, and the training split's mean truth-box size at the centre."""
    mean_w, mean_h = mean_box_size(s.box for s in train)
    shape = train[0].bscan.shape
    return {"whole_image": whole_image_box(shape), "centred_mean_box": centred_box(shape, mean_w, mean_h)}


@dataclass
class _SplitScores:
    """The per-B-scan rows (:func:`_score` dicts) of the evaluation split."""

    trivial: dict[str, tuple]  # baseline name -> box, :func:`_trivial_boxes`
    rows: list[dict] = field(default_factory=list)  # apex in the window, calibrated detector
    default_rows: list[dict] = field(default_factory=list)  # the same B-scans, RoiDetectorConfig() defaults
    trivial_rows: dict[str, list[dict]] = field(init=False)  # the same B-scans, each baseline box
    outside: list[dict] = field(default_factory=list)  # apex outside the window, calibrated detector
    examples: dict = field(default_factory=dict)  # medium -> Fig. 5 candidate, :func:`_offer_example`

    def __post_init__(self) -> None:
        self.trivial_rows = {k: [] for k in self.trivial}


def _score_split(ds: Dataset, split: str, det: RoiDetectorConfig, trivial: dict[str, tuple],
                 progress: bool) -> _SplitScores:
    """Every B-scan of ``split`` scored with the calibrated detector ``det``; those with the
    apex in the window also with the default detector and the ``trivial`` boxes."""
    scores = _SplitScores(trivial)
    n_eval = ds.count(split) * len(ds.frequencies)
    with _progress(n_eval, f"build-roi score {split}", progress) as bar:
        for rec in ds.records(split=split):
            s = _sample(rec)
            res = detect_roi(s.bscan, s.dt, det)
            score = _score(s, res, det.a, det.b)
            if bool(rec.truth["in_window"]):
                scores.rows.append(score)
                scores.default_rows.append(_score(s, detect_roi(s.bscan, s.dt, RoiDetectorConfig()), det.a, det.b))
                for name, box in trivial.items():
                    scores.trivial_rows[name].append({"iou": box_iou(box, s.box), "hit": apex_hit(box, s.apex_trace,
                                                      s.apex_sample), "detected": True, "reward": 0.0})
                _offer_example(scores.examples, s, res, score, ds.config["generate"]["materials"], ds.frequencies)
            else:
                scores.outside.append(score)
            bar.update(1)
    return scores


def _fig5_examples(examples: dict,
                   det: RoiDetectorConfig) -> list[tuple[CalibrationSample, np.ndarray, RoiResult, dict]]:
    """(sample, preprocessed B-scan (traces, samples), result, score) of each kept Fig. 5 example
    (``examples``: :attr:`_SplitScores.examples`)."""
    from pipelines.roi.detector import _prepare

    return [(s, _prepare(s.bscan, s.dt, det)[0], res, score) for _, s, res, score in examples.values()]


def _metrics(split: str, split_note: str | None, scores: _SplitScores, det: RoiDetectorConfig) -> dict:
    """metrics.json: the scores of the calibrated detector, the default detector and the
    baselines on ``split``, the reward weights, and what each number means."""
    rows, outside = scores.rows, scores.outside
    return {"split": split, "split_note": split_note, "n_bscans": len(rows) + len(outside),
            **score_groups(rows),
            "out_of_window": _out_of_window_stats(outside),
            "default_detector": {"config": "RoiDetectorConfig() defaults, reward with the calibrated a, b",
                                 "overall": _group_stats(scores.default_rows)},
            "baselines": {name: {"box": list(box), "overall": _group_stats(scores.trivial_rows[name])}
                          for name, box in scores.trivial.items()},
            "reward": {"a": det.a, "b": det.b, "pearson_reward_iou": _pearson_reward_iou(rows)},
            "definitions": {
                "scored": "B-scans whose apex lies inside the time window (truth.in_window); the others are "
                          "counted under out_of_window",
                "hit": "the truth apex (fractional trace, sample) lies inside the detected box",
                "baselines": "whole_image: one box over the whole B-scan; centred_mean_box: a box of the "
                             "training split's mean truth-box size at the image centre (no detection at all)",
                "iou": "intersection over union of the detected box and the truth box (no RoI = 0)",
                "no_roi_rate": "fraction of B-scans for which the detector returns no box",
                "reward": "r_i = a dE_tau dE_w + b (dtau / n_samples)(dw / n_traces), 0 for no RoI"}}


def _out_of_window_stats(outside: list[dict]) -> dict:
    """Count, "no RoI" rate and mean reward of the B-scans without the apex in the window (None when none)."""
    return {"n": len(outside),
            "no_roi_rate": float(np.mean([not r["detected"] for r in outside])) if outside else None,
            "mean_reward": float(np.mean([r["reward"] for r in outside])) if outside else None}


def _pearson_reward_iou(rows: list[dict]) -> float | None:
    """Pearson correlation of r_i and IoU over ``rows`` (None for fewer than 2 rows or a constant one)."""
    rewards, ious = [r["reward"] for r in rows], [r["iou"] for r in rows]
    if len(rows) > 1 and np.std(rewards) > 0 and np.std(ious) > 0:
        return float(np.corrcoef(rewards, ious)[0, 1])
    return None


def _clear_manifest(roi_dir: Path) -> None:
    """Make ``roi_dir`` and remove its manifest: a half-redone stage must not look current."""
    roi_dir.mkdir(parents=True, exist_ok=True)
    (roi_dir / "manifest.json").unlink(missing_ok=True)


def _roi_record(ds: Dataset, cal: Calibration, train: list[CalibrationSample], n_eligible: int, seed: int) -> dict:
    """roi.json: the calibrated detector, its reward weights, the dataset and the calibration."""
    det = cal.detector
    return {"format": FORMAT, "format_version": FORMAT_VERSION,
            "detector": detector_config_to_dict(det), "a": det.a, "b": det.b,
            "reward_definition": "r_i = a * dE_tau * dE_w + b * (dtau / n_samples) * (dw / n_traces); a, b >= 0 "
                                 "fitted by least squares so that r_i predicts the box's IoU with the truth "
                                 "on the training split",
            "dataset": {"manifest_sha256": ds.manifest_sha256, "config_hash": ds.config_hash,
                        "n_traces": int(train[0].bscan.shape[0]), "n_samples": int(train[0].bscan.shape[1]),
                        "dt": float(train[0].dt)},
            "calibration": {**cal.as_dict(), "point": cal.point, "n_train_eligible": n_eligible,
                            "split": "train", "seed": seed}}


def _timings(started: str, clock: dict[str, float], workers: int) -> dict:
    """The manifest's timings (seconds) from the ``time.perf_counter`` readings in ``clock`` at
    the start and at the start of each phase (load, calibrate, score, write) and the end."""
    return {"started": started, "load_seconds": round(clock["calibrate"] - clock["load"], 3),
            "calibrate_seconds": round(clock["score"] - clock["calibrate"], 3),
            "score_seconds": round(clock["write"] - clock["score"], 3),
            "write_seconds": round(clock["end"] - clock["write"], 3),
            "wall_seconds": round(clock["end"] - clock["start"], 3), "workers": workers}


def format_summary(s: BuildRoiSummary) -> str:
    """A few lines for the terminal."""
    def pct(v):
        return "n/a" if v is None else f"{100 * v:.1f} %"

    def num(v):
        return "n/a" if v is None else f"{v:.3f}"

    o, d = s.overall, s.default_overall
    lines = [f"build-roi: {s.roi_dir}{' (cached)' if s.skipped else ''}",
             f"  calibrated on {s.n_train_used} of {s.n_train_eligible} training B-scans: "
             + ", ".join(f"{k} {v}" for k, v in s.point.items()) + f"; a = {s.a:.4g}, b = {s.b:.4g}",
             f"  {s.eval_split} split, {o.get('n', 0)} B-scans scored: hit rate {pct(o.get('hit_rate'))}, "
             f"mean IoU {num(o.get('mean_iou'))}, no RoI {pct(o.get('no_roi_rate'))} "
             f"(default detector: hit rate {pct(d.get('hit_rate'))}, mean IoU {num(d.get('mean_iou'))})"]
    if s.timings.get("wall_seconds") is not None and not s.skipped:
        lines.append(f"  {s.timings['wall_seconds']:.1f} s (calibration {s.timings['calibrate_seconds']:.1f} s)")
    return "\n".join(lines)


# --- loading ------------------------------------------------------------------------------------

def load_roi_detector(run_dir: str | Path, dataset_sha256: str | None = None) -> tuple[RoiDetectorConfig, float, float]:
    """The calibrated detector of ``run_dir/roi/roi.json`` and its reward weights (a, b).

    dataset_sha256: when given, the sha256 of the dataset manifest the caller uses; a
    detector calibrated on another dataset is refused. Raises ArtefactError naming the file
    when it is missing, unreadable, of another format, ill-formed, or does not match the
    stage manifest's record of it (edited or half-written).
    """
    run_dir = Path(run_dir)
    roi_dir = run_dir / ROI_DIR
    path = roi_dir / ROI_JSON
    redo = f"run `acgpr build-roi --run {run_dir.name}`"
    if not path.exists():
        raise ArtefactError(f"{path}: no calibrated RoI detector; {redo} first")
    manifest_path = roi_dir / "manifest.json"
    if manifest_path.exists():
        m = read_stage_manifest(roi_dir, "build-roi", f"--run {run_dir.name}")
        recorded = m.get("outputs", {}).get(ROI_JSON)
        if recorded is not None and recorded != sha256_of(path):
            raise ArtefactError(f"{path}: does not match the build-roi manifest (changed after it was written); "
                                f"{redo} --force")
    cfg, a, b, data = read_roi_file(path, f"{redo} --force")
    if dataset_sha256 is not None:
        made_from = data.get("dataset", {}).get("manifest_sha256")
        if made_from != dataset_sha256:
            raise ArtefactError(f"{path}: calibrated on another dataset (manifest {str(made_from)[:12]}, this one "
                                f"{dataset_sha256[:12]}); {redo} --force")
    return cfg, a, b


def read_roi_file(path: str | Path, redo: str) -> tuple[RoiDetectorConfig, float, float, dict]:
    """(detector, a, b, the whole file's dict) of one ``roi.json`` (a run's or a site bank's
    copy); ArtefactError naming ``path`` and ending in ``redo`` (how to make it again) when it
    is unreadable, of another format or ill-formed."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ArtefactError(f"{path}: not a readable roi.json ({exc}); {redo}") from None
    fmt = data.get("format") if isinstance(data, dict) else None
    if fmt != FORMAT:
        raise ArtefactError(f"{path}: not an acgpr RoI detector file (format {fmt!r}); {redo}")
    if data.get("format_version") != FORMAT_VERSION:
        raise ArtefactError(f"{path}: format version {data.get('format_version')!r}, this acgpr reads "
                            f"{FORMAT_VERSION}; {redo}")
    try:
        cfg = detector_config_from_dict(data.get("detector"))
        a, b = data["a"], data["b"]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0
                   for v in (a, b)):
            raise ValueError(f"reward weights a, b must be finite and >= 0 (got {a!r}, {b!r})")
        if (float(a), float(b)) != (cfg.a, cfg.b):
            raise ValueError(f"reward weights a, b = {a}, {b} differ from the detector's {cfg.a}, {cfg.b}")
    except (KeyError, ValueError, TypeError) as exc:
        raise ArtefactError(f"{path}: ill-formed RoI detector ({exc}); {redo}") from None
    return cfg, float(a), float(b), data
