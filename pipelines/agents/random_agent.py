"""Uniform random policy with the agents' interface (``act(obs, epsilon)``; a training loop
that only plays and logs): the paper's epsilon = 1 case without the learning, and the floor
every learned agent must beat."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from .episodes import EpisodeCallback, EpisodeLog, finish_episode


class RandomAgent:
    """Uniform over a Discrete action space, seeded; ignores the observation and epsilon."""

    def __init__(self, action_space: spaces.Discrete, seed: int = 0):
        if not isinstance(action_space, spaces.Discrete):
            raise TypeError(f"RandomAgent needs a Discrete action space, got {action_space!r}")
        self.n_actions = int(action_space.n)
        self.action_start = int(action_space.start)
        self.rng = np.random.default_rng(seed)
        self.global_step = 0
        self.episode = 0

    def act(self, obs: Any = None, epsilon: float | None = None) -> int:
        return int(self.rng.integers(self.n_actions)) + self.action_start


@dataclass
class RandomResult:
    agent: RandomAgent
    history: list[dict] = field(default_factory=list)

    @property
    def returns(self) -> np.ndarray:
        return np.array([h["return"] for h in self.history], dtype=np.float64)


def run_random(env, episodes: int = 100, seed: int = 0, callback: EpisodeCallback | None = None,
               log_path: str | Path | None = None, info_keys: tuple[str, ...] = ()) -> RandomResult:
    """Play ``episodes`` random episodes and log the same per-episode record as
    :func:`pipelines.agents.dqn.train_dqn` (epsilon 1, loss NaN); first reset with ``seed``."""
    agent = RandomAgent(env.action_space, seed)
    log = EpisodeLog(None if log_path is None else Path(log_path))
    history: list[dict] = []
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    while agent.episode < episodes:
        ep_return, ep_len = 0.0, 0
        terminated = truncated = False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(agent.act(obs))
            ep_return += float(reward)
            ep_len += 1
            agent.global_step += 1
        agent.episode += 1
        record = {"episode": agent.episode, "step": agent.global_step, "return": ep_return, "length": ep_len,
                  "epsilon": 1.0, "loss": float("nan"), "updates": 0, "terminated": bool(terminated),
                  "truncated": bool(truncated), "time_s": round(time.perf_counter() - t0, 3)}
        if finish_episode(record, info, info_keys, agent, callback, history, log):
            break
        obs, info = env.reset()
    return RandomResult(agent, history)
