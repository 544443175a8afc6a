"""The ``evaluate`` stage: every figure and table of the paper's section V from this run's
own artefacts, in one report (docs/design.md section 9).

``run_evaluate(cfg, run_dir)``:

1. checks the upstream stages (generate, build-roi, train-classifier) and that the report
   directory can be written, before any work;
2. makes sure every training run the report needs exists (:mod:`.training`; cached runs are
   skipped) and every sweep dataset (:mod:`.sweeps`, made by the generate stage, cached);
3. skips everything else when the report's manifest matches this config and these inputs;
4. otherwise runs the headline comparison on the test sites (AC-GPR DQN, SB3 DQN, Q-learning,
   random, heuristic, conventional raster), the controlled sweeps, reads the convergence
   runs, runs the detector and classifier on P-GPR, with ``evaluate.budgets`` the budgeted
   comparison (:mod:`.budget_comparison`: success against a step budget), draws the figures and writes
   ``report/index.html`` (self-contained), ``report/report.md``, ``report/figures/*.png`` and
   ``report/metrics.json`` (every number of the report).
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from pipelines.layout import CONFUSION_PNG, FIGURES_DIR, LEARNING_CURVE_PNG, METRICS, RELIABILITY_PNG, REPORT_DIR, ROI_BARS_PNG, ROI_FIG5, RunLayout
from pipelines.artefacts import (ArtefactError, config_hash, sha256_of, stage_is_current,
                                 write_stage_manifest)
from pipelines.config import PipelineConfig, config_dict
from pipelines.generate.dataset import with_dataset_config

from pipelines.evaluate import figures
from pipelines.stages.experiments import convergence_curves, evaluate_sweeps, pgpr_root, run_pgpr
from pipelines.stages.scheduler import Scheduler
from pipelines.stages.sweep_datasets import generate_sweeps, sweep_keys
from pipelines.evaluate.paper import PAPER, TABLE_IV, compare_trend
from pipelines.stages.agent_trainings import HEADLINE_EPSILON, run_training

__all__ = ["run_evaluate", "check_upstream", "REPORT_DIR", "STAGE", "FIGURES", "BUDGET_FIGURE"]

STAGE = "evaluate"
#: the figures every report has (P-GPR example figures are added when the dataset is there)
FIGURES = ("comparison.png", "fig5_roi_examples.png", "roi_hit_rate.png", "confusion.png", "learning_curve.png",
           "fig7_clay_sand.png", "fig8_diameter_depth.png", "fig9_accuracy_vs_roi.png", "fig10_convergence.png")
#: the budgeted comparison's figure (with ``evaluate.budgets``)
BUDGET_FIGURE = "budget_curves.png"

def check_upstream(run_dir: Path) -> dict[str, str]:
    """sha256 of the upstream artefacts; ArtefactError naming the first stage not run yet."""
    from pipelines.stages.train_agent import upstream_inputs

    return upstream_inputs(run_dir)


def _probe_writable(report_dir: Path) -> None:
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
        probe = report_dir / ".write-probe"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise ArtefactError(f"{report_dir}: the report directory cannot be written "
                            f"({exc.strerror or exc}); pick another with --report-dir") from None


def _summary_row(s: dict) -> dict:
    keys = ("episodes", "wins", "success_rate", "success_rate_ci95", "success_rate_metal", "success_rate_metal_ci95",
            "by_views", "material_accuracy", "material_judged",
            "declared_rate", "mean_steps", "mean_distance_m", "mean_traces", "mean_battery_used", "mean_return",
            "mean_steps_success", "truncations")
    return {k: s.get(k) for k in keys}


#: the widest 95 % interval wanted of a sweep point of Figs. 7-8: +-8 points (docs/design.md section 9)
SWEEP_TARGET_HALF_WIDTH = 0.08


def _sweep_resolution(cfg: PipelineConfig, sweep_evaluate_s: float) -> dict:
    """How finely the sweeps resolve a success rate: the widest Wilson half-width of a point at
    ``evaluate.sweep_episodes`` and the episodes per point (and the evaluation time, at this
    run's pace) that +-8 points needs."""
    from pipelines.agents.evaluate import episodes_for_half_width, widest_half_width

    n = cfg.evaluate.sweep_episodes
    need = episodes_for_half_width(SWEEP_TARGET_HALF_WIDTH)
    return {"episodes_per_point": n, "widest_half_width": widest_half_width(n) if n > 0 else None,
            "target_half_width": SWEEP_TARGET_HALF_WIDTH, "episodes_per_point_for_target": need,
            "sweep_evaluate_s": sweep_evaluate_s,
            "sweep_evaluate_s_for_target": sweep_evaluate_s * need / n if n > 0 else None}


def _headline(comparison: dict) -> dict:
    methods = []
    for m in comparison["methods"]:
        methods.append({"key": m["key"], "label": m["label"], **_summary_row(m["summary"]),
                        "training_steps": m.get("training_steps"), "training_seconds": m.get("training_seconds"),
                        **({k: m[k] for k in ("seeds", "across_seeds")} if "seeds" in m else {})})
    by = {m["key"]: m for m in methods}
    dqn = by.get("dqn")
    claims = {}
    if dqn:
        for peer in ("random", "qlearning", "sb3", "raster"):
            if peer in by:
                claims[f"dqn_success_above_{peer}"] = bool((dqn["success_rate"] or 0) > (by[peer]["success_rate"] or 0))
        if "raster" in by:
            claims["dqn_fewer_steps_than_raster"] = bool((dqn["mean_steps"] or 0) < (by["raster"]["mean_steps"] or 0))
    per_medium: dict[str, dict] = {}
    for key, rows in comparison.get("episodes", {}).items():
        for med in sorted({r["medium"] for r in rows}):
            sel = [r for r in rows if r["medium"] == med]
            wins = sum(bool(r["success"]) for r in sel)
            per_medium.setdefault(med, {})[key] = {"success_rate": wins / len(sel), "wins": wins,
                                                   "episodes": len(sel)}
    return {"test_split": comparison["test_split"], "test_sites": comparison["test_sites"],
            "eval_episodes": comparison["eval_episodes"], "methods": methods, "claims": claims,
            "per_medium": per_medium,
            "notes": comparison.get("notes", [])}


def _sweep_metrics(points: list[dict], methods: tuple[str, ...]) -> dict:
    out: dict[str, Any] = {}
    for factor in ("clay", "sand", "diameter", "depth"):
        rows = [r for r in points if r["factor"] == factor]
        media = sorted({r["medium"] for r in rows})
        per_medium = {}
        for med in media:
            sel = sorted((r for r in rows if r["medium"] == med), key=lambda r: r["value"])
            entry = {"values": [r["value"] for r in sel], "sites": [r["sites"] for r in sel],
                     "sites_with_visible_apex": [r["sites_with_visible_apex"] for r in sel]}
            for m in methods:
                entry[m] = [_summary_row(r["methods"][m]["summary"]) for r in sel]
            per_medium[med] = entry
        # the trend of AC-GPR pooled over media (mean success per value)
        values = sorted({r["value"] for r in rows})
        pooled = []
        for v in values:
            rates = [r["methods"]["dqn"]["summary"]["success_rate"] or 0.0 for r in rows if r["value"] == v
                     and "dqn" in r["methods"]]
            pooled.append(sum(rates) / len(rates) if rates else 0.0)
        cmp = compare_trend(factor, values, pooled, what="AC-GPR success rate"
                            + (" (mean over media)" if len(media) > 1 else ""))
        out[factor] = {"per_medium": per_medium, "values": values, "dqn_success_pooled": pooled, "comparison": cmp}
    return out


def _fig9_metrics(clf: dict) -> dict:
    f9 = clf.get("fig9_accuracy_vs_roi", {})
    edges = f9.get("bin_edges", [])
    pooled = {}
    for med, mats in f9.get("per_medium", {}).items():
        for mat, rows in mats.items():
            for r in rows:
                if r.get("accuracy") is None:
                    continue
                acc = pooled.setdefault(r["bin"], [0.0, 0])
                acc[0] += r["accuracy"] * r["n"]
                acc[1] += r["n"]
    bins = sorted(pooled)
    centres = [0.5 * (edges[b] + edges[b + 1]) for b in bins] if edges else bins
    acc = [pooled[b][0] / pooled[b][1] for b in bins]
    cmp = compare_trend("fig9", centres, acc, what="classification accuracy (all media and materials)")
    return {"evaluated_split": clf.get("evaluated_split"), "accuracy": clf.get("accuracy"),
            "metal_vs_nonmetal_accuracy": clf.get("metal_vs_nonmetal_accuracy"),
            "pvc_vs_concrete_accuracy": clf.get("pvc_vs_concrete_accuracy"),
            "per_medium": {k: v.get("accuracy") if isinstance(v, dict) else v
                           for k, v in clf.get("per_medium", {}).items()},
            "per_material": {k: v.get("accuracy") if isinstance(v, dict) else v
                             for k, v in clf.get("per_material", {}).items()},
            "dimension": f9.get("dimension"), "bin_centres": centres, "accuracy_by_bin": acc, "comparison": cmp,
            "n": clf.get("n"),
            "metal_vs_nonmetal_per_fill": {k: v.get("accuracy") for k, v in
                                           clf.get("metal_vs_nonmetal_per_fill", {}).items()},
            "pvc_vs_concrete_per_fill": {k: v.get("accuracy") for k, v in clf.get("pvc_vs_concrete_per_fill", {}).items()},
            "learning_curve": clf.get("learning_curve") or [], "training_scenes": clf.get("training_scenes"),
            "baselines": clf.get("baselines") or {},
            "calibration": {k: v for k, v in (clf.get("calibration") or {}).items()
                            if not k.startswith("reliability")}}


def _convergence_metrics(curves: list[dict], cfg: PipelineConfig) -> dict:
    table = {}
    for c in curves:
        table.setdefault(c["panel"], {})[c["reward"]] = {
            "ours": c["steps_to_convergence"], "paper": TABLE_IV.get((c["panel"], c["reward"])),
            "episodes": c["episodes"], "final_moving_average": c["final_moving_average"],
            "budget_steps": c["budget_steps"]}
    best_reward = {}
    for panel, rows in table.items():
        finals = {r: v["final_moving_average"] for r, v in rows.items() if v["final_moving_average"] is not None}
        if finals:
            top = max(finals.values())
            best_reward[panel] = " = ".join(r for r, v in finals.items() if v >= top - 1e-6 * max(1.0, abs(top)))
    e = cfg.evaluate
    definition = (f"converged at the first episode after which the moving average of the episode return over "
                  f"{e.convergence_window} episodes stays within {e.convergence_tolerance:g} x (max - min of the "
                  f"moving average) of its final value, with at least {e.convergence_window} episodes after it; "
                  f"each run has {e.convergence_steps} env steps; null = not converged within that budget")
    sentences = []
    combined_best = [p for p, r in best_reward.items() if r == "combined"]
    sentences.append(f"The paper's combined reward alone ends highest in {len(combined_best)} of {len(best_reward)} "
                     f"panels here (highest final return: {', '.join(f'{p}: {r}' for p, r in best_reward.items())}). "
                     "Returns of different "
                     "reward types are on different scales, so this compares levels only loosely; the paper "
                     "compares them the same way.")
    decay = [v["ours"] for v in table.get("decay", {}).values() if v["ours"] is not None]
    others = [v["ours"] for p, rows in table.items() if p != "decay" for v in rows.values() if v["ours"] is not None]
    if decay and others:
        sentences.append(f"Mean steps to convergence: epsilon decay {sum(decay) / len(decay):.0f}, the other "
                         f"rows {sum(others) / len(others):.0f} (paper: decay fastest, 1.28-1.53 x 10^3).")
    return {"table_iv": table, "definition": definition, "best_reward_per_panel": best_reward,
            "paper": PAPER["fig10"][0], "sentences": sentences,
            "curves": [{k: c[k] for k in ("policy", "reward", "epsilon", "panel", "episodes", "steps_to_convergence",
                                          "final_moving_average")} for c in curves]}


def _collect_early_sweeps(scheduler: Scheduler, cfg: PipelineConfig, say: Callable[[str], None]) -> None:
    """Wait for the sweep datasets ``acgpr run`` gave the scheduler early; a failed one is left
    to :func:`generate_sweeps` below, with a message."""
    made, errors = scheduler.collect(sweep_keys(cfg))
    new = [o for o in made.values() if not o["skipped"]]
    for o in new:
        say(f"  sweep {o['name']}: {o['scenes']} scenes in {o['seconds']:.1f} s")
    if made:
        say(f"sweep datasets made beside the earlier stages: {len(made)} ({len(new)} generated)")
    for key, err in errors.items():
        say(f"{key}: {err}; made again here")


def _copy_figure(src: Path, dst: Path) -> None:
    if src.exists():
        shutil.copyfile(src, dst)


def run_evaluate(cfg: PipelineConfig, run_dir: str | Path, report_dir: str | Path | None = None,
                 force: bool = False, workers: int | None = None,
                 log: Callable[[str], None] | None = None, scheduler: Scheduler | None = None) -> dict:
    """Run the stage (module doc); returns ``{"skipped", "report_dir", "index", "metrics",
    "timings"}``. ``scheduler``: the run's worker pool (its sweep-dataset tasks are waited for
    here; the trainings, the comparison and the sweep evaluations run on it)."""
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    cfg = with_dataset_config(cfg, run_dir)
    report_dir = Path(report_dir) if report_dir is not None else run_dir / REPORT_DIR
    say = log or (lambda msg: None)
    upstream = check_upstream(run_dir)
    _probe_writable(report_dir)
    timings: dict[str, float] = {}

    jobs, sweeps = _make_runs_and_sweeps(cfg, run_dir, workers, say, scheduler, timings)
    inputs = _report_inputs(run_dir, upstream, jobs, sweeps)
    config = _report_config(cfg, run_dir)
    if not force and stage_is_current(report_dir, config, inputs):
        say(f"{report_dir}: report current (same config and inputs); skipped (--force redoes it)")
        m = json.loads((report_dir / "metrics.json").read_text())
        return {"skipped": True, "report_dir": str(report_dir), "index": str(report_dir / "index.html"),
                "metrics": m, "timings": {"total_s": time.perf_counter() - t0}}

    fig_dir = report_dir / FIGURES_DIR
    fig_dir.mkdir(parents=True, exist_ok=True)
    results = _run_experiments(cfg, run_dir, fig_dir, workers, say, scheduler, timings)
    lay = RunLayout(run_dir)
    clf = json.loads((lay.classifier / METRICS).read_text())
    roi = json.loads((lay.roi / METRICS).read_text())
    headline = _headline(results.comparison)
    _draw_figures(cfg, run_dir, fig_dir, results, clf)
    metrics = _report_metrics(cfg, run_dir.name, config, headline, results, clf, roi, sweeps, jobs, timings)
    from pipelines.evaluate.separability import run_separability

    metrics["separability"] = run_separability(run_dir)  # the CNN per cell beside the probe's ceiling
    from pipelines.evaluate.report import write_report

    timings["total_s"] = time.perf_counter() - t0
    metrics["timings"] = timings
    outputs = write_report(metrics, cfg, report_dir)
    write_stage_manifest(report_dir, STAGE, config, inputs, outputs, timings=timings)
    say(f"wrote {report_dir / 'index.html'} ({time.perf_counter() - t0:.0f} s)")
    return {"skipped": False, "report_dir": str(report_dir), "index": str(report_dir / "index.html"),
            "metrics": metrics, "timings": timings}


def _make_runs_and_sweeps(cfg: PipelineConfig, run_dir: Path, workers: int | None, say: Callable[[str], None],
                          scheduler: Scheduler | None, timings: dict[str, float]) -> tuple[list[dict], list[dict]]:
    """Every training run and sweep dataset the report needs (cached ones skipped): their
    records, (jobs, sweeps). Adds ``training_s`` and ``sweep_generate_s`` to ``timings``."""
    t = time.perf_counter()
    jobs = run_training(cfg, run_dir, workers=workers, log=say, scheduler=scheduler)
    timings["training_s"] = time.perf_counter() - t
    t = time.perf_counter()
    if scheduler is not None:
        _collect_early_sweeps(scheduler, cfg, say)
    sweeps = generate_sweeps(cfg, run_dir, log=say)
    timings["sweep_generate_s"] = time.perf_counter() - t
    return jobs, sweeps


def _report_inputs(run_dir: Path, upstream: dict[str, str], jobs: list[dict], sweeps: list[dict]) -> dict[str, str]:
    """sha256 of everything the report reads: the upstream artefacts, each training run's and
    each sweep dataset's manifest."""
    inputs = dict(upstream)
    for j in jobs:
        inputs[f"{j['stage_dir']}/manifest.json"] = sha256_of(run_dir / j["stage_dir"] / "manifest.json")
    for s in sweeps:
        inputs[f"sweeps/{s['name']}"] = s["manifest_sha256"]
    return inputs


def _report_config(cfg: PipelineConfig, run_dir: Path) -> dict:
    """The config the report's manifest records: the run's name, the config, and where P-GPR is."""
    root = pgpr_root(cfg)
    return {"run": run_dir.name, **config_dict(cfg),
            "pgpr_dataset": {"root": str(root), "available": root.is_dir()}}


@dataclass
class _Experiments:
    """What the report's experiments returned."""

    comparison: dict  # the headline comparison, :func:`~pipelines.stages.comparison.run_comparison`
    points: list[dict]  # the sweep points of Figs. 7 and 8, :func:`evaluate_sweeps`
    curves: list[dict]  # the convergence runs of Fig. 10, :func:`convergence_curves`
    pgpr: dict  # the detector and classifier on P-GPR, :func:`run_pgpr`
    budgets: dict | None = None  # the budgeted comparison, :func:`run_budget_comparison` (None: evaluate.budgets off)


def _run_experiments(cfg: PipelineConfig, run_dir: Path, fig_dir: Path, workers: int | None,
                     say: Callable[[str], None], scheduler: Scheduler | None,
                     timings: dict[str, float]) -> _Experiments:
    """The headline comparison, the sweeps, the convergence curves and the P-GPR runs (its
    figures into ``fig_dir``) and, with ``evaluate.budgets``, the budgeted comparison. Adds
    ``comparison_s``, ``sweep_evaluate_s``, ``pgpr_s`` and ``budgets_s`` to ``timings``."""
    from pipelines.stages.comparison import run_comparison

    t = time.perf_counter()
    say("headline comparison on the test sites ...")
    comparison = run_comparison(cfg, run_dir, cfg.survey.reward, HEADLINE_EPSILON, log=say, scheduler=scheduler)
    timings["comparison_s"] = time.perf_counter() - t
    t = time.perf_counter()
    say("controlled sweeps (Figs. 7 and 8) ...")
    points = evaluate_sweeps(cfg, run_dir, workers=workers, log=say, scheduler=scheduler)
    timings["sweep_evaluate_s"] = time.perf_counter() - t
    curves = convergence_curves(cfg, run_dir)
    t = time.perf_counter()
    pgpr = run_pgpr(cfg, run_dir, fig_dir, log=say)
    timings["pgpr_s"] = time.perf_counter() - t
    budgets = None
    if cfg.evaluate.budgets:
        from pipelines.stages.budget_comparison import run_budget_comparison

        t = time.perf_counter()
        say("success against a step budget on the test sites ...")
        budgets = run_budget_comparison(cfg, run_dir, log=say, scheduler=scheduler, workers=workers)
        timings["budgets_s"] = time.perf_counter() - t
    return _Experiments(comparison, points, curves, pgpr, budgets)


def _draw_figures(cfg: PipelineConfig, run_dir: Path, fig_dir: Path, results: _Experiments, clf: dict) -> None:
    """The report's figures into ``fig_dir``: drawn from ``results`` and the classifier's
    metrics ``clf``, or copied from the build-roi and train-classifier stages."""
    from pipelines.classifier.figures import plot_fig9

    comparison, points, curves = results.comparison, results.points, results.curves
    methods = tuple(cfg.evaluate.sweep_methods)
    name = run_dir.name
    figures.plot_comparison(comparison["methods"], fig_dir / "comparison.png",
                            f"{name}: {comparison['eval_episodes']} episodes on {comparison['test_sites']} "
                            f"{comparison['test_split']} sites")
    figures.plot_fig7(points, methods, fig_dir / "fig7_clay_sand.png",
                      f"{name}: success rate vs clutter, heterogeneous soil ({cfg.evaluate.sweep_episodes} episodes "
                      "per point; bars: 95 % Wilson interval)")
    figures.plot_fig8(points, methods, fig_dir / "fig8_diameter_depth.png",
                      f"{name}: success rate vs object diameter and burial depth")
    plot_fig9(clf, fig_dir / "fig9_accuracy_vs_roi.png",
              f"{name}: classification accuracy vs RoI dimension ({clf.get('evaluated_split')} split)")
    figures.plot_fig10(curves, fig_dir / "fig10_convergence.png",
                       f"{name}: episode return vs time steps ({cfg.evaluate.convergence_steps} steps per run, "
                       f"moving average over {cfg.evaluate.convergence_window} episodes)")
    if results.budgets is not None:
        bd = results.budgets
        figures.plot_budget_curves(bd, fig_dir / BUDGET_FIGURE,
                                   f"{name}: success vs step budget, {bd['n_episodes']} episodes on {bd['n_sites']} "
                                   "test sites (bars: 95 % site-bootstrap interval)")
    lay = RunLayout(run_dir)
    _copy_figure(lay.roi / ROI_FIG5, fig_dir / "fig5_roi_examples.png")
    _copy_figure(lay.roi / ROI_BARS_PNG, fig_dir / "roi_hit_rate.png")
    _copy_figure(lay.classifier / CONFUSION_PNG, fig_dir / "confusion.png")
    _copy_figure(lay.classifier / LEARNING_CURVE_PNG, fig_dir / "learning_curve.png")
    _copy_figure(lay.classifier / RELIABILITY_PNG, fig_dir / "reliability.png")


def _report_metrics(cfg: PipelineConfig, name: str, config: dict, headline: dict, results: _Experiments,
                    clf: dict, roi: dict, sweeps: list[dict], jobs: list[dict], timings: dict[str, float]) -> dict:
    """metrics.json of the report (every number in it), without its timings: ``headline``
    (:func:`_headline`), the experiments' ``results``, the classifier's and the RoI detector's
    metrics ``clf`` and ``roi``, the sweep datasets and the training runs."""
    methods = tuple(cfg.evaluate.sweep_methods)
    return {
        "run": name, "preset": cfg.preset, "written": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "config_hash": config_hash(config),
        "headline": headline,
        "sweeps": _sweep_metrics(results.points, methods),
        "sweep_resolution": _sweep_resolution(cfg, timings["sweep_evaluate_s"]),
        "fig9": _fig9_metrics(clf),
        "convergence": _convergence_metrics(results.curves, cfg),
        "perception": {"roi_split": roi.get("split"), "roi": roi.get("overall"),
                       "roi_baselines": {k: v.get("overall") for k, v in (roi.get("baselines") or {}).items()},
                       "roi_per_medium": {k: v.get("hit_rate") for k, v in roi.get("per_medium", {}).items()},
                       "classifier_accuracy": clf.get("accuracy"),
                       "metal_vs_nonmetal_accuracy": clf.get("metal_vs_nonmetal_accuracy")},
        "pgpr": results.pgpr,
        **({"budgets": results.budgets} if results.budgets is not None else {}),
        "sweep_datasets": [{k: s[k] for k in ("name", "factor", "value", "medium", "scenes")} for s in sweeps],
        "training_runs": [{k: j[k] for k in ("job", "group", "stage_dir", "steps", "episodes", "train_s")}
                          for j in jobs],
    }
