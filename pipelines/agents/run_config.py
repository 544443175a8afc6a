"""One training run's settings: the choices (policy, reward, epsilon), the translation of the
``[agent]`` and ``[survey]`` sections into the algorithms' configs, and the run config a
checkpoint belongs to (docs/design.md section 8). File names are :mod:`pipelines.layout`'s."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from pipelines.layout import AGENT_DIR, SEEDS_DIR
from pipelines.config import REWARD_KINDS, ConfigError, PipelineConfig, config_dict


STAGE = "train-agent"
POLICIES: tuple[str, ...] = ("dqn", "qlearning", "sb3", "random")
REWARDS: tuple[str, ...] = REWARD_KINDS  # one list, declared with the survey config
EPSILONS: tuple[str, ...] = ("decay", "fixed", "random")
EPISODE_COLUMNS = ("episode", "step", "return", "length", "success", "declared", "distance", "traces", "battery",
                   "epsilon", "loss", "truncation_reason", "time_s")
#: agent fields that do not change what a training run learns (budget, bookkeeping, evaluation,
#: baselines): a checkpoint made with other values of these may be resumed.
RESUMABLE_AGENT_FIELDS = frozenset({"total_steps", "total_episodes", "checkpoint_every", "threads", "device",
                                    "eval_episodes", "eval_seed", "raster_spacing", "raster_window", "heuristic_slow_ri",
                                    "heuristic_pass_m", "heuristic_shift_m", "heuristic_declare_ri",
                                    "n_test_sites"})


# --- configs -------------------------------------------------------------------------------

def check_choice(kind: str, value: str, known: tuple[str, ...]) -> None:
    if value not in known:
        raise ConfigError(f"unknown {kind} '{value}' (known: {', '.join(known)})")


def survey_config(cfg: PipelineConfig, reward: str | None = None):
    """The environment's :class:`~pipelines.config.SurveyConfig` of ``cfg.survey`` with reward
    ``reward`` (default: the section's own)."""
    if reward is not None:
        check_choice("reward", reward, REWARDS)
    try:
        return cfg.survey.env_config(reward)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _policy_schedule(schedule, epsilon: str):
    """``schedule`` (an EpsilonSchedule) run as the ``--epsilon`` policy: "decay" as a decay
    schedule with its values, "fixed" at its ``fixed`` value, "random" at 1."""
    check_choice("epsilon policy", epsilon, EPSILONS)
    return replace(schedule, kind=epsilon)


def dqn_config(cfg: PipelineConfig, epsilon: str = "decay"):
    """The :class:`DQNConfig` a training run uses: ``cfg.agent.dqn`` with the stage's seed,
    device and budget and exploration policy ``epsilon``."""
    d = cfg.agent.dqn_for_stage()
    return replace(d, epsilon=_policy_schedule(d.epsilon, epsilon))


def qlearning_config(cfg: PipelineConfig, epsilon: str = "decay"):
    """``cfg.agent.qlearning`` with the stage's seed and exploration policy ``epsilon``."""
    q = cfg.agent.qlearning
    return replace(q, seed=cfg.agent.seed, epsilon=_policy_schedule(q.epsilon, epsilon))


def discretiser_args(cfg: PipelineConfig, env) -> dict:
    return {"grid": cfg.agent.q_grid, "battery_bins": cfg.agent.q_battery_bins,
            "roi_threshold": cfg.agent.q_roi_threshold, "roi_info_key": "r_i", "fields": tuple(env.platform_fields)}


def sb3_kwargs(cfg: PipelineConfig, epsilon: str = "decay") -> dict:
    """stable-baselines3 ``DQN`` arguments matching ours (module doc)."""
    check_choice("epsilon policy", epsilon, EPSILONS)
    a, d = cfg.agent, cfg.agent.dqn
    if epsilon == "decay":
        eps = (d.epsilon.start, d.epsilon.end, a.sb3_exploration_fraction)
    elif epsilon == "fixed":
        eps = (d.epsilon.fixed, d.epsilon.fixed, 1.0)
    else:
        eps = (1.0, 1.0, 1.0)
    return {"learning_rate": a.sb3_learning_rate or d.learning_rate, "buffer_size": d.buffer_size, "learning_starts": d.learning_starts,
            "batch_size": d.batch_size, "gamma": d.gamma, "train_freq": d.train_frequency,
            "target_update_interval": d.target_update, "exploration_initial_eps": eps[0],
            "exploration_final_eps": eps[1], "exploration_fraction": eps[2],
            "policy_kwargs": {"normalize_images": False}, "seed": a.seed}


def sb3_available() -> bool:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


SB3_MISSING = ("stable-baselines3 is not installed (optional extra: pip install 'acgpr[sb3]', or "
               "pip install stable-baselines3 --no-deps plus cloudpickle with a CPU torch)")


def agent_dir(run_dir: str | Path, policy: str, reward: str, epsilon: str) -> Path:
    return Path(run_dir) / AGENT_DIR / f"{policy}-{reward}-{epsilon}"


#: survey fields that act only with ``survey.evidence``: left out of a stage's identity without it
EVIDENCE_ONLY_FIELDS = ("belief_gate", "belief_probabilities")
#: survey fields that act only in episodes with a step budget: left out of an unbudgeted run's identity
BUDGET_ONLY_FIELDS = ("budget_step_cost",)


def stage_config(cfg: PipelineConfig, policy: str, reward: str, epsilon: str,
                 budget_fractions: tuple[float, ...] | None = None) -> dict:
    """What identifies a train-agent run (its manifest's config): the policy, reward and
    exploration, the survey and the agent sections, the step budgets its episodes draw from
    (fractions of the raster's survey; None: unbudgeted, and no key); a setting that cannot
    act (a belief's gate without ``evidence``, a budget's step cost without budgets) is left
    out, so it does not retrain a run it would not change."""
    survey = config_dict(cfg.survey)
    idle = (() if cfg.survey.evidence else EVIDENCE_ONLY_FIELDS) + (() if budget_fractions else BUDGET_ONLY_FIELDS)
    for k in idle:
        survey.pop(k, None)
    out = {"policy": policy, "reward": reward, "epsilon": epsilon, "survey": survey, "agent": config_dict(cfg.agent)}
    if budget_fractions:
        out["step_budget_fractions"] = [float(f) for f in budget_fractions]
    return out


def resume_key(config: dict) -> dict:
    """The part of the stage config a checkpoint must share with the run that resumes it."""
    out = json.loads(json.dumps(config))
    for k in RESUMABLE_AGENT_FIELDS:
        out["agent"].pop(k, None)
    return out


# --- training seeds of the headline ---------------------------------------------------------

def extra_seeds(cfg: PipelineConfig) -> list[int]:
    """The headline's training seeds after ``agent.seed`` (``evaluate.headline_seeds`` in all)."""
    return [cfg.agent.seed + k for k in range(1, cfg.evaluate.headline_seeds)]


def seed_stage_dir(policy: str, reward: str, epsilon: str, seed: int) -> str:
    """Where a headline run with another agent seed lives, relative to the run directory
    (``evaluate.headline_seeds``)."""
    return f"{AGENT_DIR}/{SEEDS_DIR}/{policy}-{reward}-{epsilon}-seed{seed}"


def seed_config(cfg: PipelineConfig, seed: int) -> PipelineConfig:
    """``cfg`` with agent seed ``seed`` (the seed of every learned method's training)."""
    return replace(cfg, agent=replace(cfg.agent, seed=int(seed)))
