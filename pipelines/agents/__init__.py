"""Survey agents (docs/design.md section 8): the paper's DQN (Algorithm 1, Tables II-III) with Double-DQN
and dueling options, tabular Q-learning over a discretised state, and a uniform random policy.

Every agent has ``act(obs, epsilon) -> action`` and works on any Gymnasium env with a Discrete
action space and a Box (vector or image), Discrete or Dict (one image + vectors) observation,
the survey env's ``{"bscan": (1, 64, 64), "platform": (d,)}`` included. Training functions log
one record per episode (return, length, epsilon, mean loss, ...) and take an episode callback.

    from pipelines.agents import DQNConfig, train_dqn, evaluate_agent
    result = train_dqn(env, DQNConfig(), total_steps=100_000, checkpoint_dir="runs/dqn")
    evaluate_agent(env, result.agent, episodes=20).mean()

Names are imported on first use, so ``import pipelines.agents.settings`` (the configs, which
:mod:`pipelines.config` embeds) does not import torch.
"""

from importlib import import_module

#: public name -> the submodule that defines it
_EXPORTS = {
    "CHECKPOINT_NAME": "dqn", "LOG_NAME": "dqn", "DQNAgent": "dqn", "TrainResult": "dqn",
    "evaluate_agent": "dqn", "td_target": "dqn", "train_dqn": "dqn",
    "DQNConfig": "settings", "EpsilonSchedule": "settings", "QLearningConfig": "settings",
    "PAPER_EPISODES": "settings",
    "EpisodeLog": "episodes", "StopTraining": "episodes", "finish_episode": "episodes",
    "QHead": "networks", "QNetwork": "networks", "count_parameters": "networks", "make_q_network": "networks",
    "obs_to_tensor": "networks", "paper_flatten_size": "networks",
    "RandomAgent": "random_agent", "RandomResult": "random_agent", "run_random": "random_agent",
    "Batch": "replay", "ReplayMemory": "replay",
    "QLearningAgent": "tabular", "SurveyDiscretiser": "tabular", "TabularResult": "tabular",
    "default_discretiser": "tabular", "train_q_learning": "tabular",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'pipelines.agents' has no attribute '{name}'")
    value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value
