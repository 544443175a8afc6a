"""The report: one list of blocks (headings, paragraphs, tables, figures) built from the
metrics dict, rendered twice: ``report.md`` (figures linked) and ``index.html`` (figures
embedded as base64 PNG, no external resources: it opens from disk with no server), next to
``metrics.json`` (every number of the report)."""

from __future__ import annotations

import base64
import html
import math
import os
from pathlib import Path
from typing import Any

from pipelines.artefacts import save_json
from pipelines.config import PipelineConfig

from .paper import PAPER, TABLE_IV
from pipelines.layout import FIGURES_DIR

__all__ = ["build_blocks", "render_markdown", "render_html", "write_report"]

Block = tuple  # ("h1"|"h2"|"p"|"ul", text|list) | ("table", header, rows) | ("img", file, caption)

DEVIATIONS = [
    "2-D TMz FDTD (the paper used gprMax 2-D too), but our own batched engine, checked against gprMax 4.0.1 "
    "reference traces (max difference ~1e-5 of peak).",
    "Quick preset: 300 scenes x 3 frequencies (250/400/600 MHz) with 24 traces x 256 samples over a 0.8 m line, "
    "not 40,320 B-scans at 64 traces; the paper preset restores the paper's scale (GPU or Ray cluster).",
    "The survey is a 2-D ground plane (3 m square) on which B-scans are assembled from each scene's trace bank by "
    "perpendicular distance to the pipe axis; the paper does not specify its site model.",
    "DQN: by default a light CNN (Double DQN, squared loss, 4-step returns with gamma 0.9, exploratory moves "
    "repeated, counterfactual declare transitions) trained for a fixed env-step budget on 2 CPU cores; the "
    "paper's Table II/III network and values are the `paper` config.",
    "Success needs the declared RoI to contain the true apex AND the right material; the paper's 'high "
    "confidence' criterion is not defined further.",
    "Convergence (Table IV) is our stated definition (the paper gives none), over much shorter runs than the "
    "paper's 15,000 episodes.",
]


def _pct(x: Any, digits: int = 0) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{100 * x:.{digits}f} %"


def _num(x: Any, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}f}"


def _ci(ci) -> str:
    return "n/a" if not ci else f"{100 * ci[0]:.0f}-{100 * ci[1]:.0f} %"


def _sweep_table(entry: dict, methods) -> tuple[list[str], list[list[str]]]:
    header = ["medium", "value", "sites (visible apex)"] + [f"{m} success" for m in methods] + ["AC-GPR steps"]
    rows = []
    for med, e in entry["per_medium"].items():
        for i, v in enumerate(e["values"]):
            row = [med.replace("_", " "), f"{v:g}", f"{e['sites'][i]} ({e['sites_with_visible_apex'][i]})"]
            for m in methods:
                s = e[m][i]
                row.append(f"{_pct(s['success_rate'])} ({s['wins']}/{s['episodes']})")
            row.append(_num(e["dqn"][i]["mean_steps"]) if "dqn" in e else "n/a")
            rows.append(row)
    return header, rows


def build_blocks(metrics: dict, cfg: PipelineConfig) -> list[Block]:
    """The report's content, in order (module doc)."""
    b: list[Block] = []
    b.append(("h1", f"AC-GPR report: run '{metrics['run']}' (preset {metrics['preset']})"))
    b.append(("p", f"Written {metrics['written']} by `acgpr evaluate` from this run's own artefacts. Every number "
                   "is in metrics.json beside this file. Reproduce with `acgpr run --preset "
                   f"{metrics['preset']}`."))
    b += _headline(metrics)
    b += _budgets(metrics)
    b += _sweeps(metrics, cfg)
    b += _classification(metrics)
    b += _separability(metrics)
    b += _convergence(metrics, cfg)
    b += _perception(metrics)
    b += _real_bscans(metrics)
    b += _details(metrics)
    return b


def _headline(metrics: dict) -> list[Block]:
    """Section 1: the headline comparison on the held-out test sites."""
    from pipelines.evaluate.spread import format_spread

    b: list[Block] = []
    h = metrics["headline"]
    b.append(("h2", "1. Headline comparison (held-out test sites)"))
    b.append(("p", f"{h['eval_episodes']} episodes per method on {h['test_sites']} sites built from the "
                   f"'{h['test_split']}' split's scenes (never seen in training). Success rate = w/(w+l): a win is a "
                   "declaration whose RoI holds the true apex with the right material; truncations are losses."))
    header = ["method", "success rate", "95 % CI", "success, metal vs non-metal", "material acc. (declared)",
              "steps", "distance (m)", "traces", "battery used", "training env steps"]
    rows = [[m["label"], f"{_pct(m['success_rate'], 1)} ({m['wins']}/{m['episodes']})", _ci(m["success_rate_ci95"]),
             _pct(m.get("success_rate_metal"), 1), f"{_pct(m['material_accuracy'], 1)} (n={m['material_judged']})", _num(m["mean_steps"]),
             _num(m["mean_distance_m"], 2), _num(m["mean_traces"], 0), _pct(m["mean_battery_used"]),
             str(m["training_steps"] or "-")] for m in h["methods"]]
    b.append(("table", header, rows))
    b.append(("img", "comparison.png", "Success rate (95 % Wilson interval) and mean steps per method."))
    multi = [m for m in h["methods"] if len(m.get("seeds") or []) > 1]
    if multi:
        b.append(("p", "Across training seeds: each learned method trained again with other agent seeds "
                       "(evaluate.headline_seeds), every seed evaluated on the same test episodes; the table above "
                       f"is seed {multi[0]['seeds'][0]['seed']}. Mean ± sample standard deviation (min-max)."))
        b.append(("table", ["method", "seeds", "success rate", "success, metal vs non-metal", "steps", "per seed"],
                  [[m["label"], str(len(m["seeds"])), format_spread(m["across_seeds"]["success_rate"], True),
                    format_spread(m["across_seeds"]["success_rate_metal"], True),
                    format_spread(m["across_seeds"]["mean_steps"], False),
                    ", ".join(f"{r['wins']}/{r['episodes']}" for r in m["seeds"])] for m in multi]))
    if h.get("per_medium"):
        keys = [m["key"] for m in h["methods"]]
        b.append(("p", "The same test episodes by medium (the four media of the dataset):"))
        b.append(("table", ["medium"] + [m["label"] for m in h["methods"]],
                  [[med.replace("_", " ")] + [f"{_pct(v[k]['success_rate'])} ({v[k]['wins']}/{v[k]['episodes']})"
                                               if k in v else "-" for k in keys]
                   for med, v in h["per_medium"].items()]))
    views = [[m["label"], g["views"], str(g["episodes"]), _pct(g["success_rate"], 1), _pct(g["material_accuracy"], 1)]
             for m in h["methods"] for g in (m.get("by_views") or []) if g["episodes"]]
    if views:
        b.append(("p", "Evidence: the declared episodes by the number of survey lines whose views the belief fused "
                       "(one view per line with a classified RoI; docs/design.md section 12)."))
        b.append(("table", ["method", "views", "declared", "success rate", "material acc."], views))
    claims = h.get("claims", {})
    b.append(("p", f"Paper: {PAPER['headline'][0]} Ours: "
                   + "; ".join(f"{k.replace('_', ' ')}: {'yes' if v else 'no'}" for k, v in claims.items())
                   + ". Where a claim reads 'no', this run does not reproduce it."))
    for n in h.get("notes", []):
        b.append(("p", f"Note: {n}."))
    return b


def _budget_intro(bd: dict) -> str:
    """Section 1b's first paragraph: the budgets, episodes, perceptor, judge and how each method is run."""
    fr, steps = bd["fractions"], bd["budgets"]
    sm = bd["info_gain_sensor_model"]
    return (f"A budget is a fraction of the raster's full-survey steps on a site ({bd['raster_full_steps']} "
            f"steps): {', '.join(f'{f:g} = {n}' for f, n in zip(fr, steps))} steps. The same "
            f"{bd['n_episodes']} episodes on {bd['n_sites']} test sites as the headline, the run's perceptor "
            "(calibrated RoI detector and trained classifier) and the same judge as the agent ("
            + ("the fused belief" if bd.get("judge") == "fused belief" else "the last window's test")
            + "). " + ("The subject, AC-GPR's DQN told its budget, was trained with a budget drawn per "
                       "episode from these and the remaining fraction in its observation; it runs once per "
                       "budget, and when the budget runs out the env declares what the judge holds then. "
                       "The other online methods never read a budget (the headline DQN"
                       if "dqn_budget" in bd["methods"] else "The online methods never read a budget (the "
                       "trained DQN") + " was trained without the budget in "
            "its observation; the SPRT raster, coarse-to-fine, the info-gain surveyor, the sweep heuristic "
            "and random do not look at it): each runs one unbudgeted episode under the env's limits, scored "
            "under budget n by what the env's budget would have declared after step n "
            "(`budgets.outcomes_from_record`), or by its own ending if that came first. The cut rasters "
            "(the headline raster's lines, stopped after n steps, offline perception, no battery limit) "
            "run once per budget; the oracle is the best of the middle-frequency cut raster's windows "
            "(some window it recorded within the budget would win a declaration). The info-gain "
            f"surveyor's sensor model: {sm['source']} ({sm['classified']} of {sm['bscans']} B-scans "
            "classified, Laplace pseudo-count "
            f"{sm['prior_count']:g}; mean diagonal per frequency "
            + ", ".join(f"{d:.2f}" for d in sm["mean_diagonal_per_frequency"]) + "). Intervals: 95 % "
            f"site bootstrap ({bd['methods'][next(iter(bd['methods']))]['n_boot']} replicates, the same "
            "site draws for every method and budget).")


def _budgets(metrics: dict) -> list[Block]:
    """Section 1b: success against a step budget (the budgeted comparison; absent when
    ``evaluate.budgets`` is empty)."""
    bd = metrics.get("budgets")
    if not bd:
        return []
    fr, steps = bd["fractions"], bd["budgets"]
    b: list[Block] = [("h2", "1b. Success against a step budget (held-out test sites)")]
    b.append(("p", _budget_intro(bd)))
    header = (["method"] + [f"{f:g} ({n} steps)" for f, n in zip(fr, steps)]
              + ["area [95 % CI]", "mean rate", f"budget to match the full raster ({_pct(bd['target'])})"])
    rows = []
    for key in bd.get("order") or list(bd["methods"]):
        m = bd["methods"][key]
        rows.append([m.get("label", key)]
                    + [f"{_pct(r)} [{_ci(ci)}]" for r, ci in zip(m["rates"], m["ci"])]
                    + [f"{m['area']:.3f} [{m['area_ci'][0]:.3f}-{m['area_ci'][1]:.3f}]", _pct(m["mean_rate"], 1),
                       "not reached" if m["budget_to_match"] is None else f"{m['budget_to_match']:g}"])
    b.append(("table", header, rows))
    b += _second_judge_table(bd)
    b.append(("img", "budget_curves.png", "Success rate against the step budget per method (bars: 95 % site-bootstrap "
                                          "interval; methods offset sideways at each budget)."))
    tests = bd.get("mcnemar") or []
    if tests:
        by: dict[str, dict] = {}
        order = list(bd.get("order") or bd["methods"])
        for t in tests:
            by.setdefault(t["method"], {})[t["fraction"]] = t
        subject = bd["methods"].get(bd.get("subject", "dqn"), {}).get("label", "AC-GPR DQN")
        b.append(("p", f"{subject} against each non-oracle method at each budget: exact McNemar test on the "
                       "discordant episodes (b: the DQN won and the other lost, c: the reverse), p-values Holm-adjusted "
                       f"over all {len(tests)} tests, and the difference of the rates (DQN minus the other) with its "
                       "paired 95 % site-bootstrap interval. Cells: b/c, adjusted p; difference [interval] in points."))
        b.append(("table", ["against"] + [f"{f:g}" for f in fr],
                  [[bd["methods"][k].get("label", k)]
                   + [f"{v[f]['b']}/{v[f]['c']}, {v[f]['p_holm']:.2g}; {100 * v[f]['difference']:+.0f} "
                      f"[{100 * v[f]['difference_ci'][0]:+.0f}, {100 * v[f]['difference_ci'][1]:+.0f}]"
                      if f in v else "-" for f in fr] for k, v in sorted(by.items(), key=lambda kv: order.index(kv[0])
                                                                          if kv[0] in order else len(order))]))
    ends = [f"{m.get('label', k)}: " + ", ".join(f"{r} {n}" for r, n in m["truncations_unbudgeted"].items())
            for k, m in bd["methods"].items() if m.get("truncations_unbudgeted")]
    if ends:
        b.append(("p", "The online methods' unbudgeted episodes ended on the env's limits (of "
                       f"{bd['n_episodes']}; an ending before a budget's step is a loss under that budget): "
                       + "; ".join(ends) + ". The cut rasters and the oracle run without the battery limit, as the "
                       "headline raster does. A cut raster's rate need not grow with the budget: it declares its "
                       "best-scoring window (r_i x confidence), and a later window can outscore a winning one; the "
                       "oracle's never falls."))
    hw = bd["half_width"]
    per_site = bd["n_episodes"] / max(1, bd["n_sites"])
    sig = [t for t in tests if t["p_holm"] <= 0.05]
    b.append(("p", f"What this resolves: {bd['n_sites']} test sites ({per_site:.1f} episodes each, and episodes on a "
                   "site mostly agree: a cut raster's are identical) make the site-bootstrap half-widths up to "
                   f"{100 * hw['max']:.0f} points (median {100 * hw['median']:.0f}), so curves closer than about that "
                   "are not told apart, and the ranking of methods whose rates are near zero at a budget is "
                   "noise. The McNemar tests count episodes as independent, which episodes on one site are not: "
                   "their p-values are optimistic by up to the number of episodes per site, so read them with the "
                   f"intervals. {len(sig)} of {len(tests)} comparisons are significant at 0.05 after Holm"
                   + (": " + "; ".join(f"{bd['methods'][t['method']].get('label', t['method'])} at {t['fraction']:g} "
                                      f"({'DQN better' if t['b'] > t['c'] else 'DQN worse'})" for t in sig)
                      if sig else "") + "."))
    return b


def _second_judge_table(bd: dict) -> list[Block]:
    """Section 1b's second column: the same episodes judged by the other judge (the fused belief
    when the run's own is the last window)."""
    sj = bd.get("second_judge")
    if not sj:
        return []
    fr = bd["fractions"]
    rows = [[bd["methods"][k].get("label", k)] + [f"{_pct(r)} [{_ci(ci)}]" for r, ci in zip(m["rates"], m["ci"])]
            + [f"{m['area']:.3f}"] for k, m in ((k, sj["methods"][k]) for k in sj.get("order") or sj["methods"])]
    text = (f"The same episodes judged by the {sj['judge']} instead (each step's verdict of that judge on a "
            "declaration then, `info[\"declare_success_belief\"]` / `[\"declare_success_window\"]`; without "
            "`survey.evidence` the belief is fused beside the episode and read by nothing else, so every trajectory "
            "is the one above). Success rate [95 % CI] at each budget and the area:")
    return [("p", text), ("table", ["method"] + [f"{f:g}" for f in fr] + ["area"], rows)]


def _sweeps(metrics: dict, cfg: PipelineConfig) -> list[Block]:
    """Sections 2-3: the sweeps of Figs. 7 and 8."""
    b: list[Block] = []
    e = cfg.evaluate
    sw = metrics["sweeps"]
    methods = tuple(e.sweep_methods)
    b.append(("h2", "2. Success rate versus clutter (paper Fig. 7)"))
    b.append(("p", f"Controlled test sites in heterogeneous (fractal Peplinski) soil with the clay or the sand "
                   f"fraction pinned, a {e.sweep_diameter:g} m pipe at {e.sweep_depth:g} m, all three materials, "
                   f"random surfaces and fills; {e.sweep_scenes_per_material} scene(s) per material and point, "
                   f"{e.sweep_sites} sites and {e.sweep_episodes} episodes per point and method. Each point is its own "
                   "dataset made by the generate stage (cached)."))
    b.append(("img", "fig7_clay_sand.png", "Success rate vs clay fraction (a) and sand fraction (b)."))
    res = metrics.get("sweep_resolution")
    if res and res.get("widest_half_width") is not None:
        b.append(("p", f"Resolution: with {res['episodes_per_point']} episodes a point's 95 % interval is up to "
                       f"±{100 * res['widest_half_width']:.0f} points wide; ±{100 * res['target_half_width']:.0f} "
                       f"points needs {res['episodes_per_point_for_target']} episodes per point and method, about "
                       f"{res['sweep_evaluate_s_for_target'] / 60:.0f} min of sweep evaluation at this run's pace "
                       f"({res['sweep_evaluate_s']:.0f} s now; set evaluate.sweep_episodes)."))
    for f in ("clay", "sand"):
        b.append(("p", f"Paper: {sw[f]['comparison']['paper']} {sw[f]['comparison']['sentence']}"))
        b.append(("table", *_sweep_table(sw[f], methods)))

    b.append(("h2", "3. Success rate versus diameter and burial depth (paper Fig. 8)"))
    b.append(("p", f"Media {', '.join(m.replace('_', ' ') for m in e.sweep_media)}; depth held at "
                   f"{e.sweep_depth:g} m for the diameter sweep, diameter at {e.sweep_diameter:g} m for the depth sweep."))
    b.append(("img", "fig8_diameter_depth.png", "Success rate vs diameter (a) and burial depth (b), per medium."))
    for f in ("diameter", "depth"):
        b.append(("p", f"Paper: {sw[f]['comparison']['paper']} {sw[f]['comparison']['sentence']}"))
        b.append(("table", *_sweep_table(sw[f], methods)))
    return b


def _classification(metrics: dict) -> list[Block]:
    """Section 4: the material classifier (Fig. 9), its baselines and calibration."""
    b: list[Block] = []
    f9 = metrics["fig9"]
    b.append(("h2", "4. Classification accuracy versus RoI dimension (paper Fig. 9)"))
    b.append(("p", f"The material CNN (paper Table II) on detected RoIs of held-out scenes ({f9['evaluated_split']} "
                   f"split, n = {f9['n']}): three-class accuracy {_pct(f9['accuracy'], 1)}, metal vs non-metal "
                   f"{_pct(f9['metal_vs_nonmetal_accuracy'], 1)}, PVC vs concrete {_pct(f9['pvc_vs_concrete_accuracy'], 1)}. "
                   "Per medium: " + ", ".join(f"{k.replace('_', ' ')} {_pct(v)}" for k, v in f9["per_medium"].items())
                   + "."))
    b.append(("img", "fig9_accuracy_vs_roi.png", "Accuracy vs RoI dimension, one panel per medium."))
    b.append(("p", f"Paper: {f9['comparison']['paper']} {f9['comparison']['sentence']}"))
    if f9.get("baselines"):
        base = f9["baselines"]
        rows = [["Table II CNN (detected RoI crops)", _pct(f9["accuracy"], 1), _pct(f9["metal_vs_nonmetal_accuracy"], 1),
                 _pct(f9["pvc_vs_concrete_accuracy"], 1)]]
        labels = {"majority": f"majority class ({base.get('majority', {}).get('class')})",
                  "physical_logistic": "logistic regression on echo amplitude, polarity, apex time"}
        for key, label in labels.items():
            r = base.get(key) or {}
            rows.append([label, _pct(r.get("accuracy"), 1), _pct(r.get("metal_vs_nonmetal_accuracy"), 1),
                         _pct(r.get("pvc_vs_concrete_accuracy"), 1)])
        b.append(("p", "The classifier against trivial baselines (same held-out B-scans; the regression sees three "
                       "physical features of the same box the CNN crops):"))
        b.append(("table", ["classifier", "three-class", "metal vs non-metal", "PVC vs concrete"], rows))
    if f9.get("metal_vs_nonmetal_per_fill"):
        b.append(("p", "Where physics blurs the classes: metal vs non-metal by pipe fill "
                       + ", ".join(f"{k} {_pct(v)}" for k, v in f9["metal_vs_nonmetal_per_fill"].items())
                       + "; PVC vs concrete by fill "
                       + ", ".join(f"{k} {_pct(v)}" for k, v in f9.get("pvc_vs_concrete_per_fill", {}).items())
                       + ". A water fill reflects with metal's polarity, and a hollow pipe's echo is mostly its "
                         "fill's, whatever the wall; classifier metrics.json (physics) has the reflection "
                         "coefficients per medium."))
    if f9.get("learning_curve"):
        rows = [[f"{r['fraction']:g}", str(r["scenes"]), _pct(r["accuracy"], 1), _pct(r["metal_vs_nonmetal_accuracy"], 1)]
                for r in f9["learning_curve"]]
        rows.append(["1", str(f9.get("training_scenes") or "all"), _pct(f9["accuracy"], 1),
                     _pct(f9["metal_vs_nonmetal_accuracy"], 1)])
        b.append(("p", "Learning curve: the same network trained on a fraction of the training scenes, scored on the "
                       "same held-out B-scans."))
        b.append(("table", ["fraction", "training scenes", "three-class", "metal vs non-metal"], rows))
        b.append(("img", "learning_curve.png", "Classifier accuracy vs training scenes (same held-out B-scans)."))
    b.append(("img", "confusion.png", "Confusion matrix of the classifier on the held-out split."))
    cal = f9.get("calibration") or {}
    if cal:
        b.append(("p", f"Calibration: one temperature T = {cal['temperature']:.2f} fitted on the val split divides "
                       f"the logits (the accuracy is unchanged); on the {f9['evaluated_split']} split the expected "
                       f"calibration error goes from {cal['ece_before']:.3f} to {cal['ece_after']:.3f} and the "
                       f"negative log-likelihood from {cal['nll_before']:.3f} to {cal['nll_after']:.3f} nats."))
        fu = cal.get("fusion")
        if fu:
            b.append(("p", f"Fusing the views of a scene (its B-scans at the {_num(fu['mean_views'], 0)} frequencies, "
                           f"{fu['groups']} scenes): the independence correction tau = {fu['tempering']:.2f} fitted on "
                           f"val; three-class accuracy {_pct(fu['one_view']['accuracy'], 1)} for one view, "
                           f"{_pct(fu['fused_tau']['accuracy'], 1)} fused; metal vs non-metal "
                           f"{_pct(fu['one_view'].get('metal_vs_nonmetal_accuracy'), 1)} -> "
                           f"{_pct(fu['fused_tau'].get('metal_vs_nonmetal_accuracy'), 1)} (NLL {fu['one_view']['nll']:.3f} -> "
                           f"{fu['fused_tau']['nll']:.3f}; independent views, tau = 1: "
                           f"{fu['fused_independent']['nll']:.3f}). The survey's belief fuses with this tau."))
        b.append(("img", "reliability.png", "Reliability diagram of the classifier before and after temperature "
                                            "scaling (held-out split)."))
    return b


def _separability(metrics: dict) -> list[Block]:
    """Section 4b: the classifier per frequency, fill and contrast band beside the pipe-physics
    probe's ceiling (:mod:`pipelines.evaluate.separability`); nothing for a metrics dict without it."""
    from pipelines.evaluate.separability import SECTION_TITLE, separability_blocks

    section = metrics.get("separability")
    return separability_blocks(section, title=f"4b. {SECTION_TITLE}") if section else []


def _convergence(metrics: dict, cfg: PipelineConfig) -> list[Block]:
    """Section 5: convergence of the reward types (Fig. 10, Table IV)."""
    b: list[Block] = []
    e = cfg.evaluate
    cv = metrics["convergence"]
    b.append(("h2", "5. Convergence of the reward types (paper Fig. 10, Table IV)"))
    b.append(("img", "fig10_convergence.png", "Episode return vs env steps for each reward type: AC-GPR with epsilon "
                                              "decay (a), epsilon 0.001 (b), epsilon 1 (c), and Q-learning (d)."))
    b.append(("p", f"Convergence definition: {cv['definition']}."))
    names = {"decay": "AC-GPR (epsilon decay)", "qlearning": "Q-learning", "fixed": "AC-GPR (epsilon = 0.001)",
             "random": "AC-GPR (epsilon = 1)"}
    rewards = list(e.convergence_rewards)
    header = ["model"] + [f"{r}: ours / paper" for r in rewards]
    rows = []
    for panel in ("decay", "qlearning", "fixed", "random"):
        if panel not in cv["table_iv"]:
            continue
        row = [names[panel]]
        for r in rewards:
            v = cv["table_iv"][panel].get(r, {})
            ours = "not converged" if v.get("ours") is None else f"{v['ours']:.3g}"
            paper = TABLE_IV.get((panel, r))
            row.append(f"{ours} / {paper:.3g}" if paper else ours)
        rows.append(row)
    b.append(("table", header, rows))
    b.append(("p", f"Paper: {cv['paper']} " + " ".join(cv["sentences"])))
    return b


def _perception(metrics: dict) -> list[Block]:
    """Section 6: the RoI detector on simulated B-scans, beside trivial boxes."""
    b: list[Block] = []
    p = metrics["perception"]
    b.append(("h2", "6. Perception on simulated B-scans"))
    roi = p.get("roi") or {}
    b.append(("p", f"RoI detector (Renyi entropy + Otsu, calibrated by build-roi) on the {p['roi_split']} split: "
                   f"apex hit rate {_pct(roi.get('hit_rate'), 1)}, mean IoU {_num(roi.get('mean_iou'), 3)} "
                   f"(n = {roi.get('n')}). Per medium: "
                   + ", ".join(f"{k.replace('_', ' ')} {_pct(v)}" for k, v in p["roi_per_medium"].items()) + "."))
    if p.get("roi_baselines"):
        rows = [["calibrated detector", _pct(roi.get("hit_rate"), 1), _num(roi.get("mean_iou"), 3)]]
        names = {"whole_image": "a box over the whole B-scan",
                 "centred_mean_box": "a box of the mean truth size at the image centre"}
        for key, label in names.items():
            r = p["roi_baselines"].get(key) or {}
            rows.append([label, _pct(r.get("hit_rate"), 1), _num(r.get("mean_iou"), 3)])
        b.append(("table", ["RoI", "apex hit rate", "mean IoU"], rows))
    b.append(("img", "fig5_roi_examples.png", "Detector examples (the paper's Fig. 5): B-scan, entropy curves, "
                                              "thresholds and box."))
    b.append(("img", "roi_hit_rate.png", "Detector hit rate by medium and material."))
    return b


def _real_bscans(metrics: dict) -> list[Block]:
    """Section 7: P-GPR real B-scans (entropy detector and the learned one)."""
    b: list[Block] = []
    pg = metrics["pgpr"]
    b.append(("h2", "7. Real B-scans: P-GPR (beyond the paper)"))
    if not pg.get("available"):
        b.append(("p", f"Not evaluated: {pg.get('reason')}."))
    else:
        header = ["split", "images", "labels", "RoI hit (centre) all / steel / pipe", "chance (same boxes, random "
                  "places)", "pipe-vs-steel accuracy", "majority baseline", "balanced accuracy"]
        rows = []
        for split, r in pg["splits"].items():
            if "error" in r:
                rows.append([split, "-", "-", r["error"], "", "", "", ""])
                continue
            hc, ch = r["hit_rate_centre"], r["chance_hit_rate_centre"]
            n_lab = r["n_labels"].get("all") if isinstance(r["n_labels"], dict) else r["n_labels"]
            rows.append([split, str(r["n_images"]), str(n_lab),
                         " / ".join(_pct(hc.get(k), 1) for k in ("all", "steel", "pipe")), _pct(ch.get("all"), 1),
                         _pct(r["pipe_vs_steel_accuracy"], 1), _pct(r["majority_baseline"], 1),
                         _pct(r["balanced_accuracy"], 1)])
        b.append(("table", header, rows))
        b.append(("p", "Nothing is fitted to P-GPR (1.6 GHz, real clutter, rebar grids): the detector and the CNN "
                       "were trained on this run's simulations only. Low numbers here measure the gap between "
                       "simulation and field data, not a tuned result."))
        for split, r in pg["splits"].items():
            if "figure" in r:
                b.append(("img", r["figure"], f"P-GPR {split} split: labelled boxes and detections."))
        ld = pg.get("learned") or {}
        if ld.get("available"):
            rows = []
            for split, r in ld["splits"].items():
                if "error" in r:
                    continue
                o = r["one_to_one_iou30"]
                rows.append([split, str(r["images"]), _num(r["precision"], 3), _num(r["recall"], 3),
                             _num(r["map50"], 3), _num(r["map50_95"], 3), _num(o["recall"], 3),
                             _num(o["class_accuracy"], 3), r["note"]])
            b.append(("p", "The learned detector the package ships (a CenterNet pretrained on simulated walls and "
                           "fine-tuned on P-GPR train; acgpr train-detector), at its score threshold "
                           f"{ld['score_threshold']:.3f}; P-GPR's own baselines (test split, COCO-pretrained): "
                           "YOLOv8n P 0.880 R 0.875 mAP@0.5 0.919, Faster R-CNN 0.752 / 0.968 / 0.917."))
            b.append(("table", ["split", "images", "precision (IoU 0.5)", "recall", "mAP@0.5", "mAP@[0.5:0.95]",
                                "recall at IoU 0.3", "steel vs pipe (matched)", "note"], rows))
    return b


def _details(metrics: dict) -> list[Block]:
    """Sections 8-9: deviations from the paper and run details."""
    b: list[Block] = []
    b.append(("h2", "8. Deviations from the paper"))
    b.append(("ul", DEVIATIONS))
    t = metrics.get("timings", {})
    b.append(("h2", "9. Run details"))
    b.append(("p", "Evaluate stage timings: " + ", ".join(f"{k} {v:.0f} s" for k, v in t.items()) + "."))
    b.append(("table", ["training run", "steps", "episodes", "train time (s)"],
              [[r["stage_dir"], str(r["steps"]), str(r["episodes"]), _num(r["train_s"], 0)]
               for r in metrics["training_runs"]]))
    return b

def _md_table(header, rows) -> str:
    esc = [lambda s: str(s).replace("|", "\\|")][0]
    lines = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def render_markdown(blocks: list[Block]) -> str:
    out = []
    for blk in blocks:
        kind = blk[0]
        if kind == "h1":
            out.append(f"# {blk[1]}")
        elif kind == "h2":
            out.append(f"## {blk[1]}")
        elif kind == "p":
            out.append(blk[1])
        elif kind == "ul":
            out.append("\n".join(f"- {x}" for x in blk[1]))
        elif kind == "table":
            out.append(_md_table(blk[1], blk[2]))
        elif kind == "img":
            out.append(f"![{blk[2]}]({FIGURES_DIR}/{blk[1]})\n\n*{blk[2]}*")
    return "\n\n".join(out) + "\n"


_CSS = """body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}h1{font-size:1.6em}h2{margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:1em 0;font-size:.86em}td,th{border:1px solid #ccc;padding:3px 7px;text-align:left}
th{background:#f3f3f3}figure{margin:1em 0}img{max-width:100%;border:1px solid #eee}figcaption{font-size:.85em;color:#555}
code{background:#f5f5f5;padding:0 3px}"""


def _inline(text: str) -> str:
    """Escape, then `code` spans."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def render_html(blocks: list[Block], figures_dir: Path) -> str:
    """Self-contained HTML: every figure read from ``figures_dir`` and embedded."""
    body = []
    title = next((blk[1] for blk in blocks if blk[0] == "h1"), "acgpr report")
    for blk in blocks:
        kind = blk[0]
        if kind in ("h1", "h2"):
            body.append(f"<{kind}>{_inline(blk[1])}</{kind}>")
        elif kind == "p":
            body.append(f"<p>{_inline(blk[1])}</p>")
        elif kind == "ul":
            body.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in blk[1]) + "</ul>")
        elif kind == "table":
            head = "".join(f"<th>{_inline(str(h))}</th>" for h in blk[1])
            rows = "".join("<tr>" + "".join(f"<td>{_inline(str(c))}</td>" for c in r) + "</tr>" for r in blk[2])
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif kind == "img":
            path = figures_dir / blk[1]
            if path.exists():
                data = base64.b64encode(path.read_bytes()).decode("ascii")
                body.append(f'<figure><img alt="{html.escape(blk[2])}" src="data:image/png;base64,{data}">'
                            f"<figcaption>{_inline(blk[2])}</figcaption></figure>")
            else:
                body.append(f"<p><em>figure {html.escape(blk[1])} was not produced</em></p>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.part")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_report(metrics: dict, cfg: PipelineConfig, report_dir: Path) -> list[str]:
    """metrics.json, report.md and index.html in ``report_dir`` (figures already in
    ``report_dir/figures``); returns the output names relative to ``report_dir``."""
    report_dir = Path(report_dir)
    blocks = build_blocks(metrics, cfg)
    save_json(report_dir / "metrics.json", metrics)
    _write_text(report_dir / "report.md", render_markdown(blocks))
    _write_text(report_dir / "index.html", render_html(blocks, report_dir / FIGURES_DIR))
    figs = sorted(f"{FIGURES_DIR}/{p.name}" for p in (report_dir / FIGURES_DIR).glob("*.png"))
    return ["metrics.json", "report.md", "index.html", *figs]
