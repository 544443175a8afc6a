"""Survey agents (docs/design.md section 8): the paper's DQN (Algorithm 1, Tables II-III) with Double-DQN
and dueling options, tabular Q-learning over a discretised state, and a uniform random policy.

Every agent has ``act(obs, epsilon) -> action`` and works on any Gymnasium env with a Discrete
action space and a Box (vector or image), Discrete or Dict (one image + vectors) observation,
the survey env's ``{"bscan": (1, 64, 64), "platform": (d,)}`` included. Training functions log
one record per episode (return, length, epsilon, mean loss, ...) and take an episode callback.

    from pipelines.config import DQNConfig
    from pipelines.agents import train_dqn, evaluate_agent
    result = train_dqn(env, DQNConfig(), total_steps=100_000, checkpoint_dir="runs/dqn")
    evaluate_agent(env, result.agent, episodes=20).mean()

The algorithms' configs (:class:`~pipelines.config.DQNConfig`, ``QLearningConfig``,
``EpsilonSchedule``) live in the settings layer, :mod:`pipelines.config`.
"""

from pipelines.agents.dqn import CHECKPOINT_NAME, LOG_NAME, DQNAgent, TrainResult, evaluate_agent, td_target, train_dqn
from pipelines.agents.episodes import EpisodeLog, StopTraining, finish_episode
from pipelines.agents.networks import QHead, QNetwork, count_parameters, make_q_network, obs_to_tensor, paper_flatten_size
from pipelines.agents.random_agent import RandomAgent, RandomResult, run_random
from pipelines.agents.replay import Batch, ReplayMemory
from pipelines.agents.tabular import QLearningAgent, SurveyDiscretiser, TabularResult, default_discretiser, train_q_learning

__all__ = ["CHECKPOINT_NAME", "LOG_NAME", "DQNAgent", "TrainResult", "evaluate_agent", "td_target", "train_dqn",
           "EpisodeLog", "StopTraining", "finish_episode", "QHead", "QNetwork", "count_parameters",
           "make_q_network", "obs_to_tensor", "paper_flatten_size", "RandomAgent", "RandomResult", "run_random",
           "Batch", "ReplayMemory", "QLearningAgent", "SurveyDiscretiser", "TabularResult", "default_discretiser",
           "train_q_learning"]
