"""The ``train-agent`` stage and the headline comparison (docs/design.md section 2, 8 and 9).

``run_train_agent(cfg, run_dir, policy, reward, epsilon)`` trains one survey policy on the
TRAIN sites (the dataset's train-split scenes under random pipe axes) and writes
``data/<run>/agent/<policy>-<reward>-<epsilon>/``:

- ``model.pt``: ``dqn``: the DQN checkpoint (both networks, config; load with
  ``DQNAgent.from_checkpoint``, ``torch.load(weights_only=True)``); ``sb3``: the SB3 policy's
  state_dict (tensors only, never SB3's pickled zip) next to ``sb3.json`` (its constructor
  arguments); ``qlearning``: ``q_table.npz`` instead (states, Q rows, discretiser);
  ``random``: nothing to save;
- ``episodes.csv``: one row per training episode (episode, step, return, length, success,
  declared, distance, traces, battery (used, fraction of capacity), epsilon, loss, ...);
- ``learning_curve.png``: return and success rate versus env steps (the paper's Fig. 10);
- ``checkpoints/``: the resumable state (DQN: ``last.pt``; SB3: ``sb3_last.pt``;
  Q-learning: ``q_last.npz``) and ``stage.json``, the config the checkpoint belongs to. An
  interrupted run resumes from it (``resume=True``) with its step and episode counters; a
  checkpoint made with another config is refused (ArtefactError naming the fields) unless
  ``force``; one made with the same config on other upstream artefacts (a redone generate,
  build-roi or train-classifier) cannot continue and is discarded, with a message. The
  replay memories are not checkpointed: after a resume learning waits until the memory again
  holds ``learning_starts`` transitions (ours; SB3 trains on what it has);
- ``manifest.json``: the config, the inputs (sha256 of the dataset manifest, roi.json and the
  classifier's model.pt), the outputs, timings and counts. A current manifest skips the stage.

Budget: ``agent.total_steps`` env steps for every policy (and ``agent.total_episodes`` if set),
so that SB3's DQN, Q-learning and random get exactly the env steps ours gets.

``run_comparison(cfg, run_dir)`` trains what is missing (AC-GPR DQN, Q-learning, SB3's DQN;
each skipped when current) and evaluates, on the held-out TEST sites (the test split's scenes;
val when there is none), the trained AC-GPR DQN, SB3's DQN (skipped with a note when
stable-baselines3 is not installed), tabular Q-learning, random, the sweep heuristic and the
conventional raster survey; it writes ``agent/comparison.json`` (summaries, per-episode rows,
diagnostics, notes), ``agent/comparison.md`` (the table) and ``agent/comparison_episodes.csv``.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Callable


from pipelines.artefacts import (ArtefactError, read_stage_manifest, save_json, sha256_of,
                                 stage_is_current, write_stage_manifest)
from pipelines.config import PipelineConfig
from pipelines.generate.dataset import with_dataset_config

from pipelines.agents.run_config import EPSILONS, POLICIES, REWARDS, SB3_MISSING, STAGE, agent_dir, check_choice, resume_key, sb3_available, stage_config, survey_config

from pipelines.layout import AGENT_CURVE_PNG, CHECKPOINTS_DIR, CHECKPOINT_STAGE, CLASSIFIER_DIR, CLASSIFIER_MODEL, EPISODES_CSV, MANIFEST, ROI_DIR, ROI_JSON, SCENES_DIR
from pipelines.agents.trainers import TRAINERS, check_checkpoint_stage, plot_learning_curve, read_episodes

# --- upstream artefacts ---------------------------------------------------------------------

#: the upstream stages of train-agent (and evaluate), in order, with the artefact each leaves
UPSTREAM: tuple[tuple[str, str], ...] = (("generate", f"{SCENES_DIR}/{MANIFEST}"), ("build-roi", f"{ROI_DIR}/{ROI_JSON}"),
                                         ("train-classifier", f"{CLASSIFIER_DIR}/{CLASSIFIER_MODEL}"))


def upstream_inputs(run_dir: str | Path) -> dict[str, str]:
    """sha256 of the upstream artefacts (keys: paths relative to ``run_dir``); ArtefactError
    naming the first stage not run yet (or the missing run directory)."""
    run_dir = Path(run_dir)
    name = run_dir.name
    if not run_dir.is_dir():
        raise ArtefactError(f"{run_dir}: no such run directory; run `acgpr run --run {name}` "
                            f"(or `acgpr generate --run {name}`) first")
    out = {}
    for stage, rel in UPSTREAM:
        path = run_dir / rel
        if not path.exists():
            raise ArtefactError(f"{run_dir} is half-finished: stage '{stage}' has not been run ({path} is missing); "
                                f"run `acgpr {stage} --run {name}` or `acgpr run --run {name}`")
        out[rel] = sha256_of(path)
    return out


def make_env(cfg: PipelineConfig, run_dir: str | Path, split: str, reward: str = "gain", perception=None,
             step_budget=None):
    """A :class:`SurveyEnv` over the ``split`` sites ("train" or "test") of ``run_dir`` with
    the run's perception (or ``perception``) and ``step_budget`` (the env's: None, a number of
    steps or a sequence each episode draws from; with the budget in the observation)."""
    from pipelines.stages.upstream import load_perception
    from pipelines.survey import SurveyEnv
    from pipelines.stages.upstream import run_sites

    scfg = survey_config(cfg, reward)
    sites = run_sites(cfg.survey, run_dir, split)
    if perception is None:
        perception = load_perception(run_dir, calibrated=scfg.calibrated_perception)
    return SurveyEnv(sites=sites, config=scfg, perception=perception, step_budget=step_budget)


def test_split_name(run_dir: Path) -> str:
    from pipelines.generate.dataset import Dataset
    from pipelines.survey.sites import TEST_SPLITS

    ds = Dataset(run_dir)
    for s in TEST_SPLITS:
        if ds.count(s) > 0:
            return s
    return "test"


# --- the stage --------------------------------------------------------------------------------

def run_train_agent(cfg: PipelineConfig, run_dir: str | Path, policy: str = "dqn", reward: str = "gain",
                    epsilon: str = "decay", force: bool = False, resume: bool = True,
                    log: Callable[[str], None] | None = None, callback: Callable | None = None,
                    stage_dir: str | Path | None = None, budget_fractions: tuple[float, ...] | None = None) -> dict:
    """Train ``policy`` with reward ``reward`` and exploration ``epsilon`` on the train sites
    of ``run_dir`` (module doc), into ``stage_dir`` (default ``agent/<policy>-<reward>-<epsilon>``;
    the evaluate stage keeps its shorter convergence runs apart). ``callback(record, info, agent)`` is called after every
    training episode (progress, tests; it may raise StopTraining or KeyboardInterrupt).
    ``budget_fractions``: each training episode draws its step budget from these fractions of
    the raster's full survey (:func:`pipelines.evaluate.budgets.comparison_budgets`) and sees
    the remaining fraction in its observation (issue #30; None: no budget).
    Returns a summary dict (stage_dir, skipped, steps, episodes, timings, ...)."""
    import torch

    check_choice("policy", policy, POLICIES)
    check_choice("reward", reward, REWARDS)
    check_choice("epsilon policy", epsilon, EPSILONS)
    run_dir = Path(run_dir)
    cfg = with_dataset_config(cfg, run_dir)
    say = log or (lambda msg: None)
    inputs = upstream_inputs(run_dir)
    config = stage_config(cfg, policy, reward, epsilon, budget_fractions)
    stage_dir = Path(stage_dir) if stage_dir is not None else agent_dir(run_dir, policy, reward, epsilon)
    if policy == "sb3" and not sb3_available():
        raise ArtefactError(f"policy 'sb3': {SB3_MISSING}")
    if not force and stage_is_current(stage_dir, config, inputs):
        m = read_stage_manifest(stage_dir, STAGE, f"--run {run_dir.name}")
        say(f"{stage_dir}: current (same config and inputs); skipped (use --force to redo)")
        return {"skipped": True, "stage_dir": str(stage_dir), **m.get("counts", {}),
                "timings": m.get("timings", {})}
    ckpt_dir = stage_dir / CHECKPOINTS_DIR
    if force and stage_dir.exists():
        shutil.rmtree(stage_dir)
    key = {**resume_key(config), "inputs": inputs}
    has_ckpt = ckpt_dir.exists() and any(p.name != CHECKPOINT_STAGE for p in ckpt_dir.iterdir())
    stale = check_checkpoint_stage(ckpt_dir, key, ckpt_dir) if resume and has_ckpt else []
    if stale:
        say(f"{ckpt_dir}: checkpoint trained on other upstream artefacts ({', '.join(stale)} changed); "
            "training starts over")
    if has_ckpt and (stale or not resume):
        shutil.rmtree(ckpt_dir)
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    save_json(ckpt_dir / CHECKPOINT_STAGE, key)

    t0 = time.perf_counter()
    env = make_env(cfg, run_dir, "train", reward)
    if budget_fractions:
        from pipelines.evaluate.budgets import comparison_budgets

        from pipelines.survey import SurveyEnv

        budgets = comparison_budgets(cfg, env, budget_fractions)[1]
        env = SurveyEnv(sites=env.sites, config=env.config, perception=env.perception, step_budget=tuple(budgets))
        say(f"train-agent: each episode draws its step budget from {budgets}")
    say(f"train-agent {policy}-{reward}-{epsilon}: {len(env.sites)} train sites, budget "
        f"{cfg.agent.total_steps or '-'} steps / {cfg.agent.total_episodes or '-'} episodes")
    old_threads = torch.get_num_threads()
    torch.set_num_threads(max(1, cfg.agent.threads))
    try:
        out = TRAINERS[policy](cfg, env, stage_dir, epsilon, resume, say, callback)
    finally:
        torch.set_num_threads(old_threads)
    t_train = time.perf_counter() - t0
    rows = read_episodes(stage_dir / EPISODES_CSV)
    plot_learning_curve(rows, stage_dir / AGENT_CURVE_PNG, f"{run_dir.name}: {policy}, reward {reward}, epsilon {epsilon} "
                                                 f"({out['steps']} steps, {out['episodes']} episodes)")
    last = rows[-100:]
    recent = (sum(str(r.get("success")) == "True" for r in last) / len(last)) if last else None
    outputs = [*out.pop("outputs"), EPISODES_CSV, AGENT_CURVE_PNG]
    counts = {"steps": out["steps"], "episodes": out["episodes"], "train_sites": len(env.sites)}
    timings = {"train_s": t_train, "steps_per_s": out["steps"] / t_train if t_train > 0 else None}
    write_stage_manifest(stage_dir, STAGE, config, inputs, outputs, timings=timings, counts=counts,
                         metrics={"success_rate_last_100_training_episodes": recent},
                         details={k: v for k, v in out.items() if k not in ("steps", "episodes")})
    say(f"wrote {stage_dir}: {out['steps']} steps, {out['episodes']} episodes in {t_train:.1f} s "
        f"({timings['steps_per_s'] or 0:.0f} steps/s); training success (last {len(last)}) "
        f"{'n/a' if recent is None else f'{recent:.1%}'}")
    return {"skipped": False, "stage_dir": str(stage_dir), **counts, "timings": timings,
            "resumed_from_episode": out.get("resumed_from_episode"), "training_success_last_100": recent}


