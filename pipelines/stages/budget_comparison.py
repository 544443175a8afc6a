"""The budgeted comparison of the evaluate stage: success against a step budget on the run's
test sites, every method with the run's perceptor and judge (docs/design.md section 9; issue #30).

``run_budget_comparison(cfg, run_dir)`` returns the ``budgets`` entry of the report's
``metrics.json`` (:func:`pipelines.evaluate.budgets.compare_methods`'s dict plus what was run).

- Episodes: the headline's (``agent.eval_episodes`` on the test sites, episode i on site
  i mod n_sites reset with ``agent.eval_seed + i``), the env of the headline (the run's
  ``[survey]`` section and reward, its limits: battery, steps, traces, area).
- Budgets: ``evaluate.budgets``, fractions of the raster's full-survey steps on a site
  (:func:`~pipelines.evaluate.budgets.raster_full_steps`, at ``agent.raster_spacing``).
- Offline: the cut raster (:class:`~pipelines.agents.surveyors.CutRaster`, the headline
  raster's spacing and windows) at each single frequency and cycling, one run per budget. Its
  survey does not depend on the reset seed (its start, heading and frequency are fixed), so it
  runs once per site and budget and each episode takes its site's outcome; every budget's run
  shares one memo of percepts (a prefix of a line is perceived once). The oracle: some window
  the middle-frequency cut raster recorded within the budget would win a declaration.
- Online, budget-blind (they never read a budget): the SPRT raster, coarse-to-fine, the
  greedy information-gain surveyor, the sweep heuristic, random and the trained DQN (trained
  without the budget in its observation): one unbudgeted episode each, scored under every
  budget by :func:`~pipelines.evaluate.budgets.outcomes_from_record` (what the env's budget
  would have declared at step n).
- Online, told its budget: the budget-aware DQN (``evaluate.budget_agent``; trained with a budget
  drawn per episode from the same budgets, the remaining fraction in its observation): one
  episode per budget, the env's ``step_budget`` reset option (when the budget runs out the env
  declares what the judge holds then). It is the comparison's subject when trained; the
  headline DQN is then one more budget-blind row.
- The info-gain surveyor's sensor model: the per-frequency confusion of the run's perceptor
  (calibrated detector + classifier, the env's) on the val split's B-scans, whole survey
  lines (the run stores no per-frequency val confusion: the classifier's predictions.csv is
  on the evaluated split, the test split when there is one, whose scenes are scored here).
"""

from __future__ import annotations

import copy
import hashlib
import time
from pathlib import Path
from typing import Callable

import numpy as np

from pipelines.config import PipelineConfig
from pipelines.stages.scheduler import Scheduler, Task, run_tasks

__all__ = ["run_budget_comparison", "val_confusion", "memo_perception", "BUDGET_METHODS", "BUDGET_LABELS"]

#: the online, budget-blind methods (one unbudgeted episode each, scored under every budget), in
#: the order their tasks are queued: the longest first (the cut rasters go between)
ONLINE = ("info_gain", "heuristic", "sprt_raster", "coarse_to_fine", "dqn", "random")
#: every method of the comparison in the report's order (cut_raster_f<k>: one per frequency)
BUDGET_METHODS = ("dqn_budget", "dqn", "cut_raster", "cut_raster_cycle", "sprt_raster", "coarse_to_fine",
                  "info_gain", "heuristic", "random", "oracle")
BUDGET_LABELS = {
    "dqn_budget": "AC-GPR DQN told its budget (ours)",
    "dqn": "AC-GPR DQN (ours; scored from its unbudgeted episode)", "cut_raster_cycle": "cut raster, cycling frequencies",
    "sprt_raster": "SPRT raster (A = 19)", "coarse_to_fine": "coarse-to-fine", "info_gain": "info-gain surveyor",
    "heuristic": "sweep heuristic", "random": "random", "oracle": "oracle: best window of the cut raster",
}


def memo_perception(perception):
    """A copy of ``perception`` whose ``perceive`` remembers its answers by the B-scan's bytes
    (the perceptor is deterministic: a remembered percept is the one it would compute)."""
    memo: dict = {}
    inner = perception.perceive

    def perceive(bscan, dt):
        b = np.ascontiguousarray(bscan)
        key = (b.shape, str(b.dtype), float(dt), hashlib.blake2b(b.tobytes(), digest_size=16).digest())
        if key not in memo:
            memo[key] = inner(bscan, dt)
        return memo[key]

    p = copy.copy(perception)
    p.perceive = perceive
    return p


def val_confusion(run_dir: Path, perception, frequencies, prior_count: float = 1.0) -> tuple[np.ndarray, dict]:
    """(the (F, K, K) per-frequency confusion of ``perception`` on the val split's B-scans,
    with ``prior_count`` Laplace pseudo-counts per cell; a note of what it was made of). The
    classified B-scans count (a detected RoI); the rows of a frequency without any are
    the prior's (uniform). Where the test sites come from val (a dataset without a test
    split) or val is empty, the train split's B-scans stand in (never the scored scenes)."""
    from pipelines.agents.surveyors import confusion_by_frequency
    from pipelines.generate.dataset import Dataset
    from pipelines.stages.train_agent import test_split_name

    ds = Dataset(run_dir)
    split = "val" if test_split_name(run_dir) != "val" and ds.count("val") > 0 else "train"
    f, truth, probs = [], [], []
    total = 0
    for rec in ds.records(split):
        total += 1
        p = perception.perceive(rec.bscan, rec.dt)
        if p.classified:
            f.append(rec.frequency)
            truth.append(rec.scene["material"])
            probs.append(p.probabilities)
    K = perception.n_classes
    C = confusion_by_frequency(np.array(f, dtype=np.float64), truth, np.array(probs).reshape(len(f), K),
                               frequencies, perception.classes, prior_count)
    diag = [float(np.mean(np.diag(C[i]))) for i in range(C.shape[0])]
    return C, {"source": f"the run's perceptor on the {split} split's B-scans (whole survey lines)", "split": split,
               "bscans": total, "classified": len(f), "prior_count": prior_count,
               "mean_diagonal_per_frequency": diag}


def _env(cfg: PipelineConfig, run_dir: str, step_budget=None):
    import torch

    from pipelines.stages.train_agent import make_env
    from pipelines.stages.upstream import load_perception

    torch.set_num_threads(1)
    perception = load_perception(run_dir, calibrated=cfg.survey.calibrated_perception)
    return make_env(cfg, run_dir, "test", cfg.survey.reward, perception=perception, step_budget=step_budget)


def _episodes(cfg: PipelineConfig, n_sites: int) -> tuple[np.ndarray, np.ndarray]:
    n = int(cfg.agent.eval_episodes)
    return (np.arange(n, dtype=np.int64) % n_sites, cfg.agent.eval_seed + np.arange(n, dtype=np.int64))


def _cut_task(cfg: PipelineConfig, run_dir: str, freq: int | None, cycle: bool, budgets: list[int],
              oracle: bool) -> dict:
    """The cut raster at ``freq`` (``cycle``) under each of ``budgets`` on each test site:
    ``{"success" (sites, budgets), "oracle" (sites, budgets) or None, "seconds"}``."""
    from pipelines.agents.surveyors import CutRaster

    t, cpu = time.perf_counter(), time.process_time()
    env = _env(cfg, run_dir)
    a = cfg.agent
    policy = CutRaster(spacing=a.raster_spacing, window=a.raster_window, freq=freq, cycle=cycle)
    S = len(env.sites)
    ok = np.zeros((S, len(budgets)), dtype=bool)
    other = np.zeros((S, len(budgets)), dtype=bool)
    orc = np.zeros((S, len(budgets)), dtype=bool)
    second = _second_judge(env)
    for s in range(S):
        per = env.perception
        env.perception = memo_perception(per)  # one memo per site: the budgets' surveys are prefixes
        try:
            for j in sorted(range(len(budgets)), key=lambda j: -budgets[j]):  # longest first
                row = policy.with_budget(int(budgets[j])).run_episode(env, site=s, seed=a.eval_seed + s)
                ok[s, j], orc[s, j] = bool(row["success"]), bool(row["oracle_success"])
                other[s, j] = bool(row[f"success_{second}"])
        finally:
            env.perception = per
    return {"success": ok, "success_second": other, "oracle": orc if oracle else None,
            "seconds": time.perf_counter() - t, "cpu_s": time.process_time() - cpu}


def _second_judge(env) -> str:
    """The judge of the comparison's second column: the fused belief's when the env's own is
    the last window's, else the last window's."""
    return "window" if env.config.evidence else "belief"


def _online_policy(method: str, cfg: PipelineConfig, run_dir: str, env, confusion):
    from pipelines.agents.surveyors import CoarseToFine, InfoGainSurveyor, SprtRaster
    from pipelines.stages.agent_trainings import HEADLINE_EPSILON
    from pipelines.stages.upstream import method_policy

    a = cfg.agent
    if method == "sprt_raster":
        return SprtRaster(spacing=a.raster_spacing)
    if method == "coarse_to_fine":
        return CoarseToFine(coarse_spacing=2 * a.raster_spacing)
    if method == "info_gain":
        return InfoGainSurveyor(confusion)
    return method_policy(method, cfg, run_dir, env, cfg.survey.reward, HEADLINE_EPSILON)


def _online_task(cfg: PipelineConfig, run_dir: str, method: str, budgets: list[int], confusion) -> dict:
    """``method``'s unbudgeted episodes on the headline's episodes, scored under each budget:
    ``{"success" (episodes, budgets), "full_success" (episodes,), "steps", "truncations", "seconds"}``."""
    from pipelines.evaluate.budgets import record_episode, success_matrix

    t, cpu = time.perf_counter(), time.process_time()
    env = _env(cfg, run_dir)
    policy = _online_policy(method, cfg, run_dir, env, confusion)
    sites, seeds = _episodes(cfg, len(env.sites))
    records = [record_episode(env, policy, int(s), int(sd)) for s, sd in zip(sites, seeds)]
    reasons: dict[str, int] = {}
    for r in records:
        if r["truncated"]:
            reasons[str(r["truncation_reason"])] = reasons.get(str(r["truncation_reason"]), 0) + 1
    return {"success": success_matrix(records, budgets),
            "success_second": success_matrix(records, budgets, _second_judge(env)),
            "full_success": np.array([r["success"] for r in records]),
            "steps": float(np.mean([r["steps"] for r in records])), "truncations": reasons,
            "seconds": time.perf_counter() - t, "cpu_s": time.process_time() - cpu}


def _budgeted_task(cfg: PipelineConfig, run_dir: str, budgets: list[int]) -> dict:
    """The budget-aware DQN once per budget on the headline's episodes (the ``step_budget`` reset
    option): ``{"success" (episodes, budgets), "steps" (mean per budget), "seconds"}``."""
    from pipelines.agents.policies import load_policy
    from pipelines.evaluate.budgets import record_episode
    from pipelines.stages.agent_trainings import budget_agent_dir

    t, cpu = time.perf_counter(), time.process_time()
    env = _env(cfg, run_dir, step_budget=tuple(budgets))
    policy = load_policy(Path(run_dir) / budget_agent_dir(cfg.survey.reward), env, cfg)
    sites, seeds = _episodes(cfg, len(env.sites))
    ok = np.zeros((len(sites), len(budgets)), dtype=bool)
    other = np.zeros((len(sites), len(budgets)), dtype=bool)
    steps = np.zeros(len(budgets))
    second = _second_judge(env)
    for j, n in enumerate(budgets):
        for i, (s, sd) in enumerate(zip(sites, seeds)):
            r = record_episode(env, policy, int(s), int(sd), {"step_budget": int(n)})
            ok[i, j], other[i, j] = bool(r["success"]), bool(r[f"success_{second}"])
            steps[j] += r["steps"] / len(sites)
    return {"success": ok, "success_second": other, "steps": steps.tolist(), "seconds": time.perf_counter() - t,
            "cpu_s": time.process_time() - cpu}


def _matrices(by: dict, cut_keys: list[str], sites: np.ndarray, key: str) -> dict:
    """Each method's success matrix (episodes, budgets) of the tasks' results ``by`` (method ->
    result), judged by the env's judge (``key`` "success") or the second one ("success_second");
    the cut rasters' per-site rows spread to the episodes; the oracle (some recorded window would
    win, the same under either judge) from the middle frequency's cut raster."""
    out = {m: r[key] for m, r in by.items() if m not in cut_keys}
    for m in cut_keys:
        out[m] = by[m][key][sites]
        if by[m]["oracle"] is not None:
            out["oracle"] = by[m]["oracle"][sites]
    return out


def run_budget_comparison(cfg: PipelineConfig, run_dir: str | Path, log: Callable[[str], None] | None = None,
                          scheduler: Scheduler | None = None, workers: int | None = None) -> dict:
    """The budgeted comparison (module doc) on ``workers`` processes (default
    ``evaluate.workers``; ``scheduler``'s when given)."""
    from pipelines.evaluate.budgets import compare_methods, comparison_budgets

    say = log or (lambda msg: None)
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    e = cfg.evaluate
    fractions = tuple(float(f) for f in e.budgets)
    env = _env(cfg, str(run_dir))
    full, budgets = comparison_budgets(cfg, env)
    F = env.n_frequencies
    sites, _ = _episodes(cfg, len(env.sites))
    t = time.perf_counter()
    confusion, confusion_note = val_confusion(run_dir, env.perception, env.sites[0].frequencies)
    confusion_note["seconds"] = time.perf_counter() - t
    say(f"budgeted comparison: budgets {budgets} steps (of the raster's {full}), {len(sites)} episodes on "
        f"{len(env.sites)} test sites")
    mid = F // 2
    cut = [(f"cut_raster_f{k}", k, False) for k in range(F)] + [("cut_raster_cycle", mid, True)]
    tasks = [Task(f"budget:{m}", _online_task, (cfg, str(run_dir), m, budgets, confusion)) for m in ONLINE[:4]]
    tasks += [Task(f"budget:{key}", _cut_task, (cfg, str(run_dir), k, cyc, budgets, k == mid and not cyc))
              for key, k, cyc in cut]
    tasks += [Task(f"budget:{m}", _online_task, (cfg, str(run_dir), m, budgets, confusion)) for m in ONLINE[4:]]
    budget_agent = bool(e.budget_agent)
    if budget_agent:
        tasks.insert(0, Task("budget:dqn_budget", _budgeted_task, (cfg, str(run_dir), budgets)))
    n = max(1, int(e.workers if workers is None else workers))
    results = run_tasks(tasks, min(n, len(tasks)), scheduler)
    by = {t.key.split(":", 1)[1]: r for t, r in zip(tasks, results)}
    seconds, extra = {m: r["seconds"] for m, r in by.items()}, {}
    cpu = sum(r["cpu_s"] for r in results)
    for m in ONLINE:
        extra[m] = {"mean_steps_unbudgeted": by[m]["steps"], "truncations_unbudgeted": by[m]["truncations"],
                    "success_unbudgeted": float(np.mean(by[m]["full_success"]))}
    if budget_agent:
        extra["dqn_budget"] = {"mean_steps_per_budget": by["dqn_budget"]["steps"]}
    matrices = _matrices(by, [key for key, _, _ in cut], sites, "success")
    freq_mhz = [float(v) / 1e6 for v in env.sites[0].frequencies]
    labels = {**BUDGET_LABELS, **{f"cut_raster_f{k}": f"cut raster, {freq_mhz[k]:g} MHz" for k in range(F)}}
    order = (["dqn_budget"] if budget_agent else []) + ["dqn"] + [f"cut_raster_f{k}" for k in range(F)] + \
        [m for m in BUDGET_METHODS[3:]]
    reference = f"cut_raster_f{mid}"
    subject = "dqn_budget" if budget_agent else "dqn"
    out = compare_methods({m: matrices[m] for m in order}, sites, fractions, reference=reference, subject=subject,
                          exclude=("oracle",), n_boot=e.budget_bootstrap, seed=e.seed)
    second = _matrices(by, [key for key, _, _ in cut], sites, "success_second")
    out["second_judge"] = {"judge": "fused belief" if _second_judge(env) == "belief" else "last window",
                           **compare_methods({m: second[m] for m in order}, sites, fractions, reference=reference,
                                             subject=subject, exclude=("oracle",), n_boot=e.budget_bootstrap,
                                             seed=e.seed)}
    for m, d in out["methods"].items():
        d["label"] = labels[m]
        d["seconds"] = seconds.get(m, seconds.get(reference) if m == "oracle" else None)
        d.update(extra.get(m, {}))
    out.update({"budgets": budgets, "raster_full_steps": full, "frequencies_mhz": freq_mhz,
                "test_sites": len(env.sites), "reference_label": labels[reference],
                "info_gain_sensor_model": confusion_note, "judge": "fused belief" if env.config.evidence else "last window",
                "seconds": time.perf_counter() - t0, "task_cpu_s": cpu, "processes": min(n, len(tasks))})
    say(f"budgeted comparison done ({out['seconds']:.0f} s)")
    return out
