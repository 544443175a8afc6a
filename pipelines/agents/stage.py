"""The ``train-agent`` stage and the headline comparison (DESIGN sections 2, 8 and 9).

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
  ``force``. The replay memories are not checkpointed: after a resume learning waits until
  the memory again holds ``learning_starts`` transitions (ours; SB3 trains on what it has);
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

import csv
import json
import math
import os
import shutil
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from pipelines.artefacts import (ArtefactError, read_stage_manifest, save_json, save_npz, sha256_of,
                                 stage_is_current, write_stage_manifest)
from pipelines.config import ConfigError, PipelineConfig, config_dict

from .baselines import RandomPolicy, RasterSurvey, SweepHeuristic, battery_used
from .evaluate import ROW_FIELDS, AgentPolicy, SB3Policy, evaluate_policy

__all__ = ["POLICIES", "REWARDS", "EPSILONS", "run_train_agent", "run_comparison", "survey_config", "dqn_config",
           "qlearning_config", "sb3_kwargs", "agent_dir", "load_policy", "make_env", "sb3_available", "STAGE",
           "upstream_inputs"]

STAGE = "train-agent"
AGENT_DIR = "agent"
POLICIES: tuple[str, ...] = ("dqn", "qlearning", "sb3", "random")
REWARDS: tuple[str, ...] = ("gain", "roi", "class", "combined")
EPSILONS: tuple[str, ...] = ("decay", "fixed", "random")
MODEL = "model.pt"
Q_TABLE = "q_table.npz"
SB3_META = "sb3.json"
EPISODES = "episodes.csv"
CURVE = "learning_curve.png"
CKPT_DIR = "checkpoints"
CKPT_STAGE = "stage.json"
DQN_CKPT = "last.pt"
SB3_CKPT = "sb3_last.pt"
Q_CKPT = "q_last.npz"
COMPARISON_JSON = "comparison.json"
COMPARISON_MD = "comparison.md"
COMPARISON_CSV = "comparison_episodes.csv"
EPISODE_COLUMNS = ("episode", "step", "return", "length", "success", "declared", "distance", "traces", "battery",
                   "epsilon", "loss", "truncation_reason", "time_s")
#: agent fields that do not change what a training run learns (budget, bookkeeping, evaluation,
#: baselines): a checkpoint made with other values of these may be resumed.
RESUMABLE_AGENT_FIELDS = frozenset({"total_steps", "total_episodes", "checkpoint_every", "threads", "device",
                                    "eval_episodes", "eval_seed", "raster_spacing", "raster_window", "heuristic_slow_ri",
                                    "heuristic_pass_m", "heuristic_shift_m", "heuristic_declare_ri",
                                    "n_test_sites"})


# --- configs -------------------------------------------------------------------------------

def _check_choice(kind: str, value: str, known: tuple[str, ...]) -> None:
    if value not in known:
        raise ConfigError(f"unknown {kind} '{value}' (known: {', '.join(known)})")


def _check_agent_config(a) -> None:
    if a.dqn not in ("ours", "paper"):
        raise ConfigError(f"agent.dqn must be 'ours' or 'paper' (got '{a.dqn}')")
    if a.total_steps < 0 or a.total_episodes < 0:
        raise ConfigError("agent.total_steps and agent.total_episodes must be >= 0")
    if a.total_steps == 0 and a.total_episodes == 0:
        raise ConfigError("set agent.total_steps or agent.total_episodes (both are 0)")
    if a.eval_episodes < 1:
        raise ConfigError(f"agent.eval_episodes must be at least 1 (got {a.eval_episodes})")
    if a.epsilon_decay_unit not in ("step", "episode"):
        raise ConfigError(f"agent.epsilon_decay_unit must be 'step' or 'episode' (got '{a.epsilon_decay_unit}')")
    if a.checkpoint_every < 1:
        raise ConfigError(f"agent.checkpoint_every must be at least 1 (got {a.checkpoint_every})")


def survey_config(cfg: PipelineConfig, reward: str | None = None):
    """The environment's :class:`~pipelines.config.SurveyConfig` of ``cfg.survey`` with reward
    ``reward`` (default: the section's own)."""
    if reward is not None:
        _check_choice("reward", reward, REWARDS)
    try:
        return cfg.survey.env_config(reward)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def dqn_config(cfg: PipelineConfig, epsilon: str = "decay"):
    """The :class:`DQNConfig` of ``cfg.agent`` with exploration ``epsilon`` (module doc)."""
    from .dqn import DQNConfig

    _check_choice("epsilon policy", epsilon, EPSILONS)
    a = cfg.agent
    schedule = {"decay": "decay", "fixed": "fixed", "random": "random"}[epsilon]
    common = dict(epsilon_schedule=schedule, seed=a.seed, device=a.device, total_steps=a.total_steps,
                  total_episodes=a.total_episodes)
    try:
        if a.dqn == "paper":
            return DQNConfig.paper(**common)
        return DQNConfig(network=a.network, conv_channels=tuple(a.conv_channels), explore_repeat=a.explore_repeat,
                         counterfactual_declare=a.counterfactual_declare, loss=a.loss, n_step=a.n_step,
                         learning_rate=a.learning_rate, gamma=a.gamma, buffer_size=a.buffer_size,
                         batch_size=a.batch_size, learning_starts=a.learning_starts,
                         train_frequency=a.train_frequency, target_update=a.target_update,
                         double_dqn=a.double_dqn, dueling=a.dueling, epsilon_start=a.epsilon_start,
                         epsilon_end=a.epsilon_end, epsilon_decay=a.epsilon_decay,
                         epsilon_decay_unit=a.epsilon_decay_unit, epsilon_fixed=a.epsilon_fixed, **common)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def qlearning_config(cfg: PipelineConfig, epsilon: str = "decay"):
    from .tabular import QLearningConfig

    _check_choice("epsilon policy", epsilon, EPSILONS)
    a = cfg.agent
    try:
        return QLearningConfig(learning_rate=a.q_learning_rate, gamma=a.gamma, epsilon_schedule=epsilon,
                               epsilon_start=a.epsilon_start, epsilon_end=a.epsilon_end,
                               epsilon_decay=a.epsilon_decay, epsilon_decay_unit=a.epsilon_decay_unit,
                               epsilon_fixed=a.epsilon_fixed, seed=a.seed)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _discretiser_args(cfg: PipelineConfig, env) -> dict:
    n_f = env.n_frequencies
    return {"grid": cfg.agent.q_grid, "battery_bins": cfg.agent.q_battery_bins, "n_configs": n_f,
            "roi_threshold": cfg.agent.q_roi_threshold, "roi_info_key": "r_i",
            "position_slice": (0, 2), "battery_index": 2, "config_slice": (5, 5 + n_f)}


def sb3_kwargs(cfg: PipelineConfig, epsilon: str = "decay") -> dict:
    """stable-baselines3 ``DQN`` arguments matching ours (module doc)."""
    _check_choice("epsilon policy", epsilon, EPSILONS)
    a = cfg.agent
    if epsilon == "decay":
        eps = (a.epsilon_start, a.epsilon_end, a.sb3_exploration_fraction)
    elif epsilon == "fixed":
        eps = (a.epsilon_fixed, a.epsilon_fixed, 1.0)
    else:
        eps = (1.0, 1.0, 1.0)
    return {"learning_rate": a.learning_rate, "buffer_size": a.buffer_size, "learning_starts": a.learning_starts,
            "batch_size": a.batch_size, "gamma": a.gamma, "train_freq": a.train_frequency,
            "target_update_interval": a.target_update, "exploration_initial_eps": eps[0],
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


def stage_config(cfg: PipelineConfig, policy: str, reward: str, epsilon: str) -> dict:
    return {"policy": policy, "reward": reward, "epsilon": epsilon, "survey": config_dict(cfg.survey),
            "agent": config_dict(cfg.agent)}


def _resume_key(config: dict) -> dict:
    """The part of the stage config a checkpoint must share with the run that resumes it."""
    out = json.loads(json.dumps(config))
    for k in RESUMABLE_AGENT_FIELDS:
        out["agent"].pop(k, None)
    return out


# --- upstream artefacts ---------------------------------------------------------------------

#: the upstream stages of train-agent (and evaluate), in order, with the artefact each leaves
UPSTREAM: tuple[tuple[str, str], ...] = (("generate", "scenes/manifest.json"), ("build-roi", "roi/roi.json"),
                                         ("train-classifier", "classifier/model.pt"))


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


def make_env(cfg: PipelineConfig, run_dir: str | Path, split: str, reward: str = "gain", perception=None):
    """A :class:`SurveyEnv` over the ``split`` sites ("train" or "test") of ``run_dir`` with
    the run's perception (or ``perception``)."""
    import warnings

    from pipelines.survey import Perception, SurveyEnv, make_sites

    scfg = survey_config(cfg, reward)
    s = cfg.survey
    n = s.n_train_sites if split == "train" else s.n_test_sites
    seed = s.site_seed if split == "train" else s.site_seed + 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no test scenes; test sites come from val" is said in the outputs
        sites = make_sites(run_dir, split, n or None, scfg.area, seed, central=scfg.central)
    if perception is None:
        perception = Perception.from_run(run_dir)
    return SurveyEnv(sites=sites, config=scfg, perception=perception)


def _test_split_name(run_dir: Path) -> str:
    from pipelines.dataset import Dataset
    from pipelines.survey.sites import TEST_SPLITS

    ds = Dataset(run_dir)
    for s in TEST_SPLITS:
        if ds.count(s) > 0:
            return s
    return "test"


# --- logging helpers ------------------------------------------------------------------------

def _episode_extra(info: dict, config) -> dict:
    dist, traces = float(info.get("distance_m", 0.0)), int(info.get("traces", 0))
    return {"success": bool(info.get("success", False)), "declared": bool(info.get("declared", False)),
            "distance": round(dist, 4), "traces": traces, "battery": round(battery_used(config, dist, traces), 5),
            "truncation_reason": info.get("truncation_reason") or ""}


def _read_episodes(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _float(v, default=math.nan) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


def plot_learning_curve(rows: list[dict], path: Path, title: str) -> None:
    """Return per episode (and its moving mean) and the moving success rate vs env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), dpi=110, sharex=True)
    if rows:
        steps = np.array([_float(r.get("step")) for r in rows])
        ret = np.array([_float(r.get("return")) for r in rows])
        succ = np.array([str(r.get("success")) in ("True", "true", "1") for r in rows], dtype=float)
        w = max(5, len(rows) // 30)
        kernel = np.ones(w) / w
        ax1.plot(steps, ret, color="0.75", lw=0.6, label="episode return")
        if len(rows) >= w:
            ax1.plot(steps[w - 1:], np.convolve(ret, kernel, "valid"), color="C0", label=f"mean of {w}")
            ax2.plot(steps[w - 1:], 100 * np.convolve(succ, kernel, "valid"), color="C2")
        ax2.plot(steps, 100 * np.cumsum(succ) / np.arange(1, len(succ) + 1), color="C1", lw=0.8, ls="--",
                 label="cumulative")
        ax1.legend(fontsize=8)
        ax2.legend([f"moving success rate ({w} episodes)", "cumulative"], fontsize=8)
    else:
        ax1.text(0.5, 0.5, "no finished episode", transform=ax1.transAxes, ha="center")
    ax1.set_ylabel("return")
    ax2.set_ylabel("success rate (%)")
    ax2.set_xlabel("env steps")
    ax1.set_title(title, fontsize=9)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.part")
    fig.savefig(tmp, format="png")
    plt.close(fig)
    os.replace(tmp, path)


# --- checkpoint compatibility -----------------------------------------------------------------

def _check_checkpoint_stage(ckpt_dir: Path, key: dict, where: Path) -> None:
    """Refuse (ArtefactError) a checkpoint whose stage.json differs from ``key``."""
    from .dqn import config_differences

    p = ckpt_dir / CKPT_STAGE
    if not p.exists():
        raise ArtefactError(f"{where}: checkpoint without its {CKPT_STAGE}; rerun with --force to start over")
    try:
        saved = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise ArtefactError(f"{p}: unreadable ({exc}); rerun with --force to start over") from exc
    if saved == key:
        return
    diffs = []
    for section in sorted(set(saved) | set(key)):
        a, b = saved.get(section), key.get(section)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += [f"{section}.{d}" for d in config_differences(a, b, ignore=frozenset())]
        elif a != b:
            diffs.append(f"{section}: checkpoint {a!r}, current {b!r}")
    raise ArtefactError(f"{where}: checkpoint from another config ({'; '.join(diffs)}); rerun with --force "
                        "to start over, or restore the config")


# --- training loops ---------------------------------------------------------------------------

def _train_dqn(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    import torch

    from .dqn import config_differences, train_dqn

    dcfg = dqn_config(cfg, epsilon)
    ckpt = stage_dir / CKPT_DIR / DQN_CKPT
    if resume and ckpt.exists():
        try:
            saved = torch.load(ckpt, map_location="cpu", weights_only=True)
            diffs = config_differences(saved["config"], dcfg.to_dict())
        except Exception as exc:
            raise ArtefactError(f"{ckpt}: unreadable checkpoint ({type(exc).__name__}); rerun with --force") from exc
        if diffs:
            raise ArtefactError(f"{ckpt}: checkpoint from another config (DQN fields {'; '.join(diffs)}); rerun "
                                "with --force to start over")

    def cb(record, info, agent):
        extra = _episode_extra(info, env.config)
        if callback is not None:
            callback({**record, **extra}, info, agent)
        return extra

    every = max(1, cfg.agent.checkpoint_every)
    res = train_dqn(env, dcfg, total_steps=dcfg.total_steps or None, episodes=dcfg.total_episodes or None,
                    callback=cb, checkpoint_dir=stage_dir / CKPT_DIR, checkpoint_every=every, resume=resume,
                    log_path=stage_dir / EPISODES, print_every=0)
    res.agent.save(stage_dir / MODEL, extra={"policy": "dqn", "epsilon": epsilon})
    if res.resumed_from_episode is not None:
        say(f"resumed from episode {res.resumed_from_episode}")
    return {"steps": res.agent.global_step, "episodes": res.agent.episode, "updates": res.agent.updates,
            "resumed_from_episode": res.resumed_from_episode, "outputs": [MODEL],
            "network": dcfg.network, "dqn_config": dcfg.to_dict()}


def _train_qlearning(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    from .tabular import QLearningAgent, SurveyDiscretiser, train_q_learning

    qcfg = qlearning_config(cfg, epsilon)
    disc_args = _discretiser_args(cfg, env)
    agent = QLearningAgent(env.action_space, qcfg, SurveyDiscretiser(env.observation_space, **disc_args))
    ckpt = stage_dir / CKPT_DIR / Q_CKPT
    log_path = stage_dir / EPISODES
    resumed = None
    train_time = 0.0
    if resume and ckpt.exists():
        z = dict(np.load(ckpt, allow_pickle=False))
        meta = json.loads(str(z["meta"]))
        agent.table = {int(s): row.astype(np.float64).copy() for s, row in zip(z["states"], z["q"])}
        agent.global_step, agent.episode = int(meta["global_step"]), int(meta["episode"])
        agent.rng.bit_generator.state = meta["rng"]
        train_time = float(meta["train_time"])
        resumed = agent.episode
    elif log_path.exists():
        log_path.unlink()
    t0 = time.perf_counter()

    def save(path: Path) -> None:
        states = np.array(sorted(agent.table), dtype=np.int64)
        q = np.stack([agent.table[int(s)] for s in states]) if len(states) else np.zeros((0, agent.n_actions))
        meta = {"global_step": agent.global_step, "episode": agent.episode, "rng": agent.rng.bit_generator.state,
                "train_time": train_time + time.perf_counter() - t0, "discretiser": disc_args,
                "n_actions": agent.n_actions, "config": asdict(qcfg)}
        save_npz(path, states=states, q=q, meta=np.array(json.dumps(meta)))

    def survey_columns(record: dict, info: dict, a) -> dict | None:
        record.update(_episode_extra(info, env.config), states=len(a.table))
        return callback(record, info, a) if callback is not None else None

    def checkpoint(a) -> None:
        if a.episode % cfg.agent.checkpoint_every == 0:
            save(ckpt)

    try:
        train_q_learning(env, qcfg, episodes=cfg.agent.total_episodes or None,
                         total_steps=cfg.agent.total_steps or None, callback=survey_columns, log_path=log_path,
                         agent=agent, on_episode=checkpoint)
    except KeyboardInterrupt:
        save(ckpt)
        raise
    save(ckpt)
    shutil.copyfile(ckpt, stage_dir / Q_TABLE)
    if resumed is not None:
        say(f"resumed from episode {resumed}")
    return {"steps": agent.global_step, "episodes": agent.episode, "states": len(agent.table),
            "resumed_from_episode": resumed, "outputs": [Q_TABLE], "n_states": agent.discretise.n_states}


def _train_sb3(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    if not sb3_available():
        raise ArtefactError(f"policy 'sb3': {SB3_MISSING}")
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    from pipelines.survey import ENV_ID

    from .episodes import EpisodeLog, finish_episode

    kwargs = sb3_kwargs(cfg, epsilon)
    budget = cfg.agent.total_steps
    budget_eps = cfg.agent.total_episodes or None
    if not budget:
        raise ConfigError("policy 'sb3' needs agent.total_steps > 0 (SB3 counts env steps)")
    # the registered id, unchanged: gym.make passes the sites, config and perception through
    genv = gym.make(ENV_ID, sites=env.sites, config=env.config, perception=env.perception)
    model = DQN("MultiInputPolicy", genv, device=cfg.agent.device if cfg.agent.device != "auto" else "auto",
                verbose=0, **kwargs)
    ckpt = stage_dir / CKPT_DIR / SB3_CKPT
    log = EpisodeLog(stage_dir / EPISODES)
    state = {"episode": 0, "train_time": 0.0}
    resumed = None
    if resume and ckpt.exists():
        try:
            saved = torch.load(ckpt, map_location="cpu", weights_only=True)
            model.policy.load_state_dict(saved["policy"])
            model.policy.optimizer.load_state_dict(saved["optimizer"])
        except Exception as exc:
            raise ArtefactError(f"{ckpt}: unreadable or incompatible SB3 checkpoint ({type(exc).__name__}); "
                                "rerun with --force") from exc
        model.num_timesteps = int(saved["num_timesteps"])
        model._n_calls = int(saved["n_calls"])
        state.update(episode=int(saved["episode"]), train_time=float(saved["train_time"]))
        resumed = state["episode"]
        log.restore(state["episode"])
    elif log.path.exists():
        log.path.unlink()
    t0 = time.perf_counter()

    def save() -> None:
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        tmp = ckpt.with_name(ckpt.name + ".tmp")
        torch.save({"policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
                    "num_timesteps": int(model.num_timesteps), "n_calls": int(model._n_calls),
                    "episode": state["episode"], "train_time": state["train_time"] + time.perf_counter() - t0,
                    "kwargs": json.dumps(kwargs)}, tmp)
        os.replace(tmp, ckpt)

    class Logger(BaseCallback):
        def __init__(self):
            super().__init__()
            self.ret, self.len, self.losses = 0.0, 0, []

        def _on_step(self) -> bool:
            self.ret += float(self.locals["rewards"][0])
            self.len += 1
            loss = self.model.logger.name_to_value.get("train/loss")
            if loss is not None:
                self.losses.append(float(loss))
            if not self.locals["dones"][0]:
                return True
            info = self.locals["infos"][0]
            state["episode"] += 1
            record = {"episode": state["episode"], "step": int(self.model.num_timesteps), "return": self.ret,
                      "length": self.len, "epsilon": float(self.model.exploration_rate),
                      "loss": float(np.mean(self.losses)) if self.losses else math.nan,
                      **_episode_extra(info, env.config),
                      "time_s": round(state["train_time"] + time.perf_counter() - t0, 3)}
            self.ret, self.len, self.losses = 0.0, 0, []
            go = not finish_episode(record, info, (), self.model, callback, [], log)  # SB3 keeps no history here
            if state["episode"] % cfg.agent.checkpoint_every == 0:
                save()
            if budget_eps is not None and state["episode"] >= budget_eps:
                go = False
            return go

    remaining = budget - int(model.num_timesteps)
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, reset_num_timesteps=resumed is None, callback=Logger())
    except KeyboardInterrupt:
        save()
        raise
    save()
    tmp = stage_dir / f".{MODEL}.part"
    torch.save(model.policy.state_dict(), tmp)
    os.replace(tmp, stage_dir / MODEL)
    import stable_baselines3

    save_json(stage_dir / SB3_META, {"algorithm": "stable_baselines3.DQN", "policy": "MultiInputPolicy",
                                     "kwargs": kwargs, "version": stable_baselines3.__version__,
                                     "num_timesteps": int(model.num_timesteps)})
    if resumed is not None:
        say(f"resumed from episode {resumed}")
    return {"steps": int(model.num_timesteps), "episodes": state["episode"], "resumed_from_episode": resumed,
            "outputs": [MODEL, SB3_META], "sb3_version": stable_baselines3.__version__}


def _train_random(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    from .episodes import StopTraining
    from .random_agent import run_random

    budget = cfg.agent.total_steps or None
    budget_eps = cfg.agent.total_episodes or 10 ** 9
    log_path = stage_dir / EPISODES
    if log_path.exists():
        log_path.unlink()

    def cb(record, info, agent):
        extra = _episode_extra(info, env.config)
        if callback is not None:
            callback({**record, **extra}, info, agent)
        if budget is not None and agent.global_step >= budget:
            raise StopTraining
        return extra

    res = run_random(env, episodes=budget_eps, seed=cfg.agent.seed, callback=cb, log_path=log_path)
    return {"steps": res.agent.global_step, "episodes": res.agent.episode, "resumed_from_episode": None,
            "outputs": []}


_TRAINERS = {"dqn": _train_dqn, "qlearning": _train_qlearning, "sb3": _train_sb3, "random": _train_random}


# --- the stage --------------------------------------------------------------------------------

def run_train_agent(cfg: PipelineConfig, run_dir: str | Path, policy: str = "dqn", reward: str = "gain",
                    epsilon: str = "decay", force: bool = False, resume: bool = True,
                    log: Callable[[str], None] | None = None, callback: Callable | None = None,
                    stage_dir: str | Path | None = None) -> dict:
    """Train ``policy`` with reward ``reward`` and exploration ``epsilon`` on the train sites
    of ``run_dir`` (module doc), into ``stage_dir`` (default ``agent/<policy>-<reward>-<epsilon>``;
    the evaluate stage keeps its shorter convergence runs apart). ``callback(record, info, agent)`` is called after every
    training episode (progress, tests; it may raise StopTraining or KeyboardInterrupt).
    Returns a summary dict (stage_dir, skipped, steps, episodes, timings, ...)."""
    import torch

    _check_choice("policy", policy, POLICIES)
    _check_choice("reward", reward, REWARDS)
    _check_choice("epsilon policy", epsilon, EPSILONS)
    _check_agent_config(cfg.agent)
    run_dir = Path(run_dir)
    say = log or (lambda msg: None)
    inputs = upstream_inputs(run_dir)
    config = stage_config(cfg, policy, reward, epsilon)
    stage_dir = Path(stage_dir) if stage_dir is not None else agent_dir(run_dir, policy, reward, epsilon)
    if policy == "sb3" and not sb3_available():
        raise ArtefactError(f"policy 'sb3': {SB3_MISSING}")
    if not force and stage_is_current(stage_dir, config, inputs):
        m = read_stage_manifest(stage_dir, STAGE, f"--run {run_dir.name}")
        say(f"{stage_dir}: current (same config and inputs); skipped (use --force to redo)")
        return {"skipped": True, "stage_dir": str(stage_dir), **m.get("counts", {}),
                "timings": m.get("timings", {})}
    ckpt_dir = stage_dir / CKPT_DIR
    if force and stage_dir.exists():
        shutil.rmtree(stage_dir)
    key = {**_resume_key(config), "inputs": inputs}
    has_ckpt = ckpt_dir.exists() and any(p.name != CKPT_STAGE for p in ckpt_dir.iterdir())
    if resume and has_ckpt:
        _check_checkpoint_stage(ckpt_dir, key, ckpt_dir)
    elif has_ckpt:
        shutil.rmtree(ckpt_dir)
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    save_json(ckpt_dir / CKPT_STAGE, key)

    t0 = time.perf_counter()
    env = make_env(cfg, run_dir, "train", reward)
    say(f"train-agent {policy}-{reward}-{epsilon}: {len(env.sites)} train sites, budget "
        f"{cfg.agent.total_steps or '-'} steps / {cfg.agent.total_episodes or '-'} episodes")
    old_threads = torch.get_num_threads()
    torch.set_num_threads(max(1, cfg.agent.threads))
    try:
        out = _TRAINERS[policy](cfg, env, stage_dir, epsilon, resume, say, callback)
    finally:
        torch.set_num_threads(old_threads)
    t_train = time.perf_counter() - t0
    rows = _read_episodes(stage_dir / EPISODES)
    plot_learning_curve(rows, stage_dir / CURVE, f"{run_dir.name}: {policy}, reward {reward}, epsilon {epsilon} "
                                                 f"({out['steps']} steps, {out['episodes']} episodes)")
    last = rows[-100:]
    recent = (sum(str(r.get("success")) == "True" for r in last) / len(last)) if last else None
    outputs = [*out.pop("outputs"), EPISODES, CURVE]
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


# --- loading trained policies -----------------------------------------------------------------

def load_policy(stage_dir: str | Path, env, cfg: PipelineConfig | None = None):
    """The trained policy of a train-agent output directory, as an evaluation policy
    (greedy): DQN, SB3 or Q-learning; ArtefactError when it is missing or unreadable."""
    stage_dir = Path(stage_dir)
    policy = stage_dir.name.split("-", 1)[0]
    base = getattr(env, "unwrapped", env)
    if policy == "dqn":
        from .dqn import DQNAgent

        path = stage_dir / MODEL
        if not path.exists():
            raise ArtefactError(f"{path}: no trained DQN; run `acgpr train-agent --policy dqn` first")
        try:
            agent = DQNAgent.from_checkpoint(path, base.observation_space, base.action_space, device="cpu")
        except (ValueError, KeyError, RuntimeError) as exc:
            raise ArtefactError(f"{path}: not a usable DQN checkpoint ({exc})") from exc
        return AgentPolicy(agent, 0.0, name="dqn")
    if policy == "qlearning":
        from .tabular import QLearningAgent, QLearningConfig, SurveyDiscretiser

        path = stage_dir / Q_TABLE
        if not path.exists():
            raise ArtefactError(f"{path}: no Q-table; run `acgpr train-agent --policy qlearning` first")
        z = dict(np.load(path, allow_pickle=False))
        meta = json.loads(str(z["meta"]))
        disc = SurveyDiscretiser(base.observation_space, **{k: tuple(v) if isinstance(v, list) else v
                                                           for k, v in meta["discretiser"].items()})
        agent = QLearningAgent(base.action_space, QLearningConfig(**meta["config"]), disc)
        agent.table = {int(s): row.astype(np.float64).copy() for s, row in zip(z["states"], z["q"])}
        return AgentPolicy(agent, 0.0, name="qlearning")
    if policy == "sb3":
        import gymnasium as gym
        import torch
        from stable_baselines3 import DQN

        from pipelines.survey import ENV_ID

        path, meta_path = stage_dir / MODEL, stage_dir / SB3_META
        if not path.exists() or not meta_path.exists():
            raise ArtefactError(f"{path}: no trained SB3 DQN; run `acgpr train-agent --policy sb3` first")
        kwargs = json.loads(meta_path.read_text())["kwargs"]
        kwargs = {**kwargs, "buffer_size": 1, "learning_starts": 0}  # no replay memory for evaluation
        genv = gym.make(ENV_ID, sites=base.sites, config=base.config, perception=base.perception)
        model = DQN("MultiInputPolicy", genv, device="cpu", verbose=0, **kwargs)
        model.policy.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
        model.policy.set_training_mode(False)
        return SB3Policy(model, name="sb3")
    raise ArtefactError(f"{stage_dir}: no loadable policy ({policy})")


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
             "| method | success rate w/(w+l) | 95 % CI | material acc. (declared) | steps | distance (m) | "
             "traces | battery used | steps (successes) | training env steps |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for m in result["methods"]:
        s = m["summary"]
        ci = s["success_rate_ci95"]
        lines.append(
            f"| {m['label']} | {_fmt(s['success_rate'], True)} ({s['wins']}/{s['episodes']}) | "
            f"{'n/a' if ci is None else f'{100 * ci[0]:.0f}-{100 * ci[1]:.0f} %'} | "
            f"{_fmt(s['material_accuracy'], True)} (n={s['material_judged']}) | {_fmt(s['mean_steps'])} | "
            f"{_fmt(s['mean_distance_m'], digits=2)} | {_fmt(s['mean_traces'], digits=0)} | "
            f"{_fmt(s['mean_battery_used'], True, 0)} | {_fmt(s['mean_steps_success'])} | "
            f"{m.get('training_steps', '-')} |")
    lines += ["", "Success = the declared RoI contains the true apex of the declared line and the material is "
              "right; truncations (battery, area, trace or step limit) count as losses. Battery used is a "
              "fraction of the agent's capacity; the raster runs without the env's limits, so it can exceed "
              "100 % (it is reported, not truncated)."]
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
    metrics = run_dir / "classifier" / "metrics.json"
    if metrics.exists():
        try:
            m = json.loads(metrics.read_text())
            out["classifier accuracy (train-classifier metrics.json, B-scan crops)"] = (
                f"{m.get('accuracy', float('nan')):.1%} on {m.get('evaluated_split')}")
        except (OSError, ValueError, TypeError):
            pass
    roi = run_dir / "roi" / "metrics.json"
    if roi.exists():
        try:
            m = json.loads(roi.read_text())
            out["detector hit rate (build-roi metrics.json, simulated B-scans)"] = f"{m['overall']['hit_rate']:.1%}"
        except (OSError, ValueError, KeyError, TypeError):
            pass
    return out


def run_comparison(cfg: PipelineConfig, run_dir: str | Path, reward: str = "gain", epsilon: str = "decay",
                   force: bool = False, log: Callable[[str], None] | None = None,
                   methods: tuple[str, ...] = ("dqn", "sb3", "qlearning", "random", "heuristic", "raster")) -> dict:
    """Train what is missing and compare the methods on the held-out test sites (module doc).
    Returns the comparison dict that is written to ``agent/comparison.json``."""
    run_dir = Path(run_dir)
    say = log or (lambda msg: None)
    _check_agent_config(cfg.agent)
    inputs = upstream_inputs(run_dir)
    notes: list[str] = []
    trained: dict[str, dict] = {}
    cfg_peers = cfg
    for p in ("dqn", "qlearning", "sb3"):
        if p not in methods:
            continue
        if p == "sb3" and not sb3_available():
            notes.append(f"SB3 DQN skipped: {SB3_MISSING}")
            continue
        trained[p] = run_train_agent(cfg_peers, run_dir, p, reward, epsilon, force=force, log=say)
        if p == "dqn" and cfg.agent.total_episodes:
            # an episode budget: the peers get exactly the env steps our DQN took
            cfg_peers = replace(cfg, agent=replace(cfg.agent, total_steps=int(trained["dqn"]["steps"]),
                                                   total_episodes=0))

    from pipelines.survey import Perception

    perception = Perception.from_run(run_dir)
    env = make_env(cfg, run_dir, "test", reward, perception=perception)
    split = _test_split_name(run_dir)
    if split != "test":
        notes.append(f"the dataset has no test split: test sites come from the '{split}' split")
    a = cfg.agent
    policies: dict[str, Any] = {}
    for p in ("dqn", "sb3", "qlearning"):
        if p in trained:
            policies[p] = load_policy(agent_dir(run_dir, p, reward, epsilon), env, cfg)
    if "random" in methods:
        policies["random"] = RandomPolicy(seed=a.seed + 7)
    if "heuristic" in methods:
        policies["heuristic"] = SweepHeuristic(slow_ri=a.heuristic_slow_ri, pass_m=a.heuristic_pass_m,
                                               shift_m=a.heuristic_shift_m, declare_ri=a.heuristic_declare_ri)
    if "raster" in methods:
        policies["raster"] = RasterSurvey(spacing=a.raster_spacing, window=a.raster_window)
    results: dict[str, dict] = {}
    for key, pol in policies.items():
        say(f"evaluating {METHOD_LABELS[key]} on {len(env.sites)} {split} sites, {a.eval_episodes} episodes")
        results[key] = evaluate_policy(env, pol, a.eval_episodes, seed=a.eval_seed, name=key, log=say)
    notes.append(f"the raster runs lines {a.raster_spacing} m apart at the middle frequency and the fast speed, "
                 "processed offline ("
                 + (f"windows of {a.raster_window} traces at half-window strides" if a.raster_window > 0
                    else "whole-line B-scans")
                 + "); its battery may exceed the agent's capacity")
    notes.append("the learned policies act greedily (epsilon 0); training used the same env-step budget "
                 f"({a.total_steps} steps) for every learned method")
    methods_out = []
    for key, res in results.items():
        entry = {"key": key, "label": METHOD_LABELS[key], "summary": res["summary"],
                 "eval_seconds": res["seconds"]}
        if key in trained:
            entry["training_steps"] = trained[key].get("steps")
            entry["training_episodes"] = trained[key].get("episodes")
            entry["training_seconds"] = trained[key].get("timings", {}).get("train_s")
        methods_out.append(entry)
    result = {"run": run_dir.name, "test_split": split, "test_sites": len(env.sites),
              "eval_episodes": a.eval_episodes, "eval_seed": a.eval_seed, "reward": reward, "epsilon": epsilon,
              "inputs": inputs, "config": {"survey": config_dict(cfg.survey), "agent": config_dict(cfg.agent)},
              "methods": methods_out, "notes": notes, "diagnostics": _diagnostics(results, run_dir),
              "episodes": {k: r["episodes"] for k, r in results.items()}}
    out_dir = run_dir / AGENT_DIR
    out_dir.mkdir(parents=True, exist_ok=True)
    save_json(out_dir / COMPARISON_JSON, result)
    md = comparison_markdown(result)
    tmp = out_dir / f".{COMPARISON_MD}.part"
    tmp.write_text(md)
    os.replace(tmp, out_dir / COMPARISON_MD)
    _write_rows(out_dir / COMPARISON_CSV, results)
    say(f"wrote {out_dir / COMPARISON_JSON} and {COMPARISON_MD}")
    return result


def _write_rows(path: Path, results: dict) -> None:
    tmp = path.with_name(f".{path.name}.part")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["method", *ROW_FIELDS], extrasaction="ignore")
        w.writeheader()
        for key, res in results.items():
            for r in res["episodes"]:
                w.writerow({"method": key, **r})
    os.replace(tmp, path)
