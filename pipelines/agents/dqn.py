"""Deep Q-network (the paper's Algorithm 1) with Double-DQN and dueling options, CleanRL style:
every hyperparameter is a field of :class:`DQNConfig`, and the training loop (:func:`train_dqn`'s
``_train_loop``) reads top to bottom.

Algorithm 1, as implemented:

1. replay memory D of capacity L (:class:`pipelines.agents.replay.ReplayMemory`);
2-3. evaluation network Q(theta) and target network Q^(theta^ = theta);
per step: epsilon-greedy action (line 7-8), env step, store (s, a, r, s', terminated) (line 12),
every ``train_frequency`` steps (the paper: every step) sample B transitions (line 13) and take
one Adam step on the TD loss (15) with the target of line 15

    y = r + gamma * (1 - terminated) * max_a' Q^(s', a')

and every H steps copy theta into theta^ (line 18).

**Bootstrapping.** Gymnasium separates ``terminated`` (the MDP reached a terminal state: the
survey agent declared a detection) from ``truncated`` (a time/battery/area limit cut the episode
short). Only ``terminated`` zeroes the bootstrap term; a truncated transition is stored with
``terminated=False`` and its ``next_obs`` is the real final observation returned by
``env.step`` (the next episode's reset observation never enters a transition). Algorithm 1's
"if terminal s_{j+1}" is the ``terminated`` flag.

**Double DQN** (van Hasselt et al. 2016, beyond the paper): the online network picks the next
action, the target network values it: y = r + gamma (1 - terminated) Q^(s', argmax_a' Q(s', a')).

**n-step returns** (``DQNConfig.n_step``, beyond the paper; Sutton 1988, as in Rainbow): the
stored transition of step t is (s_t, a_t, r_t + gamma r_{t+1} + ... + gamma^(k-1) r_{t+k-1},
s_{t+k}, terminated, gamma^k) with k = n, or fewer at an episode's end (the remaining
steps; the bootstrap from the real final observation stays on a truncation and is dropped
on a termination, as for one step). The exploratory actions inside the k steps are not
corrected for (the usual uncorrected n-step DQN). n = 1 is Algorithm 1 exactly.

**Counterfactual declarations** (``DQNConfig.counterfactual_declare``, beyond the paper). The
survey agent's "declare" is a *stopping* action: it ends the episode with a reward that
depends on the current state alone (success bonus or failure penalty for the current
window's RoI and material). Choosing when to declare is an optimal-stopping problem, and
as in Q-learning for optimal stopping (Tsitsiklis and Van Roy 1999), where the stopping
payoff is observed at every visited state, the simulator reports the payoff a declaration
would earn (``info["declare_reward"]``). With the option on, every env step in which the
agent moved also stores the terminal transition (s, declare, that payoff, s, terminated=True)
(no bootstrap: s' is not used). Q(s, declare) is then learned from every visited state
instead of from the few random declarations epsilon-greedy makes (measured on the survey:
9 random declarations per 100 training episodes, none successful). It uses ground truth at
training time only, as every reward does; acting never sees it.

**Epsilon schedules**: :class:`~pipelines.config.EpsilonSchedule` (decay, fixed, random, linear).

**Target update unit.** Table III ("number of time steps before the target network is updated")
and Algorithm 1 line 18 ("every H steps") say steps; section IV-B's text says "after every H
episodes" (as the tutorial template does). ``paper()`` follows the table and the algorithm
(``target_update_unit="step"``); ``"episode"`` is available.

**Checkpoints** (``torch.save``, loadable with ``torch.load(path, weights_only=True)``: tensors
and plain Python values only): both networks, the optimiser, the step / episode / update
counters, the exploration generator, torch's and Python's RNG states, the config as a dict and
the observation/action space signature. Loading a checkpoint made with another config raises a
ValueError naming the fields that differ (the training budget, the device and
``checkpoint_replay`` may change between runs). The replay memory is **not** in the checkpoint
unless ``checkpoint_replay`` is set (it is ~0.8 GB for the survey at L = 5e4): after a resume
without it, learning pauses until D again holds ``min(learning_starts, L)`` fresh transitions,
while the step counter, the epsilon schedule and the target-update clock continue.
"""

from __future__ import annotations

import copy
import json
import math
import os
import random
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from .episodes import EpisodeCallback, EpisodeLog, finish_episode
from .networks import QNetwork, check_space, make_q_network, network_input
from .replay import Batch, ReplayMemory
from pipelines.config import RESUMABLE_FIELDS, DQNConfig

CHECKPOINT_FORMAT = "acgpr-dqn-1"
CHECKPOINT_NAME = "last.pt"
REPLAY_NAME = "replay.npz"
LOG_NAME = "episodes.csv"


def td_target(rewards: torch.Tensor, terminated: torch.Tensor, next_q_target: torch.Tensor,
              gamma: float | torch.Tensor, next_q_online: torch.Tensor | None = None) -> torch.Tensor:
    """Algorithm 1 line 15: y = r + gamma (1 - terminated) max_a' Q^(s', a'). With
    ``next_q_online`` (Double DQN) the action is argmax_a' Q(s', a') and its value is read from
    the target network. Shapes: rewards/terminated (B,), next_q_* (B, |A|); gamma a float or
    (B,) (n-step returns: gamma ** k per transition)."""
    if next_q_online is None:
        v = next_q_target.max(dim=1).values
    else:
        v = next_q_target.gather(1, next_q_online.argmax(dim=1, keepdim=True)).squeeze(1)
    return rewards + gamma * (1.0 - terminated) * v


def resolve_device(device: str) -> torch.device:
    """"auto" -> cuda if available, else cpu."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def space_signature(space: spaces.Space) -> str:
    """A canonical string of a space's structure (shapes, dtypes, sizes; not the bounds)."""
    if isinstance(space, spaces.Dict):
        return "Dict(" + ", ".join(f"{k}: {space_signature(s)}" for k, s in sorted(space.spaces.items())) + ")"
    if isinstance(space, spaces.Discrete):
        return f"Discrete({int(space.n)}, start={int(space.start)})"
    if isinstance(space, spaces.Box):
        return f"Box({tuple(int(n) for n in space.shape)}, {np.dtype(space.dtype).name})"
    return repr(space)


def config_differences(saved: dict[str, Any], current: dict[str, Any],
                       ignore: frozenset[str] = RESUMABLE_FIELDS) -> list[str]:
    """``"name: checkpoint X, current Y"`` for each field that differs (lists and tuples equal)."""
    def norm(v):
        return list(v) if isinstance(v, (list, tuple)) else v

    out = []
    for name in sorted(set(saved) | set(current)):
        if name in ignore:
            continue
        a, b = saved.get(name, "<missing>"), current.get(name, "<missing>")
        if norm(a) != norm(b):
            out.append(f"{name}: checkpoint {a!r}, current {b!r}")
    return out


def _atomic_torch_save(obj: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


class DQNAgent:
    """Evaluation and target Q-networks, the Adam optimiser, counters and the exploration RNG.

    ``act(obs, epsilon)`` -> an env action; ``update(batch)`` -> the loss of one Adam step;
    ``save(path)`` / ``load(path)`` checkpoints. ``global_step`` (env steps), ``episode``
    (finished episodes) and ``updates`` (Adam steps) are advanced by :func:`train_dqn`.
    Construction seeds torch's and Python's global RNGs with ``config.seed`` (as CleanRL does)
    so that the network initialisation is reproducible.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, config: DQNConfig = DQNConfig()):
        check_space(observation_space)
        if not isinstance(action_space, spaces.Discrete):
            raise TypeError(f"DQN needs a Discrete action space, got {action_space!r}")
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.n_actions = int(action_space.n)
        self.action_start = int(action_space.start)
        self.device = resolve_device(config.device)
        torch.manual_seed(config.seed)
        random.seed(config.seed)
        self.q: QNetwork = make_q_network(observation_space, self.n_actions, config.network, config.dueling,
                                          config.mlp_hidden, config.head_hidden,
                                          tuple(config.conv_channels)).to(self.device)
        self.q.eval()  # train mode (dropout) only inside update(), and only if there is dropout
        self._has_dropout = any(isinstance(m, nn.Dropout) for m in self.q.modules())
        self.target: QNetwork = copy.deepcopy(self.q)
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=config.learning_rate, foreach=True)
        self.rng = np.random.default_rng(config.seed)
        self._repeat_action, self._repeat_left = 0, 0
        #: env action -> the env action that continues it (an exploratory repeat repeats that);
        #: :func:`train_dqn` sets it from the env's ``continue_action`` when it has one
        self.continue_action: Callable[[int], int] = lambda a: a
        self.global_step = 0
        self.episode = 0
        self.updates = 0
        self.train_time = 0.0

    # ---- acting ---------------------------------------------------------------------------

    def epsilon(self) -> float:
        """The schedule's epsilon at the current counters."""
        return self.config.epsilon.value(self.global_step, self.episode)

    @torch.no_grad()
    def q_values(self, obs: Any, batched: bool = False) -> np.ndarray:
        """Q(s, .) of one observation (|A|,) or a batch (B, |A|), evaluation network in eval mode."""
        q = self.q(network_input(self.q, self.observation_space, obs, self.device, batched))
        q = q.cpu().numpy()
        return q if batched else q[0]

    def act(self, obs: Any, epsilon: float | None = None) -> int:
        """Epsilon-greedy env action (Algorithm 1 lines 7-8); ``epsilon`` None = the schedule's.
        With ``explore_repeat`` > 1 an exploratory action is repeated for a random number of
        steps (config doc); epsilon 0 always acts greedily and cancels a pending repeat."""
        eps = self.epsilon() if epsilon is None else float(epsilon)
        if eps <= 0.0:
            self._repeat_left = 0
        elif self._repeat_left > 0:
            self._repeat_left -= 1
            return self._repeat_action + self.action_start
        if eps > 0.0 and self.rng.random() < eps:
            a = int(self.rng.integers(self.n_actions))
            k = int(self.config.explore_repeat)
            if k > 1:
                cont = self.continue_action(a + self.action_start) - self.action_start
                self._repeat_action, self._repeat_left = cont, int(self.rng.integers(1, k + 1)) - 1
        else:
            a = int(np.argmax(self.q_values(obs)))
        return a + self.action_start

    def end_episode(self) -> None:
        """Forget a pending exploratory repeat (called when an episode ends)."""
        self._repeat_left = 0

    # ---- learning -------------------------------------------------------------------------

    def _tensors(self, batch: Batch):
        dev = self.device
        x = network_input(self.q, self.observation_space, batch.obs, dev)
        nx = network_input(self.q, self.observation_space, batch.next_obs, dev)
        a = torch.as_tensor(np.asarray(batch.actions, np.int64), device=dev)
        r = torch.as_tensor(np.asarray(batch.rewards, np.float32), device=dev)
        d = torch.as_tensor(np.asarray(batch.terminated, np.float32), device=dev)
        return x, a, r, nx, d

    def _discounts(self, batch: Batch) -> float | torch.Tensor:
        """The batch's bootstrap discounts: gamma, or per transition (n-step; NaN = gamma)."""
        g = getattr(batch, "discounts", None)
        if g is None:
            return self.config.gamma
        g = np.asarray(g, np.float32)
        if np.all(np.isnan(g)):
            return self.config.gamma
        return torch.as_tensor(np.where(np.isnan(g), np.float32(self.config.gamma), g), device=self.device)

    @torch.no_grad()
    def compute_targets(self, batch: Batch) -> torch.Tensor:
        """TD targets y (B,) of a batch (both networks in eval mode)."""
        _, _, r, nx, d = self._tensors(batch)
        return self._targets(r, nx, d, self._discounts(batch))

    @torch.no_grad()
    def _targets(self, r: torch.Tensor, nx: dict, d: torch.Tensor, gamma: float | torch.Tensor) -> torch.Tensor:
        next_q_target = self.target(nx)
        next_q_online = self.q(nx) if self.config.double_dqn else None
        return td_target(r, d, next_q_target, gamma, next_q_online)

    def update(self, batch: Batch) -> float:
        """One Adam step on the TD loss (15) of ``batch``; returns the loss value."""
        x, a, r, nx, d = self._tensors(batch)
        y = self._targets(r, nx, d, self._discounts(batch))
        if self._has_dropout:
            self.q.train()
        q_sa = self.q(x).gather(1, a.unsqueeze(1)).squeeze(1)
        if self._has_dropout:
            self.q.eval()
        if self.config.loss == "mse":
            loss = nn.functional.mse_loss(q_sa, y)
        else:
            loss = nn.functional.smooth_l1_loss(q_sa, y)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(self.q.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        return float(loss.item())

    @torch.no_grad()
    def sync_target(self) -> None:
        """theta^ <- theta (tau = 1) or tau theta + (1 - tau) theta^ (Algorithm 1 line 18)."""
        tau = self.config.tau
        for pt, p in zip(self.target.parameters(), self.q.parameters()):
            if tau >= 1.0:
                pt.copy_(p)
            else:
                pt.mul_(1.0 - tau).add_(p, alpha=tau)
        for bt, b in zip(self.target.buffers(), self.q.buffers()):
            bt.copy_(b)

    # ---- checkpoints ----------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything :meth:`load_state_dict` needs, as tensors and plain Python values."""
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "observation_space": space_signature(self.observation_space),
            "action_space": space_signature(self.action_space),
            "q": self.q.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "counters": {"global_step": self.global_step, "episode": self.episode, "updates": self.updates,
                         "train_time": self.train_time},
            "rng": {"agent": self.rng.bit_generator.state, "torch": torch.get_rng_state(),
                    "python": random.getstate()},
        }

    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
        """Write a checkpoint atomically (``extra``: more plain values to store, e.g. the
        replay sampler state)."""
        state = self.state_dict()
        state["extra"] = dict(extra or {})
        path = Path(path)
        _atomic_torch_save(state, path)
        return path

    def check_checkpoint(self, ckpt: dict[str, Any], where: str = "checkpoint") -> None:
        """Raise ValueError if ``ckpt`` was made with another config, space or format."""
        if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{where} is not an acgpr DQN checkpoint (format {CHECKPOINT_FORMAT})")
        try:
            saved = DQNConfig.from_dict(ckpt["config"]).to_dict()  # also the flat epsilon fields of older ones
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{where} holds a DQNConfig this acgpr cannot read ({exc})") from None
        diffs = config_differences(saved, self.config.to_dict())
        if diffs:
            raise ValueError(f"{where} was made with a different DQNConfig; differing fields: " + "; ".join(diffs))
        for key, space in (("observation_space", self.observation_space), ("action_space", self.action_space)):
            if ckpt[key] != space_signature(space):
                raise ValueError(f"{where} was made for {key} {ckpt[key]}, this agent has {space_signature(space)}")

    def load_state_dict(self, ckpt: dict[str, Any], where: str = "checkpoint") -> None:
        self.check_checkpoint(ckpt, where)
        self.q.load_state_dict(ckpt["q"])
        self.target.load_state_dict(ckpt["target"])
        self.optimizer.load_state_dict(ckpt["optimizer"])
        c = ckpt["counters"]
        self.global_step, self.episode, self.updates = int(c["global_step"]), int(c["episode"]), int(c["updates"])
        self.train_time = float(c["train_time"])
        self.rng.bit_generator.state = ckpt["rng"]["agent"]
        torch.set_rng_state(ckpt["rng"]["torch"])
        random.setstate(ckpt["rng"]["python"])

    def load(self, path: str | Path) -> dict[str, Any]:
        """Restore from a checkpoint file (``torch.load(weights_only=True)``); returns its ``extra``."""
        ckpt = torch.load(Path(path), map_location=self.device, weights_only=True)
        self.load_state_dict(ckpt, where=f"checkpoint {path}")
        return dict(ckpt.get("extra", {}))

    @classmethod
    def from_checkpoint(cls, path: str | Path, observation_space: spaces.Space, action_space: spaces.Space,
                        device: str | None = None) -> "DQNAgent":
        """An agent built with the config stored in the checkpoint (``device`` overrides it)."""
        ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"checkpoint {path} is not an acgpr DQN checkpoint")
        config = DQNConfig.from_dict(ckpt["config"])
        if device is not None:
            config = replace(config, device=device)
        agent = cls(observation_space, action_space, config)
        agent.load(path)
        return agent


# --------------------------------------------------------------------------------------------
# Training loop
# --------------------------------------------------------------------------------------------


@dataclass
class TrainResult:
    """What :func:`train_dqn` returns: the agent, its replay memory, the per-episode records
    (including the resumed run's earlier ones, read back from the log), where training resumed
    from (finished episodes, None for a fresh start) and the checkpoint / log paths."""

    agent: Any
    memory: ReplayMemory | None = None
    history: list[dict] = field(default_factory=list)
    resumed_from_episode: int | None = None
    checkpoint_path: Path | None = None
    log_path: Path | None = None

    @property
    def returns(self) -> np.ndarray:
        return np.array([h["return"] for h in self.history], dtype=np.float64)


def _save_replay(memory: ReplayMemory, path: Path, global_step: int) -> None:
    state = memory.state_dict()
    arrays = {k.replace("/", "__"): v for k, v in state.items() if isinstance(v, np.ndarray)}
    meta = {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}
    meta["global_step"] = global_step
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, __meta__=np.array(json.dumps(meta)), **arrays)
    os.replace(tmp, path)


def _load_replay(memory: ReplayMemory, path: Path, global_step: int) -> bool:
    if not path.exists():
        return False
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["__meta__"]))
        if int(meta.pop("global_step")) != global_step:
            return False  # from another checkpoint: ignore it
        state = dict(meta)
        state.update({k.replace("__", "/"): z[k] for k in z.files if k != "__meta__"})
    memory.load_state_dict(state)
    return True


def _add_n_step(memory: ReplayMemory, pending, next_obs: Any, terminated: bool, gamma: float) -> None:
    """Store the k-step transition of the oldest of the ``pending`` (obs, action, reward)
    steps, k = len(pending), bootstrapping from ``next_obs`` with gamma ** k."""
    ret = 0.0
    for k, (_, _, r) in enumerate(pending):
        ret += (gamma ** k) * r
    obs0, a0, _ = pending[0]
    memory.add(obs0, a0, ret, next_obs, terminated, discount=gamma ** len(pending))


def train_dqn(env, config: DQNConfig = DQNConfig(), total_steps: int | None = None, episodes: int | None = None,
              callback: EpisodeCallback | None = None, checkpoint_dir: str | Path | None = None,
              checkpoint_every: int = 100, resume: bool = True, log_path: str | Path | None = None,
              info_keys: tuple[str, ...] = (), print_every: int = 0) -> TrainResult:
    """Train a :class:`DQNAgent` on a Gymnasium ``env`` (single, not vectorised).

    Budget: ``total_steps`` env steps and/or ``episodes`` finished episodes (None: from the
    config; at least one must be set), counted over all runs of a resumed training; a step
    budget can stop in the middle of an episode, which is then not logged.

    Per episode a record ``{episode, step, return, length, epsilon, loss, updates, terminated,
    truncated, time_s}`` is logged (``loss``: mean loss of the episode's updates, NaN if none;
    ``epsilon``: at the episode's last step; ``time_s``: training seconds so far), plus the
    final step's ``info[k]`` for ``k`` in ``info_keys`` (where present), plus whatever
    ``callback(record, info, agent)`` returns (a dict; it may raise :class:`StopTraining`).

    Checkpoints: with ``checkpoint_dir`` the agent is saved to ``checkpoint_dir/last.pt`` every
    ``checkpoint_every`` episodes, at the end and on KeyboardInterrupt / StopTraining, and the
    log goes to ``checkpoint_dir/episodes.csv`` (unless ``log_path`` says otherwise). With
    ``resume`` and an existing checkpoint, training continues from it (module docstring: the
    config must match). Episode e (0-based, over all runs) starts with ``env.reset(seed=seed + e)``
    for the first episode of each run and an unseeded reset afterwards.
    """
    total_steps, episodes = _training_budget(config, total_steps, episodes)
    ckpt_dir, log = _run_files(checkpoint_dir, log_path)
    # Algorithm 1 lines 1-3: the networks (seeding torch's and Python's RNGs), then D
    agent = DQNAgent(env.observation_space, env.action_space, config)
    cont = getattr(getattr(env, "unwrapped", env), "continue_action", None)
    if callable(cont):
        agent.continue_action = lambda a: int(cont(int(a)))
    memory = ReplayMemory(env.observation_space, config.buffer_size, seed=config.seed,
                          image_storage=config.image_storage)
    history, resumed_from = _resume_or_start_fresh(agent, memory, log, ckpt_dir, resume, config.checkpoint_replay)
    run = _Run(agent, memory, log, history, ckpt_dir, total_steps, episodes)
    _train_loop(env, run, config, callback, checkpoint_every, info_keys, print_every)
    return TrainResult(agent=agent, memory=memory, history=history, resumed_from_episode=resumed_from,
                       checkpoint_path=run.checkpoint_path, log_path=log.path)


@dataclass
class _Run:
    """What one run of :func:`train_dqn` trains and keeps: the agent, its replay memory, the
    episode log and records, the checkpoint directory (or None) and the budget."""

    agent: DQNAgent
    memory: ReplayMemory
    log: EpisodeLog
    history: list[dict]
    ckpt_dir: Path | None
    total_steps: int | None
    episodes: int | None

    @property
    def checkpoint_path(self) -> Path | None:
        return self.ckpt_dir / CHECKPOINT_NAME if self.ckpt_dir else None

    def budget_spent(self) -> bool:
        return ((self.total_steps is not None and self.agent.global_step >= self.total_steps)
                or (self.episodes is not None and self.agent.episode >= self.episodes))

    def save_checkpoint(self) -> None:
        """The agent to ``last.pt`` (with the replay generator's state) and, with
        ``checkpoint_replay``, the replay memory to ``replay.npz``; nothing without a directory."""
        if self.ckpt_dir is None:
            return
        if self.agent.config.checkpoint_replay:
            _save_replay(self.memory, self.ckpt_dir / REPLAY_NAME, self.agent.global_step)
        self.agent.save(self.checkpoint_path, extra={"replay_rng": self.memory.rng.bit_generator.state})


def _train_loop(env, run: _Run, config: DQNConfig, callback: EpisodeCallback | None, checkpoint_every: int,
                info_keys: tuple[str, ...], print_every: int) -> None:
    """:func:`train_dqn`'s loop (Algorithm 1 from line 4) until ``run``'s budget is spent, a
    callback stops it or a KeyboardInterrupt (re-raised) ends it; checkpoints on each way out."""
    agent, memory = run.agent, run.memory
    # Updates wait until D holds min(learning_starts, L) transitions (and B at least): on a fresh
    # run that is the same as waiting learning_starts steps; after a resume without the replay
    # memory it refills D before learning again.
    warmup = max(config.batch_size, min(config.learning_starts, config.buffer_size))
    stop_action = _counterfactual_declare_action(env, config)
    pending: deque = deque()  # the episode's steps not yet stored as n-step transitions

    t0, time_before = time.perf_counter(), agent.train_time
    obs, info = env.reset(seed=config.seed + agent.episode)
    ep_return, ep_len, ep_losses = 0.0, 0, []
    logged_episode = agent.episode  # the last episode in the log (what a checkpoint may claim)
    try:
        while not run.budget_spent():
            # ALGO LOGIC: epsilon-greedy action (lines 7-8)
            epsilon = agent.epsilon()
            action = agent.act(obs, epsilon)
            if stop_action is not None and action != stop_action and "declare_reward" in info:
                # the payoff a declaration in this state would have earned (module doc)
                memory.add(obs, stop_action - agent.action_start, float(info["declare_reward"]), obs, True)
            # execute it (line 9-10)
            next_obs, reward, terminated, truncated, info = env.step(action)
            ep_return += float(reward)
            ep_len += 1
            agent.global_step += 1
            # store (s, a, r, s', terminated) (line 12)
            _store_transition(memory, pending, int(config.n_step), config.gamma, obs, action - agent.action_start,
                              reward, next_obs, terminated, truncated)
            obs = next_obs

            # ALGO LOGIC: training (lines 13-17)
            if (agent.global_step >= config.learning_starts and len(memory) >= warmup
                    and agent.global_step % config.train_frequency == 0):
                ep_losses += _gradient_steps(agent, memory, config.gradient_steps, config.batch_size)
            # target network update every H steps (line 18)
            if config.target_update_unit == "step" and agent.global_step % config.target_update == 0:
                agent.sync_target()

            if terminated or truncated:
                agent.end_episode()
                agent.episode += 1
                if config.target_update_unit == "episode" and agent.episode % config.target_update == 0:
                    agent.sync_target()
                agent.train_time = time_before + time.perf_counter() - t0
                record = _episode_record(agent, ep_return, ep_len, epsilon, ep_losses, terminated, truncated)
                stop = finish_episode(record, info, info_keys, agent, callback, run.history, run.log)
                logged_episode = agent.episode
                _print_progress(agent, run.history, epsilon, record["loss"], print_every)
                if stop:
                    break
                if run.ckpt_dir is not None and agent.episode % checkpoint_every == 0:
                    run.save_checkpoint()
                obs, info = env.reset()
                ep_return, ep_len, ep_losses = 0.0, 0, []
    except KeyboardInterrupt:
        # an interruption between the end of an episode and its log line: that episode's steps
        # stay counted, but the checkpoint claims only the logged episodes, so the log has no gap
        agent.episode = logged_episode
        agent.train_time = time_before + time.perf_counter() - t0
        run.save_checkpoint()
        raise
    agent.train_time = time_before + time.perf_counter() - t0
    run.save_checkpoint()


def _training_budget(config: DQNConfig, total_steps: int | None,
                     episodes: int | None) -> tuple[int | None, int | None]:
    """(env steps, finished episodes) to train for: the arguments, else the config's (0 = none)."""
    total_steps = total_steps if total_steps is not None else (config.total_steps or None)
    episodes = episodes if episodes is not None else (config.total_episodes or None)
    if total_steps is None and episodes is None:
        raise ValueError("give total_steps or episodes (or set DQNConfig.total_steps / total_episodes)")
    return total_steps, episodes


def _run_files(checkpoint_dir: str | Path | None, log_path: str | Path | None) -> tuple[Path | None, EpisodeLog]:
    """(the checkpoint directory or None, the episode log: ``log_path``, else the directory's)."""
    ckpt_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
    if log_path is None and ckpt_dir is not None:
        log_path = ckpt_dir / LOG_NAME
    return ckpt_dir, EpisodeLog(Path(log_path) if log_path is not None else None)


def _resume_or_start_fresh(agent: DQNAgent, memory: ReplayMemory, log: EpisodeLog, ckpt_dir: Path | None,
                           resume: bool, checkpoint_replay: bool) -> tuple[list[dict], int | None]:
    """Load ``ckpt_dir``'s checkpoint (and replay memory or its generator) when resuming from
    one; else delete an old log. Returns (the logged episodes kept, the episode resumed from or None)."""
    ckpt_path = ckpt_dir / CHECKPOINT_NAME if ckpt_dir else None
    if ckpt_path is not None and resume and ckpt_path.exists():
        extra = agent.load(ckpt_path)
        resumed_from = agent.episode
        if checkpoint_replay:
            _load_replay(memory, ckpt_dir / REPLAY_NAME, agent.global_step)
        elif "replay_rng" in extra:
            memory.rng.bit_generator.state = extra["replay_rng"]
        return log.restore(agent.episode), resumed_from
    if log.path is not None and log.path.exists():
        log.path.unlink()  # a fresh run starts a fresh log
    return [], None


def _counterfactual_declare_action(env, config: DQNConfig) -> int | None:
    """The env's declare action when ``config.counterfactual_declare`` is on (module doc), else None."""
    if not config.counterfactual_declare:
        return None
    stop_action = getattr(getattr(env, "unwrapped", env), "declare_action", None)
    if stop_action is None:
        raise ValueError("counterfactual_declare needs an env with a declare_action (and info['declare_reward'])")
    return int(stop_action)


def _store_transition(memory: ReplayMemory, pending: deque, n_step: int, gamma: float, obs: Any, action: int,
                      reward: float, next_obs: Any, terminated: bool, truncated: bool) -> None:
    """Store step (obs, action (0-based), reward, next_obs) in ``memory``: as it is for
    ``n_step`` 1, else through ``pending`` as n-step transitions (module doc). ``next_obs`` is
    the real final observation on a truncation too, and only ``terminated`` stops the bootstrap."""
    if n_step == 1:
        memory.add(obs, action, reward, next_obs, bool(terminated))
        return
    pending.append((obs, action, float(reward)))
    if terminated or truncated:
        while pending:
            _add_n_step(memory, pending, next_obs, bool(terminated), gamma)
            pending.popleft()
    elif len(pending) == n_step:
        _add_n_step(memory, pending, next_obs, False, gamma)
        pending.popleft()


def _gradient_steps(agent: DQNAgent, memory: ReplayMemory, gradient_steps: int, batch_size: int) -> list[float]:
    """The losses of ``gradient_steps`` Adam steps, each on a fresh batch of ``batch_size`` (lines 13-17)."""
    return [agent.update(memory.sample(batch_size)) for _ in range(gradient_steps)]


def _episode_record(agent: DQNAgent, ep_return: float, ep_len: int, epsilon: float, ep_losses: list[float],
                    terminated: bool, truncated: bool) -> dict:
    """The log record of the episode that just ended (:func:`train_dqn`'s doc)."""
    return {
        "episode": agent.episode, "step": agent.global_step, "return": ep_return, "length": ep_len,
        "epsilon": epsilon, "loss": float(np.mean(ep_losses)) if ep_losses else math.nan,
        "updates": agent.updates, "terminated": bool(terminated), "truncated": bool(truncated),
        "time_s": round(agent.train_time, 3),
    }


def _print_progress(agent: DQNAgent, history: list[dict], epsilon: float, loss: float, print_every: int) -> None:
    """Every ``print_every`` episodes (0: never), one line: the mean return of the last
    ``print_every`` episodes, epsilon and the episode's mean loss."""
    if print_every and agent.episode % print_every == 0:
        recent = [h["return"] for h in history[-print_every:]]
        print(f"episode {agent.episode} step {agent.global_step} mean return {np.mean(recent):.2f} "
              f"epsilon {epsilon:.3f} loss {loss:.4g}", flush=True)


def evaluate_agent(env, agent: Any, episodes: int = 20, seed: int = 10_000, epsilon: float = 0.0,
                   max_steps: int | None = None) -> np.ndarray:
    """Returns (episodes,) of ``agent.act(obs, epsilon)`` on ``env``; episode i starts with
    ``env.reset(seed=seed + i)``. Works for any agent of this package (an agent with
    ``wants_info``, e.g. a Q-table over :class:`~pipelines.agents.tabular.SurveyDiscretiser`
    states, also gets the last ``info``)."""
    wants_info = bool(getattr(agent, "wants_info", False))
    returns = []
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        total, steps, end = 0.0, 0, False
        while not end:
            action = agent.act(obs, epsilon, info) if wants_info else agent.act(obs, epsilon)
            obs, r, term, trunc, info = env.step(action)
            total += float(r)
            steps += 1
            end = term or trunc or (max_steps is not None and steps >= max_steps)
        returns.append(total)
    return np.asarray(returns, dtype=np.float64)
