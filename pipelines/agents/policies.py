"""Trained survey policies loaded back from a train-agent stage directory, for evaluation."""

from __future__ import annotations

import json
from pathlib import Path


from pipelines.artefacts import (ArtefactError)
from pipelines.config import PipelineConfig

from .evaluate import AgentPolicy, SB3Policy
from pipelines.layout import AGENT_MODEL, Q_TABLE, SB3_META

#: the comparison's methods: the trained ones (:func:`load_policy`), then the hand-written ones (:func:`baseline_policy`)
LEARNED_METHODS = ("dqn", "sb3", "qlearning")
BASELINE_METHODS = ("random", "heuristic", "raster")

# --- loading trained policies -----------------------------------------------------------------

def load_policy(stage_dir: str | Path, env, cfg: PipelineConfig | None = None):
    """The trained policy of a train-agent output directory, as an evaluation policy
    (greedy): DQN, SB3 or Q-learning; ArtefactError when it is missing or unreadable."""
    stage_dir = Path(stage_dir)
    policy = stage_dir.name.split("-", 1)[0]
    base = getattr(env, "unwrapped", env)
    if policy == "dqn":
        from .dqn import DQNAgent

        path = stage_dir / AGENT_MODEL
        if not path.exists():
            raise ArtefactError(f"{path}: no trained DQN; run `acgpr train-agent --policy dqn` first")
        try:
            agent = DQNAgent.from_checkpoint(path, base.observation_space, base.action_space, device="cpu")
        except (ValueError, KeyError, RuntimeError) as exc:
            raise ArtefactError(f"{path}: not a usable DQN checkpoint ({exc})") from exc
        return AgentPolicy(agent, 0.0, name="dqn")
    if policy == "qlearning":
        from .tabular import QLearningAgent, QLearningConfig, SurveyDiscretiser, load_q_table

        path = stage_dir / Q_TABLE
        if not path.exists():
            raise ArtefactError(f"{path}: no Q-table; run `acgpr train-agent --policy qlearning` first")
        table, meta = load_q_table(path)
        disc = SurveyDiscretiser(base.observation_space, **{k: tuple(v) if isinstance(v, list) else v
                                                           for k, v in meta["discretiser"].items()})
        agent = QLearningAgent(base.action_space, QLearningConfig.from_dict(meta["config"]), disc)
        agent.table = table
        return AgentPolicy(agent, 0.0, name="qlearning")
    if policy == "sb3":
        import gymnasium as gym
        import torch
        from stable_baselines3 import DQN

        from pipelines.survey import ENV_ID

        path, meta_path = stage_dir / AGENT_MODEL, stage_dir / SB3_META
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


def baseline_policy(method: str, agent):
    """The hand-written evaluation policy ``method`` ("random", "heuristic", "raster") built
    from the ``[agent]`` section ``agent`` (a :class:`pipelines.config.AgentConfig`)."""
    from .baselines import RandomPolicy, RasterSurvey, SweepHeuristic

    if method == "random":
        return RandomPolicy(seed=agent.seed + 7)
    if method == "heuristic":
        return SweepHeuristic(slow_ri=agent.heuristic_slow_ri, pass_m=agent.heuristic_pass_m,
                              shift_m=agent.heuristic_shift_m, declare_ri=agent.heuristic_declare_ri)
    if method == "raster":
        return RasterSurvey(spacing=agent.raster_spacing, window=agent.raster_window)
    raise ValueError(f"unknown method '{method}' (known: {', '.join(LEARNED_METHODS + BASELINE_METHODS)})")
