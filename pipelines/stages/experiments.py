"""The evaluate stage's experiments on held-out sites: the controlled-factor sweeps (Figs. 7
and 8), the convergence runs' curves (Fig. 10, Table IV), and the real P-GPR B-scans.

Side effects (generating datasets, loading policies) live here; the figures and the report
only read the dicts these functions return.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from pipelines.config import PipelineConfig
from pipelines.readers.pgpr import default_pgpr_root

from pipelines.evaluate.convergence import moving_average, steps_to_convergence
from pipelines.evaluate.sweeps import sweep_points
from pipelines.stages.agent_trainings import HEADLINE_EPSILON, training_jobs
from pipelines.stages.scheduler import Scheduler, Task, run_tasks
from pipelines.stages.sweep_datasets import point_dir

__all__ = ["evaluate_sweeps", "convergence_curves", "run_pgpr",
           "default_pgpr_root", "pgpr_root"]

SWEEP_METHODS = ("dqn", "raster", "random", "heuristic")


def _evaluate_points(cfg: PipelineConfig, run_dir: str, indices: list[int]) -> list[dict]:
    """Evaluate the sweep methods on the points ``indices`` (runs in a worker process)."""
    import warnings

    import torch

    from pipelines.agents.evaluate import evaluate_policy
    from pipelines.generate.dataset import Dataset
    from pipelines.stages.upstream import method_policy
    from pipelines.agents.run_config import survey_config
    from pipelines.stages.upstream import load_perception
    from pipelines.survey import SurveyEnv, make_sites

    torch.set_num_threads(1)
    run_dir_p = Path(run_dir)
    e = cfg.evaluate
    points = sweep_points(e)
    perception = load_perception(run_dir_p, calibrated=cfg.survey.calibrated_perception)
    scfg = survey_config(cfg)
    out = []
    for i in indices:
        p = points[i]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sites = make_sites(Dataset(point_dir(run_dir_p, p)), "test", e.sweep_sites, scfg.area, seed=e.seed + 31 * i,
                               central=scfg.central, require_apex=False)
        env = SurveyEnv(sites=sites, config=scfg, perception=perception)
        visible = sum(any(s.in_window) for s in sites)
        methods = {}
        for key in e.sweep_methods:
            pol = method_policy(key, cfg, run_dir_p, env, cfg.survey.reward, HEADLINE_EPSILON)
            res = evaluate_policy(env, pol, e.sweep_episodes, seed=cfg.agent.eval_seed + 1_000 * (i + 1), name=key)
            methods[key] = {"summary": res["summary"], "seconds": res["seconds"]}
        out.append({"index": i, "factor": p.factor, "value": p.value, "medium": p.medium, "name": p.name,
                    "sites": len(sites), "sites_with_visible_apex": visible, "methods": methods})
    return out


def evaluate_sweeps(cfg: PipelineConfig, run_dir: str | Path, workers: int | None = None,
                    log: Callable[[str], None] | None = None, scheduler: Scheduler | None = None) -> list[dict]:
    """Every method of ``evaluate.sweep_methods`` on every sweep point's test sites; one dict
    per point with each method's summary (success rate w / (w + l), material accuracy, mean
    steps, ...). Sites whose pipe leaves no hyperbola inside the time window are kept: they
    are the hard end of the sweep and count as losses."""
    for m in cfg.evaluate.sweep_methods:
        if m not in SWEEP_METHODS:
            from pipelines.config import ConfigError

            raise ConfigError(f"evaluate.sweep_methods: unknown method '{m}' (known: {', '.join(SWEEP_METHODS)})")
    say = log or (lambda msg: None)
    n_points = len(sweep_points(cfg.evaluate))
    n = max(1, min(int(workers if workers is not None else cfg.evaluate.workers), n_points))
    t0 = time.perf_counter()
    groups = [list(range(k, n_points, n)) for k in range(n)]
    tasks = [Task(f"sweep-eval:{k}", _evaluate_points, (cfg, str(run_dir), g)) for k, g in enumerate(groups)]
    rows = [r for part in run_tasks(tasks, n, scheduler) for r in part]
    rows.sort(key=lambda r: r["index"])
    say(f"sweeps evaluated: {n_points} points x {len(cfg.evaluate.sweep_methods)} methods x "
        f"{cfg.evaluate.sweep_episodes} episodes in {time.perf_counter() - t0:.1f} s")
    return rows


def _read_episodes(path: Path) -> tuple[np.ndarray, np.ndarray]:
    steps, returns = [], []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                s, r = int(float(row["step"])), float(row["return"])
            except (KeyError, TypeError, ValueError):
                continue
            if math.isfinite(r):
                steps.append(s)
                returns.append(r)
    return np.asarray(steps, dtype=np.int64), np.asarray(returns, dtype=np.float64)


def convergence_curves(cfg: PipelineConfig, run_dir: str | Path) -> list[dict]:
    """For every convergence run (:mod:`.training`): its curve (env steps at episode ends,
    episode returns, their moving average) and its steps to convergence (module
    :mod:`.convergence`)."""
    from pipelines.artefacts import ArtefactError

    e = cfg.evaluate
    out = []
    for job in training_jobs(cfg, include_sb3=False):
        if job.group != "convergence":
            continue
        path = Path(run_dir) / job.stage_dir / "episodes.csv"
        if not path.exists():
            raise ArtefactError(f"{path}: missing; run `acgpr train-agent` for the convergence runs "
                                f"(or `acgpr run`)")
        steps, returns = _read_episodes(path)
        ma = moving_average(returns, e.convergence_window)
        conv = steps_to_convergence(steps, returns, e.convergence_window, e.convergence_tolerance)
        out.append({"policy": job.policy, "reward": job.reward, "epsilon": job.epsilon,
                    "panel": "qlearning" if job.policy == "qlearning" else job.epsilon,
                    "episodes": int(returns.size), "steps": steps.tolist(), "returns": returns.tolist(),
                    "moving_average": ma.tolist(), "steps_to_convergence": conv,
                    "final_moving_average": float(ma[-1]) if ma.size else None,
                    "budget_steps": e.convergence_steps})
    return out


def pgpr_root(cfg: PipelineConfig) -> Path:
    """The P-GPR directory this config evaluates on (module doc of :func:`default_pgpr_root`)."""
    return Path(cfg.evaluate.pgpr_root) if cfg.evaluate.pgpr_root else default_pgpr_root()


def run_pgpr(cfg: PipelineConfig, run_dir: str | Path, figures_dir: Path,
             log: Callable[[str], None] | None = None) -> dict:
    """The simulation-trained detector and classifier on the real P-GPR B-scans, per split;
    ``{"available": False, "reason": ...}`` when the dataset is not there."""
    from pipelines.stages.train_classifier import load_classifier
    from pipelines.evaluate.pgpr_entropy import evaluate_pgpr, plot_pgpr_examples
    from pipelines.stages.build_roi import load_roi_detector

    root = pgpr_root(cfg)
    if not root.is_dir():
        return {"available": False, "root": str(root), "reason": f"no P-GPR dataset at {root}"}
    det, a, b = load_roi_detector(run_dir)
    model, meta = load_classifier(run_dir)
    out: dict[str, Any] = {"available": True, "root": str(root), "splits": {}}
    limit = cfg.evaluate.pgpr_images or None
    for split in cfg.evaluate.pgpr_splits:
        t0 = time.perf_counter()
        try:
            res = evaluate_pgpr(root, det, model, meta, split=split, a=a, b=b, limit=limit)
        except (FileNotFoundError, ValueError) as exc:
            out["splits"][split] = {"error": str(exc)}
            continue
        fig = figures_dir / f"pgpr_{split}_examples.png"
        plot_pgpr_examples(res, fig, n=4)
        d, c = res["detection"], res["classification"]
        out["splits"][split] = {
            "n_images": res["n_images"], "n_labels": res["n_labels"],
            "hit_rate_centre": d["hit_rate_centre"], "hit_rate_iou": d["hit_rate_iou"],
            "chance_hit_rate_centre": d["chance"].get("hit_rate_centre", {}),
            "precision_centre": d["precision_centre"],
            "pipe_vs_steel_accuracy": c["accuracy"], "majority_baseline": c["majority_baseline"],
            "balanced_accuracy": c["balanced_accuracy"], "confusion": c["confusion"],
            "figure": fig.name, "seconds": time.perf_counter() - t0,
        }
        if log:
            log(f"P-GPR {split}: {res['n_images']} images, pipe-vs-steel accuracy {c['accuracy']:.1%}")
    out["learned"] = learned_detector_pgpr(root, cfg.evaluate.pgpr_splits, log, limit)
    return out


def learned_detector_pgpr(root: Path, splits, log: Callable[[str], None] | None = None,
                          limit: int | None = None) -> dict:
    """The package's shipped learned detector (pipelines.detector; fine-tuned on P-GPR train,
    chosen on val) on each split (its first ``limit`` images, None = all), with P-GPR's
    metrics; ``{"available": False}`` without it."""
    from pipelines.artefacts import ArtefactError
    from pipelines.detector.infer import detect_image
    from pipelines.detector.metrics import detection_report
    from pipelines.detector.model_file import load_detector
    from pipelines.vocabulary import DETECTOR_CLASSES
    from pipelines.detector.pgpr import load_split

    try:
        model = load_detector()
    except ArtefactError as exc:
        return {"available": False, "reason": str(exc)}
    out: dict[str, Any] = {"available": True, "model": str(model.path), "score_threshold": model.score_threshold,
                           "trained_on": model.meta.get("training", {}), "splits": {}}
    for split in splits:
        try:
            images = load_split(root, split)[:limit]
        except ArtefactError as exc:
            out["splits"][split] = {"error": str(exc)}
            continue
        t0 = time.perf_counter()
        preds = []
        for im in images:
            d = detect_image(model, im.image, 0.01)
            preds.append((d.boxes, d.classes, d.scores))
        rep = detection_report(preds, [(im.boxes, im.classes) for im in images], DETECTOR_CLASSES, model.score_threshold)
        rep["seconds"] = round(time.perf_counter() - t0, 2)
        rep["note"] = {"train": "the split it was fine-tuned on", "val": "the split its checkpoint and threshold were "
                       "chosen on"}.get(split, "held out")
        out["splits"][split] = rep
        if log:
            log(f"P-GPR {split}, learned detector: mAP@0.5 {rep['map50']:.3f}")
    return out
