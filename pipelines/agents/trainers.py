"""The train-agent stage's training loops, one per policy (DQN, tabular Q-learning,
stable-baselines3's DQN, random), with checkpoints, resume and the per-episode log; the
learning-curve figure (docs/design.md section 8)."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np

from pipelines.artefacts import (ArtefactError, save_json)
from pipelines.config import ConfigError

from .baselines import battery_used
from pipelines.layout import AGENT_MODEL, CHECKPOINTS_DIR, CHECKPOINT_STAGE, DQN_CHECKPOINT, EPISODES_CSV, Q_CHECKPOINT, Q_TABLE, SB3_CHECKPOINT, SB3_META

from .run_config import SB3_MISSING, discretiser_args, dqn_config, qlearning_config, sb3_available, sb3_kwargs

# --- logging helpers ------------------------------------------------------------------------

def episode_extra(info: dict, config) -> dict:
    dist, traces = float(info.get("distance_m", 0.0)), int(info.get("traces", 0))
    return {"success": bool(info.get("success", False)), "declared": bool(info.get("declared", False)),
            "distance": round(dist, 4), "traces": traces, "battery": round(battery_used(config, dist, traces), 5),
            "truncation_reason": info.get("truncation_reason") or ""}


def read_episodes(path: Path) -> list[dict]:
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

def check_checkpoint_stage(ckpt_dir: Path, key: dict, where: Path) -> list[str]:
    """Compare the checkpoint's stage.json with ``key`` (the resume key and ``inputs``, the
    upstream artefacts' sha256). Returns [] when they match (the training resumes), or the
    upstream artefacts that changed when only those differ: the checkpoint was trained on
    another dataset, RoI calibration or classifier and cannot be continued (nor restored by
    editing the config), so the caller starts over. Raises ArtefactError, naming the fields,
    when the config differs: that may be an accidental change, and --force is the explicit
    way to drop the training."""
    from .dqn import config_differences

    p = ckpt_dir / CHECKPOINT_STAGE
    if not p.exists():
        raise ArtefactError(f"{where}: checkpoint without its {CHECKPOINT_STAGE}; rerun with --force to start over")
    try:
        saved = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise ArtefactError(f"{p}: unreadable ({exc}); rerun with --force to start over") from exc
    if saved == key:
        return []
    if isinstance(saved.get("agent"), dict) and "epsilon_start" in saved["agent"]:
        raise ArtefactError(f"{where}: checkpoint written by an acgpr from before the [agent] section embedded "
                            "the algorithms' configs (agent.dqn, agent.qlearning); its training cannot resume here: "
                            "rerun with --force to start over (a finished run's model still loads for evaluation)")
    diffs = []
    for section in sorted((set(saved) | set(key)) - {"inputs"}):
        a, b = saved.get(section), key.get(section)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += [f"{section}.{d}" for d in config_differences(a, b, ignore=frozenset())]
        elif a != b:
            diffs.append(f"{section}: checkpoint {a!r}, current {b!r}")
    if diffs:
        raise ArtefactError(f"{where}: checkpoint from another config ({'; '.join(diffs)}); rerun with --force "
                            "to start over, or restore the config")
    old, new = saved.get("inputs") or {}, key.get("inputs") or {}
    return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))


# --- training loops ---------------------------------------------------------------------------

def _train_dqn(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    import torch

    from .dqn import config_differences, train_dqn
    from pipelines.config import DQNConfig

    dcfg = dqn_config(cfg, epsilon)
    ckpt = stage_dir / CHECKPOINTS_DIR / DQN_CHECKPOINT
    if resume and ckpt.exists():
        try:
            saved = torch.load(ckpt, map_location="cpu", weights_only=True)
            diffs = config_differences(DQNConfig.from_dict(saved["config"]).to_dict(), dcfg.to_dict())
        except Exception as exc:
            raise ArtefactError(f"{ckpt}: unreadable checkpoint ({type(exc).__name__}); rerun with --force") from exc
        if diffs:
            raise ArtefactError(f"{ckpt}: checkpoint from another config (DQN fields {'; '.join(diffs)}); rerun "
                                "with --force to start over")

    def cb(record, info, agent):
        extra = episode_extra(info, env.config)
        if callback is not None:
            callback({**record, **extra}, info, agent)
        return extra

    every = max(1, cfg.agent.checkpoint_every)
    res = train_dqn(env, dcfg, total_steps=dcfg.total_steps or None, episodes=dcfg.total_episodes or None,
                    callback=cb, checkpoint_dir=stage_dir / CHECKPOINTS_DIR, checkpoint_every=every, resume=resume,
                    log_path=stage_dir / EPISODES_CSV, print_every=0)
    res.agent.save(stage_dir / AGENT_MODEL, extra={"policy": "dqn", "epsilon": epsilon})
    if res.resumed_from_episode is not None:
        say(f"resumed from episode {res.resumed_from_episode}")
    return {"steps": res.agent.global_step, "episodes": res.agent.episode, "updates": res.agent.updates,
            "resumed_from_episode": res.resumed_from_episode, "outputs": [AGENT_MODEL],
            "network": dcfg.network, "dqn_config": dcfg.to_dict()}


def _train_qlearning(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    from .tabular import QLearningAgent, SurveyDiscretiser, load_q_table, save_q_table, train_q_learning

    qcfg = qlearning_config(cfg, epsilon)
    disc_args = discretiser_args(cfg, env)
    agent = QLearningAgent(env.action_space, qcfg, SurveyDiscretiser(env.observation_space, **disc_args))
    ckpt = stage_dir / CHECKPOINTS_DIR / Q_CHECKPOINT
    log_path = stage_dir / EPISODES_CSV
    resumed = None
    train_time = 0.0
    if resume and ckpt.exists():
        agent.table, meta = load_q_table(ckpt)
        agent.global_step, agent.episode = int(meta["global_step"]), int(meta["episode"])
        agent.rng.bit_generator.state = meta["rng"]
        train_time = float(meta["train_time"])
        resumed = agent.episode
    elif log_path.exists():
        log_path.unlink()
    t0 = time.perf_counter()

    def save(path: Path) -> None:
        save_q_table(path, agent, {"global_step": agent.global_step, "episode": agent.episode,
                                   "rng": agent.rng.bit_generator.state, "discretiser": disc_args,
                                   "train_time": train_time + time.perf_counter() - t0,
                                   "n_actions": agent.n_actions, "config": qcfg.to_dict()})

    def survey_columns(record: dict, info: dict, a) -> dict | None:
        record.update(episode_extra(info, env.config), states=len(a.table))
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


# SB3's DQN counts its env steps in ``num_timesteps`` (public) and its training/target-update
# schedule in ``_n_calls`` (private, no setter): a resume must restore both or the target
# updates shift phase. The two helpers keep that private name in one place and fail clearly
# should a future SB3 drop it.
def _sb3_calls(model) -> int:
    if not hasattr(model, "_n_calls"):
        raise ArtefactError("this stable-baselines3 DQN keeps no _n_calls counter: its checkpoints cannot be "
                            "resumed exactly; rerun with --force")
    return int(model._n_calls)


def _restore_sb3_counters(model, num_timesteps: int, n_calls: int) -> None:
    _sb3_calls(model)
    model.num_timesteps = num_timesteps
    model._n_calls = n_calls


def _train_sb3(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    if not sb3_available():
        raise ArtefactError(f"policy 'sb3': {SB3_MISSING}")
    import stable_baselines3

    from .episodes import EpisodeLog

    kwargs = sb3_kwargs(cfg, epsilon)
    budget = cfg.agent.total_steps
    if not budget:
        raise ConfigError("policy 'sb3' needs agent.total_steps > 0 (SB3 counts env steps)")
    model = _sb3_model(cfg, env, kwargs)
    run = _SB3Run(model, stage_dir / CHECKPOINTS_DIR / SB3_CHECKPOINT, EpisodeLog(stage_dir / EPISODES_CSV), kwargs)
    resumed = run.resume_or_start_fresh(resume)
    remaining = budget - int(model.num_timesteps)
    try:
        if remaining > 0:
            logger = _sb3_episode_logger(run, env.config, cfg.agent.checkpoint_every, cfg.agent.total_episodes or None,
                                         callback)
            model.learn(total_timesteps=remaining, reset_num_timesteps=resumed is None, callback=logger)
    except KeyboardInterrupt:
        run.save()
        raise
    run.save()
    _save_sb3_model(stage_dir, model, kwargs)
    if resumed is not None:
        say(f"resumed from episode {resumed}")
    return {"steps": int(model.num_timesteps), "episodes": run.episode, "resumed_from_episode": resumed,
            "outputs": [AGENT_MODEL, SB3_META], "sb3_version": stable_baselines3.__version__}


def _sb3_model(cfg, env, kwargs: dict):
    """stable-baselines3's DQN ("MultiInputPolicy", ``kwargs``) on the registered survey env
    with ``env``'s sites, config and perception, its logger keeping values in memory only."""
    import gymnasium as gym
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import Logger

    from pipelines.survey import ENV_ID

    # the registered id, unchanged: gym.make passes the sites, config and perception through
    genv = gym.make(ENV_ID, sites=env.sites, config=env.config, perception=env.perception)
    model = DQN("MultiInputPolicy", genv, device=cfg.agent.device if cfg.agent.device != "auto" else "auto",
                verbose=0, **kwargs)
    # SB3's default logger makes an empty tempdir/SB3-<time> folder per learn() call: keep its
    # values in memory only (the episode logger reads train/loss from them)
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


class _SB3Run:
    """One run of an SB3 DQN's training: its checkpoint file and episode log, the finished
    episodes and training seconds (over all runs, resumed ones included) and this run's clock."""

    def __init__(self, model, ckpt: Path, log, kwargs: dict):
        self.model, self.ckpt, self.log, self.kwargs = model, ckpt, log, kwargs
        self.episode, self.train_time = 0, 0.0
        self.t0 = time.perf_counter()

    def resume_or_start_fresh(self, resume: bool) -> int | None:
        """Restore the policy, optimiser, SB3's counters and ours from the checkpoint (with
        ``resume`` and a checkpoint) and keep its logged episodes; else delete an old log.
        Returns the episode resumed from, or None."""
        import torch

        resumed = None
        if resume and self.ckpt.exists():
            try:
                saved = torch.load(self.ckpt, map_location="cpu", weights_only=True)
                self.model.policy.load_state_dict(saved["policy"])
                self.model.policy.optimizer.load_state_dict(saved["optimizer"])
            except Exception as exc:
                raise ArtefactError(f"{self.ckpt}: unreadable or incompatible SB3 checkpoint "
                                    f"({type(exc).__name__}); rerun with --force") from exc
            _restore_sb3_counters(self.model, int(saved["num_timesteps"]), int(saved["n_calls"]))
            self.episode, self.train_time = int(saved["episode"]), float(saved["train_time"])
            resumed = self.episode
            self.log.restore(self.episode)
        elif self.log.path.exists():
            self.log.path.unlink()
        self.t0 = time.perf_counter()
        return resumed

    def seconds(self) -> float:
        """Training seconds so far, earlier runs included."""
        return self.train_time + time.perf_counter() - self.t0

    def save(self) -> None:
        """The checkpoint (policy, optimiser, SB3's step and call counters, ours), atomically."""
        import torch

        model = self.model
        self.ckpt.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.ckpt.with_name(self.ckpt.name + ".tmp")
        torch.save({"policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
                    "num_timesteps": int(model.num_timesteps), "n_calls": _sb3_calls(model),
                    "episode": self.episode, "train_time": self.seconds(),
                    "kwargs": json.dumps(self.kwargs)}, tmp)
        os.replace(tmp, self.ckpt)


def _sb3_episode_logger(run: _SB3Run, env_config, checkpoint_every: int, budget_episodes: int | None, callback):
    """An SB3 callback that logs every finished episode as :func:`~pipelines.agents.dqn.train_dqn`
    does (loss: the mean of SB3's train/loss values; plus :func:`episode_extra`), checkpoints
    every ``checkpoint_every`` episodes and stops training after ``budget_episodes`` (None: no
    limit) or when ``callback`` raises StopTraining."""
    from stable_baselines3.common.callbacks import BaseCallback

    from .episodes import finish_episode

    class EpisodeLogger(BaseCallback):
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
            episode = run.episode + 1  # claimed by a checkpoint only once it is logged
            record = {"episode": episode, "step": int(self.model.num_timesteps), "return": self.ret,
                      "length": self.len, "epsilon": float(self.model.exploration_rate),
                      "loss": float(np.mean(self.losses)) if self.losses else math.nan,
                      **episode_extra(info, env_config), "time_s": round(run.seconds(), 3)}
            self.ret, self.len, self.losses = 0.0, 0, []
            go = not finish_episode(record, info, (), self.model, callback, [], run.log)  # SB3 keeps no history here
            run.episode = episode
            if run.episode % checkpoint_every == 0:
                run.save()
            if budget_episodes is not None and run.episode >= budget_episodes:
                go = False
            return go

    return EpisodeLogger()


def _save_sb3_model(stage_dir: Path, model, kwargs: dict) -> None:
    """The trained policy's weights (AGENT_MODEL) and what made them (SB3_META), atomically."""
    import stable_baselines3
    import torch

    tmp = stage_dir / f".{AGENT_MODEL}.part"
    torch.save(model.policy.state_dict(), tmp)
    os.replace(tmp, stage_dir / AGENT_MODEL)
    save_json(stage_dir / SB3_META, {"algorithm": "stable_baselines3.DQN", "policy": "MultiInputPolicy",
                                     "kwargs": kwargs, "version": stable_baselines3.__version__,
                                     "num_timesteps": int(model.num_timesteps)})


def _train_random(cfg, env, stage_dir: Path, epsilon: str, resume: bool, say, callback) -> dict:
    from .episodes import StopTraining
    from .random_agent import run_random

    budget = cfg.agent.total_steps or None
    budget_eps = cfg.agent.total_episodes or 10 ** 9
    log_path = stage_dir / EPISODES_CSV
    if log_path.exists():
        log_path.unlink()

    def cb(record, info, agent):
        extra = episode_extra(info, env.config)
        if callback is not None:
            callback({**record, **extra}, info, agent)
        if budget is not None and agent.global_step >= budget:
            raise StopTraining
        return extra

    res = run_random(env, episodes=budget_eps, seed=cfg.agent.seed, callback=cb, log_path=log_path)
    return {"steps": res.agent.global_step, "episodes": res.agent.episode, "resumed_from_episode": None,
            "outputs": []}


TRAINERS = {"dqn": _train_dqn, "qlearning": _train_qlearning, "sb3": _train_sb3, "random": _train_random}


