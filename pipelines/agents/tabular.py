"""Tabular Q-learning over a small discretised state: the paper's comparison baseline
(section V-B, Fig. 10 (d): "a Q-Learning-based method ... considering a fairly small state
space").

Watkins' update, with the same bootstrap rule as the DQN (only ``terminated`` stops it):

    Q(s, a) <- Q(s, a) + lr * (r + gamma * (1 - terminated) * max_a' Q(s', a') - Q(s, a))

States come from ``discretise(obs) -> int``. For a Discrete observation space the identity is
the default; for the survey env's Dict observation :class:`SurveyDiscretiser` is (a coarse
position grid x battery bins x the current configuration x whether the RoI reward is above a
threshold). Unvisited states have Q = 0 (the table is a dict, grown as states are met; ties in
the greedy choice are broken uniformly at random, so an untrained table acts randomly).
Exploration uses the DQN's schedule type (:class:`pipelines.config.EpsilonSchedule`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from gymnasium import spaces

from .episodes import EpisodeCallback, EpisodeLog, finish_episode
from pipelines.config import QLearningConfig


class SurveyDiscretiser:
    """Default discretiser of the survey env's Dict observation ``{"bscan", "platform"}``.

    state = (position cell, battery bin, configuration, RoI flag) flattened to one int:

    - position: ``platform[position_slice]`` (x, y) on a ``grid x grid`` lattice between
      ``position_low`` and ``position_high`` (default: the platform Box's bounds of those
      entries where finite, else [0, 1]);
    - battery: ``platform[battery_index]`` in ``battery_bins`` equal bins of [0, 1];
    - configuration: argmax of ``platform[config_slice]`` (the one-hot); ``n_configs`` values;
    - RoI flag: whether the current RoI reward is above ``roi_threshold``. The reward is read
      from ``info[roi_info_key]`` when the env puts it there (the training loop passes ``info``
      because this class sets ``wants_info``), else computed as ``roi_fn(obs)`` when given, else
      the flag is 0.

    ``fields`` (the env's ``platform_fields``, e.g. :attr:`pipelines.survey.SurveyEnv.platform_fields`)
    addresses the vector by name: position = "x", "y", battery = "battery", configuration = the
    "freq_*" one-hot (``n_configs`` = their count); :meth:`for_env` passes them. Without
    ``fields`` the slices say where they are; their defaults, platform = [x, y, battery, one-hot
    configuration (n_configs), ...], suit a plain Dict env, not the survey env (whose time and
    line length come before the one-hot). ``n_states`` = grid^2 x battery_bins x n_configs x 2
    (288 with the defaults grid 4, battery_bins 3, n_configs 3). The RoI reward is read from
    ``info["r_i"]`` by default, the key the survey env publishes.
    """

    wants_info = True

    def __init__(self, observation_space: spaces.Dict | None = None, grid: int = 4, battery_bins: int = 3,
                 n_configs: int = 3, roi_threshold: float = 0.5, roi_info_key: str = "r_i",
                 roi_fn: Callable[[Any], float] | None = None, platform_key: str = "platform",
                 position_slice: tuple[int, int] = (0, 2), battery_index: int = 2,
                 config_slice: tuple[int, int] | None = None,
                 position_low: tuple[float, float] | None = None, position_high: tuple[float, float] | None = None,
                 fields: tuple[str, ...] | None = None):
        if fields is not None:
            fields = tuple(str(f) for f in fields)
            missing = [f for f in ("x", "y", "battery") if f not in fields]
            configs = [i for i, f in enumerate(fields) if f.startswith("freq_")]
            if missing or not configs:
                raise ValueError(f"platform fields {fields} lack {', '.join(missing) or 'a freq_* one-hot'}")
            if fields.index("y") != fields.index("x") + 1 or configs != list(range(configs[0], configs[-1] + 1)):
                raise ValueError(f"platform fields {fields}: x, y and the freq_* one-hot must be contiguous")
            position_slice = (fields.index("x"), fields.index("x") + 2)
            battery_index = fields.index("battery")
            config_slice = (configs[0], configs[-1] + 1)
            n_configs = len(configs)
        self.fields = fields
        self.grid, self.battery_bins, self.n_configs = int(grid), int(battery_bins), int(n_configs)
        self.roi_threshold, self.roi_info_key, self.roi_fn = float(roi_threshold), roi_info_key, roi_fn
        self.platform_key = platform_key
        self.position_slice = slice(*position_slice)
        self.battery_index = int(battery_index)
        self.config_slice = slice(*(config_slice or (battery_index + 1, battery_index + 1 + self.n_configs)))
        low, high = np.zeros(2), np.ones(2)
        if observation_space is not None:
            box = observation_space.spaces[platform_key]
            bl = np.asarray(box.low, np.float64).reshape(-1)[self.position_slice]
            bh = np.asarray(box.high, np.float64).reshape(-1)[self.position_slice]
            ok = np.isfinite(bl) & np.isfinite(bh) & (bh > bl)
            low, high = np.where(ok, bl, low), np.where(ok, bh, high)
        self.low = np.asarray(position_low if position_low is not None else low, np.float64)
        self.high = np.asarray(position_high if position_high is not None else high, np.float64)

    @classmethod
    def for_env(cls, env, **kwargs) -> "SurveyDiscretiser":
        """The discretiser of ``env``'s observation, its platform vector addressed by
        ``env.platform_fields``."""
        return cls(env.observation_space, fields=tuple(env.platform_fields), **kwargs)

    @property
    def n_states(self) -> int:
        return self.grid * self.grid * self.battery_bins * self.n_configs * 2

    def __call__(self, obs: Any, info: dict | None = None) -> int:
        p = np.asarray(obs[self.platform_key], np.float64).reshape(-1)
        frac = (p[self.position_slice] - self.low) / (self.high - self.low)
        cell = np.clip((frac * self.grid).astype(int), 0, self.grid - 1)
        pos = int(cell[0]) * self.grid + int(cell[1])
        bat = int(np.clip(int(p[self.battery_index] * self.battery_bins), 0, self.battery_bins - 1))
        cfg = int(np.argmax(p[self.config_slice])) % self.n_configs
        if info is not None and self.roi_info_key in info:
            score = float(info[self.roi_info_key])
        elif self.roi_fn is not None:
            score = float(self.roi_fn(obs))
        else:
            score = -math.inf
        roi = int(score > self.roi_threshold)
        return ((pos * self.battery_bins + bat) * self.n_configs + cfg) * 2 + roi


def default_discretiser(observation_space: spaces.Space) -> Callable[..., int]:
    """Identity for Discrete spaces, :class:`SurveyDiscretiser` for a Dict with "platform";
    anything else needs an explicit ``discretise``."""
    if isinstance(observation_space, spaces.Discrete):
        start = int(observation_space.start)
        return lambda obs: int(obs) - start
    if isinstance(observation_space, spaces.Dict) and "platform" in observation_space.spaces:
        return SurveyDiscretiser(observation_space)
    raise ValueError(f"no default discretiser for {observation_space!r}: pass discretise(obs) -> int")


class QLearningAgent:
    """A Q-table ``{state: np.ndarray(|A|)}`` with epsilon-greedy acting and Watkins' update."""

    def __init__(self, action_space: spaces.Discrete, config: QLearningConfig = QLearningConfig(),
                 discretise: Callable[..., int] | None = None, observation_space: spaces.Space | None = None):
        if not isinstance(action_space, spaces.Discrete):
            raise TypeError(f"Q-learning needs a Discrete action space, got {action_space!r}")
        self.config = config
        self.n_actions = int(action_space.n)
        self.action_start = int(action_space.start)
        if discretise is None:
            if observation_space is None:
                raise ValueError("give discretise or observation_space")
            discretise = default_discretiser(observation_space)
        self.discretise = discretise
        self.wants_info = bool(getattr(discretise, "wants_info", False))
        self.table: dict[int, np.ndarray] = {}
        self.rng = np.random.default_rng(config.seed)
        self.global_step = 0
        self.episode = 0

    def state(self, obs: Any, info: dict | None = None) -> int:
        return int(self.discretise(obs, info) if self.wants_info else self.discretise(obs))

    def row(self, s: int) -> np.ndarray:
        r = self.table.get(s)
        if r is None:
            r = self.table[s] = np.full(self.n_actions, self.config.initial_q, np.float64)
        return r

    def greedy(self, s: int) -> int:
        q = self.row(s)
        best = np.flatnonzero(q == q.max())
        return int(best[0] if len(best) == 1 else self.rng.choice(best))

    def act_state(self, s: int, epsilon: float | None = None) -> int:
        """Epsilon-greedy env action in discrete state ``s``; ``epsilon`` None = the schedule's."""
        eps = self.config.epsilon.value(self.global_step, self.episode) if epsilon is None else float(epsilon)
        if eps > 0.0 and self.rng.random() < eps:
            return int(self.rng.integers(self.n_actions)) + self.action_start
        return self.greedy(s) + self.action_start

    def act(self, obs: Any, epsilon: float | None = None, info: dict | None = None) -> int:
        """Epsilon-greedy env action for an observation (``info`` feeds a discretiser that
        ``wants_info``)."""
        return self.act_state(self.state(obs, info), epsilon)

    def update(self, s: int, a: int, r: float, s_next: int, terminated: bool) -> float:
        """One Watkins update (a 0-based); returns the TD error."""
        target = r + (0.0 if terminated else self.config.gamma * float(self.row(s_next).max()))
        q = self.row(s)
        td = target - q[a]
        q[a] += self.config.learning_rate * td
        return float(td)

    def policy(self) -> dict[int, int]:
        """Greedy action (0-based, first maximum) of every visited state."""
        return {s: int(np.argmax(q)) for s, q in self.table.items()}


@dataclass
class TabularResult:
    agent: QLearningAgent
    history: list[dict] = field(default_factory=list)

    @property
    def returns(self) -> np.ndarray:
        return np.array([h["return"] for h in self.history], dtype=np.float64)


def train_q_learning(env, config: QLearningConfig = QLearningConfig(), episodes: int | None = 1000,
                     discretise: Callable[..., int] | None = None, callback: EpisodeCallback | None = None,
                     log_path: str | Path | None = None, info_keys: tuple[str, ...] = (),
                     total_steps: int | None = None, agent: QLearningAgent | None = None,
                     on_episode: Callable[[QLearningAgent], None] | None = None) -> TabularResult:
    """Tabular Q-learning on ``env`` for ``episodes`` episodes (None: no limit) or until
    ``total_steps`` (None: no limit; at least one of the two must be set). Logs the same
    per-episode record as :func:`pipelines.agents.dqn.train_dqn` (``loss`` = mean squared TD
    error); each run of episodes starts with ``env.reset(seed=config.seed + agent.episode)``.

    agent: continue this agent (e.g. restored from a checkpoint: table, step and episode
    counters, rng) instead of a fresh one; the log at ``log_path`` is then cut back to its
    episodes and continued, and those earlier records start the history.
    on_episode(agent): called after every logged episode (e.g. to save a checkpoint).
    An episode cut by ``total_steps`` is not logged."""
    if episodes is None and total_steps is None:
        raise ValueError("train_q_learning needs episodes or total_steps")
    if agent is None:
        if discretise is None and getattr(env, "platform_fields", None) is not None:
            discretise = SurveyDiscretiser.for_env(env)
        agent = QLearningAgent(env.action_space, config, discretise, env.observation_space)
    log = EpisodeLog(None if log_path is None else Path(log_path))
    history: list[dict] = log.restore(agent.episode) if agent.episode else []
    time_offset = float(history[-1]["time_s"]) if history else 0.0

    def budget_left() -> bool:
        return ((episodes is None or agent.episode < episodes)
                and (total_steps is None or agent.global_step < total_steps))

    t0 = time.perf_counter()
    obs, info = env.reset(seed=config.seed + agent.episode)
    s = agent.state(obs, info)
    while budget_left():
        ep_return, ep_len, sq = 0.0, 0, []
        while True:
            epsilon = config.epsilon.value(agent.global_step, agent.episode)
            action = agent.act_state(s, epsilon)
            obs, reward, terminated, truncated, info = env.step(action)
            s_next = agent.state(obs, info)
            td = agent.update(s, action - agent.action_start, float(reward), s_next, bool(terminated))
            sq.append(td * td)
            s = s_next
            ep_return += float(reward)
            ep_len += 1
            agent.global_step += 1
            if terminated or truncated or (total_steps is not None and agent.global_step >= total_steps):
                break
        if not (terminated or truncated):
            break  # step budget hit mid-episode: not logged
        agent.episode += 1
        record = {"episode": agent.episode, "step": agent.global_step, "return": ep_return, "length": ep_len,
                  "epsilon": epsilon, "loss": float(np.mean(sq)), "updates": agent.global_step,
                  "terminated": bool(terminated), "truncated": bool(truncated),
                  "time_s": round(time_offset + time.perf_counter() - t0, 3)}
        try:
            stop = finish_episode(record, info, info_keys, agent, callback, history, log)
        except KeyboardInterrupt:
            agent.episode -= 1  # not logged: a checkpoint made now claims the logged episodes (and every step)
            raise
        if on_episode is not None:
            on_episode(agent)
        if stop:
            break
        obs, info = env.reset()
        s = agent.state(obs, info)
    return TabularResult(agent, history)


def save_q_table(path, agent: "QLearningAgent", meta: dict) -> None:
    """Write ``agent``'s table (visited states and their Q rows) and ``meta`` (JSON-able) as an
    .npz (atomic; loads with ``allow_pickle=False``)."""
    import json

    from pipelines.artefacts import save_npz

    states = np.array(sorted(agent.table), dtype=np.int64)
    q = np.stack([agent.table[int(s)] for s in states]) if len(states) else np.zeros((0, agent.n_actions))
    save_npz(path, states=states, q=q, meta=np.array(json.dumps(meta)))


def load_q_table(path) -> tuple[dict[int, np.ndarray], dict]:
    """(table, meta) of a :func:`save_q_table` file; ArtefactError naming it when unreadable."""
    import json

    from pipelines.artefacts import ArtefactError, load_npz

    z = load_npz(path, required=("states", "q", "meta"))
    try:
        meta = json.loads(str(z["meta"]))
    except ValueError as exc:
        raise ArtefactError(f"{path}: the Q-table's meta is not JSON ({exc})") from exc
    if z["q"].ndim != 2 or len(z["q"]) != len(z["states"]):
        raise ArtefactError(f"{path}: {len(z['states'])} states but Q rows of shape {z['q'].shape}")
    return {int(s): row.astype(np.float64).copy() for s, row in zip(z["states"], z["q"])}, meta

