"""The headline comparison: every method on the held-out test sites (docs/design.md section 9)."""

from __future__ import annotations

import csv
from contextlib import nullcontext
import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable


from pipelines.artefacts import (save_json)
from pipelines.config import PipelineConfig, config_dict

from pipelines.agents.evaluate import ROW_FIELDS, evaluate_policy
from pipelines.agents.policies import BASELINE_METHODS, LEARNED_METHODS, load_policy
from pipelines.stages.upstream import method_policy
from pipelines.stages.train_agent import make_env, run_train_agent, test_split_name, upstream_inputs
from pipelines.agents.run_config import SB3_MISSING, extra_seeds, sb3_available, seed_config, seed_stage_dir
from pipelines.stages.scheduler import Scheduler, Task
from pipelines.evaluate.spread import format_spread, seed_row, seed_spread
from pipelines.layout import AGENT_DIR, COMPARISON_CSV, COMPARISON_JSON, COMPARISON_MD, METRICS, RunLayout

# --- the comparison ---------------------------------------------------------------------------

METHOD_LABELS = {
    "dqn": "AC-GPR DQN (ours)", "sb3": "SB3 DQN (MultiInputPolicy)", "qlearning": "Q-learning (tabular)",
    "random": "random", "heuristic": "sweep heuristic", "raster": "conventional raster (offline)",
}


def _fmt(v, pct=False, digits=1):
    if v is None:
        return "n/a"
    return f"{100 * v:.{digits}f} %" if pct else f"{v:.{digits}f}"


def comparison_markdown(result: dict) -> str:
    lines = [f"# Survey comparison: {result['run']} ({result['test_split']} sites, "
             f"{result['eval_episodes']} episodes each)", "",
             "| method | success rate w/(w+l) | 95 % CI | success, metal vs non-metal | material acc. (declared) | "
             "steps | distance (m) | traces | battery used | steps (successes) | training env steps |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in result["methods"]:
        s = m["summary"]
        ci = s["success_rate_ci95"]
        lines.append(
            f"| {m['label']} | {_fmt(s['success_rate'], True)} ({s['wins']}/{s['episodes']}) | "
            f"{'n/a' if ci is None else f'{100 * ci[0]:.0f}-{100 * ci[1]:.0f} %'} | "
            f"{_fmt(s.get('success_rate_metal'), True)} | {_fmt(s['material_accuracy'], True)} (n={s['material_judged']}) | {_fmt(s['mean_steps'])} | "
            f"{_fmt(s['mean_distance_m'], digits=2)} | {_fmt(s['mean_traces'], digits=0)} | "
            f"{_fmt(s['mean_battery_used'], True, 0)} | {_fmt(s['mean_steps_success'])} | "
            f"{m.get('training_steps', '-')} |")
    lines += ["", "Success = the declared RoI contains the true apex of the declared line and the material is "
              "right (with the survey's evidence: the belief's RoI and fused material); truncations (battery, area, trace or step limit) count as losses. Battery used is a "
              "fraction of the agent's capacity; the raster runs without the env's limits, so it can exceed "
              "100 % (it is reported, not truncated)."]
    multi = [m for m in result["methods"] if len(m.get("seeds", [])) > 1]
    if multi:
        lines += ["", "Across training seeds (each seed evaluated on the same test episodes):", "",
                  "| method | seeds | success rate, mean ± sd (min-max) | metal vs non-metal, mean ± sd | "
                  "steps, mean ± sd | per seed |", "|---|---|---|---|---|---|"]
        for m in multi:
            sp = m["across_seeds"]
            lines.append(f"| {m['label']} | {sp['seeds']} | {format_spread(sp['success_rate'], True)} | "
                         f"{format_spread(sp['success_rate_metal'], True)} | {format_spread(sp['mean_steps'])} | "
                         + ", ".join(f"seed {r['seed']}: {r['wins']}/{r['episodes']}" for r in m["seeds"]) + " |")
    views = [(m["label"], g) for m in result["methods"] for g in m["summary"].get("by_views", []) if g["episodes"]]
    if views:
        lines += ["", "Declared episodes by the number of views their belief fused:", "",
                  "| method | views | declared | success rate | material acc. |", "|---|---|---|---|---|"]
        lines += [f"| {label} | {g['views']} | {g['episodes']} | {_fmt(g['success_rate'], True)} | "
                  f"{_fmt(g['material_accuracy'], True)} |" for label, g in views]
    if result.get("notes"):
        lines += ["", "Notes:", ""] + [f"- {n}" for n in result["notes"]]
    d = result.get("diagnostics", {})
    if d:
        lines += ["", "Diagnostics (test sites):", ""] + [f"- {k}: {v}" for k, v in d.items()]
    return "\n".join(lines) + "\n"


def _diagnostics(methods: dict, run_dir: Path) -> dict:
    out: dict[str, Any] = {}
    raster = methods.get("raster")
    if raster:
        rows = raster["episodes"]
        crossing = sum(r["lines_crossing"] for r in rows)
        hits = sum(r["lines_apex_hit"] for r in rows)
        out["raster lines crossing the pipe"] = f"{crossing} of {sum(r['lines'] for r in rows)}"
        out["raster lines whose B-scan (some processed window of it) has the true apex inside a detected RoI, "
            "among lines crossing the pipe"] = f"{hits / crossing:.1%}" if crossing else "n/a"
        out["raster: declared line crosses the pipe"] = f"{sum(r['declared_line_crosses'] for r in rows)} of {len(rows)}"
        out["raster: material right on the declared line"] = (
            f"{sum(bool(r['material_correct']) for r in rows)} of {len(rows)}")
    for key, res in methods.items():
        rows = res["episodes"]
        declared = [r for r in rows if r["declared"]]
        if key == "raster" or not declared:
            continue
        out[f"{key}: declared {len(declared)}, material right {sum(bool(r['material_correct']) for r in declared)}, "
            f"successes {sum(r['success'] for r in rows)}"] = ", ".join(
            f"{k} {v}" for k, v in res["summary"]["truncation_reasons"].items()) or "no truncations"
    metrics = RunLayout(run_dir).classifier / METRICS
    if metrics.exists():
        try:
            m = json.loads(metrics.read_text())
            out["classifier accuracy (train-classifier metrics.json, B-scan crops)"] = (
                f"{m.get('accuracy', float('nan')):.1%} on {m.get('evaluated_split')}")
        except (OSError, ValueError, TypeError):
            pass
    roi = RunLayout(run_dir).roi / METRICS
    if roi.exists():
        try:
            m = json.loads(roi.read_text())
            out["detector hit rate (build-roi metrics.json, simulated B-scans)"] = f"{m['overall']['hit_rate']:.1%}"
        except (OSError, ValueError, KeyError, TypeError):
            pass
    return out


#: the methods in the order their evaluations are handed to worker processes: the longest first
#: (SB3's per-step predict and the raster's 82-step surveys), so that 2 workers finish together
EVALUATION_ORDER = ("sb3", "raster", "qlearning", "dqn", "heuristic", "random")


def _evaluate_method(cfg: PipelineConfig, run_dir: str, method: str, reward: str, epsilon: str) -> dict:
    """One method's :func:`evaluate_policy` on the test sites, with its own env and perception
    (runs in a worker process, one torch thread)."""
    import torch

    from pipelines.stages.upstream import load_perception

    torch.set_num_threads(1)
    perception = load_perception(run_dir, calibrated=cfg.survey.calibrated_perception)
    env = make_env(cfg, run_dir, "test", reward, perception=perception)
    policy = method_policy(method, cfg, run_dir, env, reward, epsilon)
    return evaluate_policy(env, policy, cfg.agent.eval_episodes, seed=cfg.agent.eval_seed, name=method)


def evaluate_methods(cfg: PipelineConfig, run_dir: str | Path, methods: list[str], env, reward: str, epsilon: str,
                     workers: int = 1, log: Callable[[str], None] | None = None,
                     scheduler: Scheduler | None = None) -> dict[str, dict]:
    """:func:`evaluate_policy` of every method (same episodes, same reset seeds) on the test sites.
    ``workers`` = 1: on ``env``, one method after the other. ``workers`` > 1: in that many spawned
    processes, each building the env :func:`run_comparison` builds (``make_env(cfg, run_dir,
    "test", reward)`` with the run's perception), so ``env`` must be that env; the episodes are the
    same as on one process, since every episode resets with its own seed. The processes are
    ``scheduler``'s when given (the run's), else a scheduler's of this call. Returns {method:
    result}, in the order of ``methods``."""
    say = log or (lambda msg: None)
    a = cfg.agent
    n = max(1, min(int(workers), len(methods)))
    results: dict[str, dict] = {}
    if n == 1:
        for key in methods:
            say(f"evaluating {METHOD_LABELS[key]} on {len(env.sites)} sites, {a.eval_episodes} episodes")
            results[key] = evaluate_policy(env, method_policy(key, cfg, run_dir, env, reward, epsilon),
                                           a.eval_episodes, seed=a.eval_seed, name=key, log=say)
        return results
    from concurrent.futures import as_completed

    order = sorted(methods, key=lambda k: EVALUATION_ORDER.index(k) if k in EVALUATION_ORDER else len(EVALUATION_ORDER))
    say(f"evaluating {len(methods)} methods on {len(env.sites)} sites, {a.eval_episodes} episodes each, "
        f"on {n} processes")
    tasks = [Task(f"compare:{key}", _evaluate_method, (cfg, str(run_dir), key, reward, epsilon)) for key in order]
    with (nullcontext(scheduler) if scheduler is not None else Scheduler(n)) as pool:
        futures = dict(zip(pool.submit(tasks), order))
        for fut in as_completed(futures):
            key = futures[fut]
            results[key] = res = fut.result()
            say(f"{METHOD_LABELS[key]}: success {res['summary']['wins']}/{a.eval_episodes} "
                f"({res['seconds']:.0f} s)")
    return {key: results[key] for key in methods}


def run_comparison(cfg: PipelineConfig, run_dir: str | Path, reward: str = "gain", epsilon: str = "decay",
                   force: bool = False, log: Callable[[str], None] | None = None,
                   methods: tuple[str, ...] = ("dqn", "sb3", "qlearning", "random", "heuristic", "raster"),
                   workers: int | None = None, scheduler: Scheduler | None = None) -> dict:
    """Train what is missing and compare the methods on the held-out test sites (module doc),
    evaluating them on ``workers`` processes (default ``evaluate.workers``). Returns the
    comparison dict that is written to ``agent/comparison.json``."""
    run_dir = Path(run_dir)
    say = log or (lambda msg: None)
    inputs = upstream_inputs(run_dir)
    notes: list[str] = []
    trained, peer_cfgs = _train_learned(cfg, run_dir, methods, reward, epsilon, force, say, notes)

    from pipelines.stages.upstream import load_perception

    perception = load_perception(run_dir, calibrated=cfg.survey.calibrated_perception)
    env = make_env(cfg, run_dir, "test", reward, perception=perception)
    split = test_split_name(run_dir)
    if split != "test":
        notes.append(f"the dataset has no test split: test sites come from the '{split}' split")
    a = cfg.agent
    keys = [p for p in LEARNED_METHODS if p in trained] + [m for m in BASELINE_METHODS if m in methods]
    results = evaluate_methods(cfg, run_dir, keys, env, reward, epsilon,
                               workers=cfg.evaluate.workers if workers is None else workers, log=say,
                               scheduler=scheduler)
    seeds = {p: [{"seed": a.seed, **seed_row(results[p]["summary"])}] for p in trained}
    for seed in extra_seeds(cfg):
        for p in trained:
            scfg = seed_config(peer_cfgs[p], seed)
            sdir = run_dir / seed_stage_dir(p, reward, epsilon, seed)
            run_train_agent(scfg, run_dir, p, reward, epsilon, force=force, log=say, stage_dir=sdir)
            say(f"evaluating {METHOD_LABELS[p]}, training seed {seed}, on {len(env.sites)} {split} sites")
            res = evaluate_policy(env, load_policy(sdir, env, scfg), a.eval_episodes, seed=a.eval_seed,
                                  name=f"{p}-seed{seed}")
            seeds[p].append({"seed": seed, **seed_row(res["summary"])})
    notes.append(f"the raster runs lines {a.raster_spacing} m apart at the middle frequency and the fast speed, "
                 "processed offline ("
                 + (f"windows of {a.raster_window} traces at half-window strides" if a.raster_window > 0
                    else "whole-line B-scans")
                 + "); its battery may exceed the agent's capacity")
    notes.append("the learned policies act greedily (epsilon 0); training used the same env-step budget "
                 f"({a.total_steps} steps) for every learned method")
    result = {"run": run_dir.name, "test_split": split, "test_sites": len(env.sites),
              "eval_episodes": a.eval_episodes, "eval_seed": a.eval_seed, "reward": reward, "epsilon": epsilon,
              "inputs": inputs, "config": {"survey": config_dict(cfg.survey), "agent": config_dict(cfg.agent)},
              "methods": _method_entries(results, trained, seeds), "notes": notes,
              "diagnostics": _diagnostics(results, run_dir), "episodes": {k: r["episodes"] for k, r in results.items()}}
    _write_comparison(run_dir / AGENT_DIR, result, results, say)
    return result


def _train_learned(cfg: PipelineConfig, run_dir: Path, methods: tuple[str, ...], reward: str, epsilon: str,
                   force: bool, say, notes: list[str]) -> tuple[dict[str, dict], dict[str, PipelineConfig]]:
    """Train (or find current) each learned method of ``methods``, DQN first; with an episode
    budget the others get the env steps DQN took. Returns (method -> the train-agent stage's
    summary, method -> the config it was trained with); a missing SB3 is noted in ``notes``."""
    trained: dict[str, dict] = {}
    peer_cfgs: dict[str, PipelineConfig] = {}
    cfg_peers = cfg
    for p in ("dqn", "qlearning", "sb3"):
        if p not in methods:
            continue
        if p == "sb3" and not sb3_available():
            notes.append(f"SB3 DQN skipped: {SB3_MISSING}")
            continue
        peer_cfgs[p] = cfg_peers
        trained[p] = run_train_agent(cfg_peers, run_dir, p, reward, epsilon, force=force, log=say)
        if p == "dqn" and cfg.agent.total_episodes:
            # an episode budget: the peers get exactly the env steps our DQN took
            cfg_peers = replace(cfg, agent=replace(cfg.agent, total_steps=int(trained["dqn"]["steps"]),
                                                   total_episodes=0))
    return trained, peer_cfgs


def _method_entries(results: dict, trained: dict[str, dict], seeds: dict[str, list[dict]]) -> list[dict]:
    """The comparison's "methods" list: per evaluated method its summary and evaluation time,
    and for a learned one its training budget, time and per-seed rows."""
    methods_out = []
    for key, res in results.items():
        entry = {"key": key, "label": METHOD_LABELS[key], "summary": res["summary"],
                 "eval_seconds": res["seconds"]}
        if key in trained:
            entry["training_steps"] = trained[key].get("steps")
            entry["training_episodes"] = trained[key].get("episodes")
            entry["training_seconds"] = trained[key].get("timings", {}).get("train_s")
            entry["seeds"] = seeds[key]
            entry["across_seeds"] = seed_spread(seeds[key])
        methods_out.append(entry)
    return methods_out


def _write_comparison(out_dir: Path, result: dict, results: dict, say) -> None:
    """comparison.json, comparison.md and the per-episode CSV into ``out_dir``, atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    save_json(out_dir / COMPARISON_JSON, result)
    md = comparison_markdown(result)
    tmp = out_dir / f".{COMPARISON_MD}.part"
    tmp.write_text(md)
    os.replace(tmp, out_dir / COMPARISON_MD)
    _write_rows(out_dir / COMPARISON_CSV, results)
    say(f"wrote {out_dir / COMPARISON_JSON} and {COMPARISON_MD}")


def _write_rows(path: Path, results: dict) -> None:
    tmp = path.with_name(f".{path.name}.part")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["method", *ROW_FIELDS], extrasaction="ignore")
        w.writeheader()
        for key, res in results.items():
            for r in res["episodes"]:
                w.writerow({"method": key, **r})
    os.replace(tmp, path)
