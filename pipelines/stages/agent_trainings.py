"""Every training run the report needs, run (or found cached) by the train-agent stage.

- the headline runs: AC-GPR's DQN, tabular Q-learning and stable-baselines3's DQN (when
  installed), reward ``gain``, epsilon ``decay``, ``agent.total_steps`` each, in
  ``agent/<policy>-gain-decay/``; with ``evaluate.headline_seeds`` > 1 the same runs again
  with agent seeds ``agent.seed + 1``, ... in ``agent/seeds/<policy>-gain-decay-seed<k>/``;
- with ``evaluate.budget_agent`` and ``evaluate.budgets``: the headline DQN again, each episode
  with a step budget drawn from the budgets and the remaining fraction in its observation, in
  ``agent/budget/dqn-gain-decay/`` (the budgeted comparison's subject, issue #30);
- the convergence grid of Fig. 10 / Table IV: the DQN under each epsilon policy of
  ``evaluate.convergence_epsilons`` and Q-learning (epsilon decay), each with each reward of
  ``evaluate.convergence_rewards``, ``evaluate.convergence_steps`` env steps each, in
  ``agent/convergence/<policy>-<reward>-<epsilon>/``.

Runs are independent given the upstream artefacts, so they are tasks of the run's
:class:`~pipelines.stages.scheduler.Scheduler` (each torch run keeps ``agent.threads``
threads). Each is the ordinary train-agent run: cached by its manifest, resumable from its
checkpoint. In ``acgpr run`` the evaluate stage's sweep datasets wait behind them in the same
queue: they need no trained agent, and they fill the core the shorter trainings leave idle
while the longest one runs (docs/design.md section 2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

from pipelines.layout import CONVERGENCE_DIR
from pipelines.agents.run_config import extra_seeds, seed_config, seed_stage_dir
from pipelines.config import ConfigError, PipelineConfig

from pipelines.stages.scheduler import Scheduler, Task, run_tasks

__all__ = ["TrainJob", "training_jobs", "run_training", "run_job", "HEADLINE_EPSILON", "BUDGET_AGENT_DIR",
           "budget_agent_dir", "TRAINING_PRIORITY"]

#: The trainings go ahead of the sweep datasets in a shared scheduler (their results are needed first).
TRAINING_PRIORITY = 0

HEADLINE_EPSILON = "decay"  # the headline runs' reward is the [survey] section's ``reward``
#: where the budget-aware DQN trains (relative to the run directory)
BUDGET_AGENT_DIR = "agent/budget"


def budget_agent_dir(reward: str) -> str:
    """The budget-aware DQN's stage directory, relative to the run directory."""
    return f"{BUDGET_AGENT_DIR}/dqn-{reward}-{HEADLINE_EPSILON}"


@dataclass(frozen=True)
class TrainJob:
    """One training run: ``policy`` with ``reward`` and ``epsilon`` for ``steps`` env steps
    (0 = the agent config's own budget) into ``stage_dir`` (relative to the run directory),
    with agent seed ``seed`` (None = the agent config's own)."""

    policy: str
    reward: str
    epsilon: str
    steps: int
    stage_dir: str
    group: str  # "headline", "seed", "budget" or "convergence"
    seed: int | None = None

    @property
    def budgeted(self) -> bool:
        """Whether the job trains with drawn step budgets (the "budget" group)."""
        return self.group == "budget"

    @property
    def label(self) -> str:
        return f"{self.policy}-{self.reward}-{self.epsilon}"


def training_jobs(cfg: PipelineConfig, include_sb3: bool = True) -> list[TrainJob]:
    """The headline runs, then the convergence grid (module doc), longest first within each."""
    from pipelines.agents.run_config import EPSILONS, REWARDS

    e = cfg.evaluate
    for r in e.convergence_rewards:
        if r not in REWARDS:
            raise ConfigError(f"evaluate.convergence_rewards: unknown reward '{r}' (known: {', '.join(REWARDS)})")
    for eps in e.convergence_epsilons:
        if eps not in EPSILONS:
            raise ConfigError(f"evaluate.convergence_epsilons: unknown epsilon policy '{eps}' "
                              f"(known: {', '.join(EPSILONS)})")
    if e.convergence_rewards and e.convergence_steps < 1:
        raise ConfigError(f"evaluate.convergence_steps must be at least 1 (got {e.convergence_steps})")
    peers = ["dqn", "sb3", "qlearning"] if include_sb3 else ["dqn", "qlearning"]
    reward = cfg.survey.reward
    jobs = [TrainJob(p, reward, HEADLINE_EPSILON, 0, f"agent/{p}-{reward}-{HEADLINE_EPSILON}", "headline")
            for p in peers]
    for seed in extra_seeds(cfg):
        jobs += [TrainJob(p, reward, HEADLINE_EPSILON, 0, seed_stage_dir(p, reward, HEADLINE_EPSILON, seed), "seed",
                          seed) for p in peers]
    if e.budget_agent and e.budgets:
        jobs.append(TrainJob("dqn", reward, HEADLINE_EPSILON, 0, budget_agent_dir(reward), "budget"))
    for eps in e.convergence_epsilons:
        for r in e.convergence_rewards:
            jobs.append(TrainJob("dqn", r, eps, e.convergence_steps, f"agent/{CONVERGENCE_DIR}/dqn-{r}-{eps}",
                                 "convergence"))
    for r in e.convergence_rewards:
        jobs.append(TrainJob("qlearning", r, "decay", e.convergence_steps,
                             f"agent/{CONVERGENCE_DIR}/qlearning-{r}-decay", "convergence"))
    return jobs


def job_config(cfg: PipelineConfig, job: TrainJob) -> PipelineConfig:
    """``cfg`` with the job's step budget. Convergence runs get steps only (no episode limit)
    and a per-step epsilon decay that reaches each algorithm's ``epsilon.end`` at half their
    budget, so a short run still ends exploiting (the headline runs keep the agent config's
    schedules)."""
    if job.seed is not None:
        cfg = seed_config(cfg, job.seed)
    if job.steps <= 0:
        return cfg
    a = cfg.agent
    half = max(1, int(job.steps) // 2)

    def short(schedule):
        ok = 0 < schedule.end < schedule.start
        decay = (schedule.end / schedule.start) ** (1.0 / half) if ok else schedule.decay
        return replace(schedule, decay=float(decay), unit="step")

    return replace(cfg, agent=replace(a, total_steps=int(job.steps), total_episodes=0,
                                      dqn=replace(a.dqn, epsilon=short(a.dqn.epsilon)),
                                      qlearning=replace(a.qlearning, epsilon=short(a.qlearning.epsilon))))


def _stage_state(cfg: PipelineConfig, run_dir: Path, job: TrainJob, inputs: dict[str, str]) -> str:
    """``cfg`` being the job's config (:func:`job_config`) and ``inputs`` the run's upstream
    artefacts (``upstream_inputs``): "current" when its stage directory holds a finished run of
    this config and inputs, "other" when it holds a finished run of
    another (its checkpoint is the end of a finished run, so the pipeline retrains instead of
    refusing it), "none" otherwise (an interrupted run, without a manifest, still resumes or is
    refused by train-agent)."""
    from pipelines.agents.run_config import stage_config
    from pipelines.artefacts import stage_is_current

    stage_dir = run_dir / job.stage_dir
    if not (stage_dir / "manifest.json").exists():
        return "none"
    fractions = tuple(cfg.evaluate.budgets) if job.budgeted else None
    current = stage_is_current(stage_dir, stage_config(cfg, job.policy, job.reward, job.epsilon, fractions), inputs)
    return "current" if current else "other"


def run_job(cfg: PipelineConfig, run_dir: str, job: TrainJob, force: bool) -> dict:
    """Train (or find current) one job; a finished run of another config is trained again."""
    from pipelines.stages.train_agent import run_train_agent, upstream_inputs

    t0 = time.perf_counter()
    jcfg = job_config(cfg, job)
    force = force or _stage_state(jcfg, Path(run_dir), job, upstream_inputs(run_dir)) == "other"
    s = run_train_agent(jcfg, run_dir, job.policy, job.reward, job.epsilon, force=force,
                        stage_dir=Path(run_dir) / job.stage_dir,
                        budget_fractions=tuple(cfg.evaluate.budgets) if job.budgeted else None)
    return {"job": job.label, "group": job.group, "stage_dir": job.stage_dir, "skipped": bool(s["skipped"]),
            "steps": s.get("steps"), "episodes": s.get("episodes"), "seconds": time.perf_counter() - t0,
            "train_s": s.get("timings", {}).get("train_s")}


def run_training(cfg: PipelineConfig, run_dir: str | Path, force: bool = False, workers: int | None = None,
                 log: Callable[[str], None] | None = None, scheduler: Scheduler | None = None) -> list[dict]:
    """Run every job of :func:`training_jobs` (cached ones are skipped by their manifests);
    one summary dict per job, in job order. The jobs left go to ``scheduler`` ahead of its other
    tasks (module doc), or to a scheduler of ``workers`` processes of their own (1: in this
    process)."""
    from pipelines.stages.train_agent import upstream_inputs
    from pipelines.agents.run_config import sb3_available

    run_dir = Path(run_dir)
    say = log or (lambda msg: None)
    inputs = upstream_inputs(run_dir)  # one clear error naming the missing upstream stage, before any process starts
    jobs = training_jobs(cfg, include_sb3=sb3_available())
    if not sb3_available():
        say("stable-baselines3 is not installed: the SB3 DQN peer is left out (pip install 'acgpr[sb3]')")
    n = max(1, int(workers if workers is not None else cfg.evaluate.workers))
    results: dict[str, dict] = {}
    for job in jobs:  # runs already current are read here, so a cached pipeline starts no process
        if not force and _stage_state(job_config(cfg, job), run_dir, job, inputs) == "current":
            results[job.stage_dir] = r = run_job(cfg, str(run_dir), job, False)
            say(_line(r))
    jobs_left = [j for j in jobs if j.stage_dir not in results]
    tasks = [Task(f"train:{j.stage_dir}", run_job, (cfg, str(run_dir), j, force), priority=TRAINING_PRIORITY)
             for j in jobs_left]
    if tasks:
        procs = scheduler.processes if scheduler is not None else min(n, len(tasks))
        say(f"train-agent: {len(tasks)} runs on {procs} process{'es' if procs > 1 else ''}")
    for job, r in zip(jobs_left, run_tasks(tasks, n, scheduler)):
        results[job.stage_dir] = r
        say(_line(r))
    return [results[j.stage_dir] for j in jobs]


def _line(r: dict) -> str:
    state = "current, skipped" if r["skipped"] else f"trained in {r['train_s'] or 0:.0f} s"
    return f"  {r['stage_dir']}: {state} ({r['steps']} steps, {r['episodes']} episodes)"
