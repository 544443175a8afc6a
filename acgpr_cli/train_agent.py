"""``acgpr train-agent``: the train-agent stage, every training run the report needs (as in ``acgpr run``);
``--policy``: one run on the train sites -> data/<run>/agent/<policy>-<reward>-<epsilon>;
``--compare``: the headline comparison on the test sites -> data/<run>/agent/comparison.{json,md}."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from pipelines.stages.comparison import run_comparison
from pipelines.layout import COMPARISON_MD, RunLayout
from pipelines.stages import StageContext, stage
from pipelines.agents.run_config import EPSILONS, POLICIES, REWARDS
from pipelines.config import ConfigError, resolve_config

from . import options
from .errors import user_errors


def _choice(kind: str, value: str, known: tuple[str, ...]) -> str:
    if value not in known:
        raise ConfigError(f"unknown {kind} '{value}' (known: {', '.join(known)})")
    return value


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


@user_errors
def train_agent(
    preset: str = options.PRESET,
    run: Optional[str] = typer.Option(None, help="Run name: reads DATA_DIR/RUN/{scenes,roi,classifier}, writes "
                                                 "DATA_DIR/RUN/agent (default: the preset name)."),
    data_dir: Path = options.DATA_DIR,
    policy: Optional[str] = typer.Option(None, help=f"Train this one policy: {', '.join(POLICIES)} (default: every "
                                                     "training run the report needs, as acgpr run does)."),
    reward: Optional[str] = typer.Option(None, help=f"Reward: {', '.join(REWARDS)} (default: the [survey] "
                                                    "section's reward, gain in every preset)."),
    epsilon: str = typer.Option("decay", help=f"Exploration of the --policy run: {', '.join(EPSILONS)}."),
    config: List[Path] = options.CONFIG,
    set_: List[str] = options.SET,
    force: bool = typer.Option(False, "--force", help="Retrain from scratch even when the stage is current."),
    resume: bool = typer.Option(True, "--resume/--no-resume", help="Continue from the checkpoint if there is one."),
    compare: bool = typer.Option(False, "--compare", help="Then compare DQN, SB3, Q-learning, random, heuristic and "
                                                          "the raster survey on the test sites."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Print progress."),
) -> None:
    """Train the survey agents (DQN of the paper's Algorithm 1, tabular Q-learning, SB3's DQN, random)."""
    if policy is not None:
        _choice("policy", policy, POLICIES)
        _choice("epsilon policy", epsilon, EPSILONS)
    cfg = resolve_config(preset, config, set_)
    if reward is not None:
        _choice("reward", reward, REWARDS)
    run_dir = data_dir / (run or preset)
    log = (lambda msg: typer.echo(msg, err=True)) if progress else (lambda msg: None)
    ctx = StageContext(RunLayout(run_dir), force=force, workers=cfg.evaluate.workers, log=log)
    summary = stage("train-agent").run(cfg, ctx, policy=policy, reward=reward, epsilon=epsilon, resume=resume)
    for s in summary.result if policy is None else [summary.result]:  # one dict per training run
        seconds = s["timings"].get("train_s", 0) if "timings" in s else s.get("train_s") or 0
        state = "skipped (current)" if s["skipped"] else f"trained in {seconds:.1f} s"
        typer.echo(f"train-agent: {s['stage_dir']} {state}: {s.get('steps')} steps, {s.get('episodes')} episodes")
    reward = reward or cfg.survey.reward
    if compare:
        r = run_comparison(cfg, run_dir, reward, epsilon, log=log)
        typer.echo(f"comparison on {r['test_sites']} {r['test_split']} sites, {r['eval_episodes']} episodes each:")
        for m in r["methods"]:
            sm = m["summary"]
            typer.echo(f"  {m['label']:<32} success {_pct(sm['success_rate']):>8}  material {_pct(sm['material_accuracy']):>8}"
                       f"  steps {sm['mean_steps']:6.1f}  distance {sm['mean_distance_m']:6.2f} m"
                       f"  traces {sm['mean_traces']:6.0f}  battery {_pct(sm['mean_battery_used']):>8}")
        typer.echo(f"  wrote {RunLayout(run_dir).agent / COMPARISON_MD}")
