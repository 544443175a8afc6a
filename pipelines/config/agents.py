"""The ``[agent]`` section and the agents' configs it embeds: :class:`EpsilonSchedule` (one exploration schedule type for the DQN, Q-learning and the
stage), :class:`DQNConfig` and :class:`QLearningConfig`. Each validates its fields where they
are declared (``__post_init__``); the algorithms live in :mod:`.dqn` and :mod:`.tabular`.

**Epsilon schedules** (the paper's Fig. 10 / Table IV compare three):

- ``"decay"``: epsilon = max(end, start * decay ** n), i.e. multiplied by ``decay`` (0.99975)
  once per unit, n counted in ``unit`` ("step" or "episode"). The paper does not say which
  unit; :meth:`DQNConfig.paper` decays per **episode**: the paper's training is counted in
  episodes (M = 15,000) and 0.99975 ** 15,000 = 0.024, so the decay spans the whole run,
  whereas per step it would reach 0.01 after 18,400 steps. Table III's values (L = 5e4, decay
  0.99975, target update 5, Conv2D 256 k3 + pool + dropout) are those of a widely copied
  Keras DQN tutorial template, which multiplies epsilon by 0.99975 at the end of every
  episode down to 0.001 - the floor Fig. 10 labels "epsilon = 1 - 0.001".
- ``"fixed"``: epsilon = ``fixed`` (the paper's 0.001).
- ``"random"``: epsilon = 1 (a uniform random policy that still fills D and trains).
- ``"linear"``: start -> end linearly over ``decay_steps`` steps (CleanRL's schedule).

Configs written before the schedule was one type stored it as flat ``epsilon_*`` fields
(``epsilon_schedule``, ``epsilon_start``, ...); :meth:`DQNConfig.from_dict` and
:meth:`QLearningConfig.from_dict` still read them, so old checkpoints and Q-tables load.
"""

from __future__ import annotations



import dataclasses
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

__all__ = ["EpsilonSchedule", "DQNConfig", "QLearningConfig", "EPSILON_SCHEDULES", "UNITS", "LOSSES",
           "NETWORK_KINDS", "IMAGE_STORAGE", "PAPER_EPISODES", "RESUMABLE_FIELDS"]

EPSILON_SCHEDULES = ("linear", "decay", "fixed", "random")
UNITS = ("step", "episode")
LOSSES = ("huber", "mse")
NETWORK_KINDS = ("auto", "mlp", "light", "paper")
IMAGE_STORAGE = ("float16", "uint8", "float32")
PAPER_EPISODES = 15_000
#: DQNConfig fields that may differ between a checkpoint and the run that resumes it.
RESUMABLE_FIELDS = frozenset({"total_steps", "total_episodes", "device", "checkpoint_replay"})

#: the flat field names of configs written before EpsilonSchedule -> its field names
_LEGACY_EPSILON = {"epsilon_schedule": "kind", "epsilon_start": "start", "epsilon_end": "end",
                   "epsilon_decay_steps": "decay_steps", "epsilon_decay": "decay",
                   "epsilon_decay_unit": "unit", "epsilon_fixed": "fixed"}


@dataclass(frozen=True)
class EpsilonSchedule:
    """The exploration probability over training (module doc): ``kind`` ("linear", "decay",
    "fixed", "random"), ``start``, ``end`` (end of "linear", floor of "decay"),
    ``decay_steps`` ("linear"), ``decay`` and ``unit`` ("decay"), ``fixed`` ("fixed")."""

    kind: Literal["linear", "decay", "fixed", "random"] = "linear"
    start: float = 1.0
    end: float = 0.05
    decay_steps: int = 50_000
    decay: float = 0.99975
    unit: Literal["step", "episode"] = "step"
    fixed: float = 0.001

    def __post_init__(self):
        def bad(name: str, why: str):
            raise ValueError(f"EpsilonSchedule.{name} = {getattr(self, name)!r}: {why}")

        if self.kind not in EPSILON_SCHEDULES:
            bad("kind", f"choose one of {EPSILON_SCHEDULES}")
        if self.unit not in UNITS:
            bad("unit", f"choose one of {UNITS}")
        if int(self.decay_steps) < 1:
            bad("decay_steps", "must be >= 1")
        for name in ("start", "end", "fixed", "decay"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                bad(name, "must be in [0, 1]")

    def value(self, step: int, episode: int) -> float:
        """Epsilon after ``step`` env steps and ``episode`` finished episodes."""
        if self.kind == "random":
            return 1.0
        if self.kind == "fixed":
            return float(self.fixed)
        if self.kind == "linear":
            frac = min(1.0, step / self.decay_steps)
            return float(self.start + frac * (self.end - self.start))
        n = step if self.unit == "step" else episode
        return float(max(self.end, self.start * self.decay ** n))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "EpsilonSchedule":
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"unknown EpsilonSchedule fields {unknown}")
        return cls(**d)


def _lift_legacy_epsilon(d: dict[str, Any], owner: str) -> dict[str, Any]:
    """``d`` with flat ``epsilon_*`` fields (configs written before EpsilonSchedule) folded
    into one ``epsilon`` dict; ValueError if both forms are present."""
    flat = {k: d[k] for k in _LEGACY_EPSILON if k in d}
    if not flat:
        return dict(d)
    if "epsilon" in d:
        raise ValueError(f"{owner} has both 'epsilon' and the older {sorted(flat)} fields")
    out = {k: v for k, v in d.items() if k not in flat}
    out["epsilon"] = {_LEGACY_EPSILON[k]: v for k, v in flat.items()}
    return out


def _from_dict(cls, d: dict[str, Any], epsilon_default: EpsilonSchedule):
    d = _lift_legacy_epsilon(d, cls.__name__)
    unknown = sorted(set(d) - {f.name for f in fields(cls)})
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields {unknown}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    if isinstance(kw.get("epsilon"), dict):
        kw["epsilon"] = EpsilonSchedule.from_dict({**dataclasses.asdict(epsilon_default), **kw["epsilon"]})
    return cls(**kw)


@dataclass(frozen=True)
class DQNConfig:
    """Every hyperparameter of the DQN agent and its training loop (:mod:`.dqn`).

    Network: ``network`` ("auto", "mlp", "light", "paper"; see :mod:`.networks`), ``mlp_hidden``
    (widths of the MLP encoder), ``head_hidden`` (hidden widths of the light network's head),
    ``conv_channels`` (the light network's three convolutions' channels),
    ``dueling`` (V + A - mean A head), ``double_dqn`` (online argmax, target value).

    Optimisation: Adam(``learning_rate``), discount ``gamma``, ``loss`` ("huber" = smooth L1
    with beta 1, "mse" = the paper's squared TD error (15)), ``max_grad_norm`` (global gradient
    norm clip; 0 = none), replay capacity ``buffer_size`` (L), minibatch ``batch_size`` (B),
    ``learning_starts`` (env steps before the first update), ``train_frequency`` (env steps per
    update round), ``gradient_steps`` (Adam steps per round), ``target_update`` (H) in
    ``target_update_unit`` ("step" or "episode"), ``tau`` (1 = hard copy; < 1 = Polyak
    theta^ <- tau theta + (1 - tau) theta^ at each target update).

    Exploration: ``epsilon`` (an :class:`EpsilonSchedule`). ``explore_repeat`` (temporally
    extended epsilon-greedy, "ez-greedy" of Dabney et al. 2021, beyond the paper): an
    exploratory action is repeated for n steps, n uniform in 1..explore_repeat, during which
    the greedy policy is not consulted; 1 = plain epsilon-greedy. What is repeated is the env's
    ``continue_action(a)`` when the env has one (the survey env with relative actions:
    "straight on" after a sampled turn), else ``a``. Random single actions over the survey's
    48 moves rarely drive a straight survey line long enough to show a hyperbola; repeated
    ones do.

    ``n_step``: n-step returns (:mod:`.dqn` module doc; 1 = Algorithm 1's one-step target).

    Counterfactual declarations (``counterfactual_declare``, beyond the paper; :mod:`.dqn`
    module doc): for an env with a terminal ``declare_action`` that reports
    ``info["declare_reward"]``, also store (s, declare, info["declare_reward"], s, terminated)
    for every state s in which the agent moved instead.

    Budget: ``total_steps`` / ``total_episodes`` (0 = unset; the arguments of
    :func:`~pipelines.agents.dqn.train_dqn` override them; training stops at the first one
    reached, counted over all resumed runs).

    Other: ``image_storage`` of the replay memory ("float16", "uint8", "float32"),
    ``checkpoint_replay`` (also checkpoint the replay memory), ``seed``, ``device`` ("cpu",
    "cuda", "auto").

    The defaults are generic values in the CleanRL / stable-baselines3 style (double DQN, Huber
    loss, gradient clip 10, linear exploration over 50k steps, an update every 4 steps). On
    CartPole-v1 they learn without solving it; ``benchmarks/dqn_cartpole.py`` holds the
    settings that solve CartPole. :meth:`paper` gives Table III; the quick preset's survey
    values are :data:`pipelines.config.QUICK_DQN`.
    """

    network: Literal["auto", "mlp", "light", "paper"] = "auto"
    mlp_hidden: tuple[int, ...] = (120, 84)
    head_hidden: tuple[int, ...] = (128,)
    conv_channels: tuple[int, ...] = (32, 64, 64)
    dueling: bool = False
    double_dqn: bool = True
    learning_rate: float = 2.5e-4
    gamma: float = 0.99
    loss: Literal["huber", "mse"] = "huber"
    max_grad_norm: float = 10.0
    buffer_size: int = 50_000
    batch_size: int = 64
    learning_starts: int = 1_000
    train_frequency: int = 4
    gradient_steps: int = 1
    target_update: int = 1_000
    target_update_unit: Literal["step", "episode"] = "step"
    tau: float = 1.0
    epsilon: EpsilonSchedule = field(default_factory=EpsilonSchedule)
    explore_repeat: int = 1
    counterfactual_declare: bool = False
    n_step: int = 1
    total_steps: int = 0
    total_episodes: int = 0
    image_storage: Literal["float16", "uint8", "float32"] = "float16"
    checkpoint_replay: bool = False
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self):
        def bad(name: str, why: str):
            raise ValueError(f"DQNConfig.{name} = {getattr(self, name)!r}: {why}")

        if self.network not in NETWORK_KINDS:
            bad("network", f"choose one of {NETWORK_KINDS}")
        if not isinstance(self.epsilon, EpsilonSchedule):
            bad("epsilon", "must be an EpsilonSchedule")
        if self.target_update_unit not in UNITS:
            bad("target_update_unit", f"choose one of {UNITS}")
        if self.loss not in LOSSES:
            bad("loss", f"choose one of {LOSSES}")
        if self.image_storage not in IMAGE_STORAGE:
            bad("image_storage", f"choose one of {IMAGE_STORAGE}")
        for name in ("buffer_size", "batch_size", "train_frequency", "gradient_steps", "target_update",
                     "explore_repeat", "n_step"):
            if int(getattr(self, name)) < 1:
                bad(name, "must be >= 1")
        for name in ("learning_starts", "total_steps", "total_episodes"):
            if int(getattr(self, name)) < 0:
                bad(name, "must be >= 0")
        if not 0.0 <= self.gamma <= 1.0:
            bad("gamma", "must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            bad("tau", "must be in (0, 1]")
        if self.learning_rate <= 0:
            bad("learning_rate", "must be > 0")
        if self.max_grad_norm < 0:
            bad("max_grad_norm", "must be >= 0 (0 = no clipping)")

    @classmethod
    def paper(cls, **overrides: Any) -> "DQNConfig":
        """The paper's Table III (and Table II's network): Adam lr 0.01, gamma 0.99, L = 5e4,
        B = 32, epsilon 1 decayed by 0.99975 per episode to 0.001, target update every H = 5
        steps, M = 15,000 episodes, squared TD loss, no gradient clipping, plain (not double)
        DQN, one update per step from the first full minibatch on (Algorithm 1 samples from D at
        every step). ``overrides`` replace fields (e.g. ``epsilon=EpsilonSchedule("fixed")``)."""
        base = cls(
            network="paper", dueling=False, double_dqn=False, learning_rate=0.01, gamma=0.99, loss="mse",
            max_grad_norm=0.0, buffer_size=50_000, batch_size=32, learning_starts=32, train_frequency=1,
            gradient_steps=1, target_update=5, target_update_unit="step", tau=1.0,
            epsilon=EpsilonSchedule(kind="decay", start=1.0, end=0.001, decay=0.99975, unit="episode", fixed=0.001),
            total_episodes=PAPER_EPISODES,
        )
        return replace(base, **overrides)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples kept; ``epsilon`` a dict), as stored in checkpoints."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "DQNConfig":
        """Inverse of :meth:`to_dict`, also for the flat ``epsilon_*`` fields of older
        checkpoints (module doc); unknown keys raise ValueError."""
        return _from_dict(cls, d, EpsilonSchedule())


@dataclass(frozen=True)
class QLearningConfig:
    """Tabular Q-learning (:mod:`.tabular`): ``learning_rate`` (alpha), ``gamma``, ``epsilon``
    (an :class:`EpsilonSchedule`, the same type as the DQN's), ``initial_q`` (value of
    unvisited entries; > 0 = optimistic exploration) and ``seed``."""

    learning_rate: float = 0.1
    gamma: float = 0.99
    epsilon: EpsilonSchedule = field(
        default_factory=lambda: EpsilonSchedule(kind="decay", end=0.01, decay_steps=10_000, unit="episode"))
    initial_q: float = 0.0
    seed: int = 0

    def __post_init__(self):
        if not 0.0 < self.learning_rate <= 1.0:
            raise ValueError(f"QLearningConfig.learning_rate = {self.learning_rate!r}: must be in (0, 1]")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"QLearningConfig.gamma = {self.gamma!r}: must be in [0, 1]")
        if not isinstance(self.epsilon, EpsilonSchedule):
            raise ValueError(f"QLearningConfig.epsilon = {self.epsilon!r}: must be an EpsilonSchedule")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "QLearningConfig":
        """Inverse of :meth:`to_dict`, also for the flat ``epsilon_*`` fields of older Q-tables."""
        return _from_dict(cls, d, QLearningConfig().epsilon)


#: the quick preset's exploration: epsilon 1 -> 0.05, multiplied by 0.9997 per env step
QUICK_EPSILON = EpsilonSchedule(kind="decay", start=1.0, end=0.05, decay=0.9997, unit="step", fixed=0.001)
#: the quick preset's DQN for the survey (a light CNN, Double DQN, squared loss, 4-step returns
#: with gamma 0.9, repeated exploratory moves, counterfactual declarations); why these values:
#: docs/experiments.md, "Agent defaults (2026-12-13)"
QUICK_DQN = DQNConfig(network="auto", conv_channels=(16, 32, 32), learning_rate=5e-4, gamma=0.9, loss="mse",
                      buffer_size=20_000, batch_size=32, learning_starts=1_000, train_frequency=4,
                      target_update=1_000, double_dqn=True, dueling=False, epsilon=QUICK_EPSILON,
                      explore_repeat=16, counterfactual_declare=True, n_step=4)
#: the quick preset's tabular Q-learning (the paper's comparison), same gamma and exploration
QUICK_QLEARNING = QLearningConfig(learning_rate=0.1, gamma=0.9, epsilon=QUICK_EPSILON)
#: [agent] fields of configs before the algorithms' configs were embedded -> where they are now
MOVED_AGENT_FIELDS = {
    "q_learning_rate": "agent.qlearning.learning_rate",
    **{f"epsilon_{k}": f"agent.dqn.epsilon.{k} and agent.qlearning.epsilon.{k}"
       for k in ("start", "end", "decay", "fixed")},
    "epsilon_decay_unit": "agent.dqn.epsilon.unit and agent.qlearning.epsilon.unit",
}
#: DQNConfig fields the stage sets from its own (agent.seed, agent.device, agent.total_steps,
#: agent.total_episodes: one budget and seed for every policy)
STAGE_OWNED_DQN_FIELDS = ("seed", "device", "total_steps", "total_episodes")


@dataclass(frozen=True)
class AgentConfig:
    """The train-agent stage (docs/design.md section 8; the paper's Algorithm 1 and Table III).

    Budget: ``total_steps`` env steps per training run (every policy: DQN, Q-learning, SB3's
    DQN and the random baseline get the same number); ``total_episodes`` (0 = no episode
    limit; the paper preset: 15,000).
    ``dqn``: the DQN's :class:`~pipelines.config.DQNConfig` (quick: :data:`QUICK_DQN`;
    paper: ``DQNConfig.paper()``, Table II network and Table III values), set field by field
    with ``--set agent.dqn.learning_rate=...``; its seed, device and budget come from this
    section's (``STAGE_OWNED_DQN_FIELDS``). ``qlearning``: the tabular baseline's
    :class:`~pipelines.config.QLearningConfig`, and its discretised state (``q_grid``
    x ``q_grid`` positions x ``q_battery_bins`` x configuration x whether r_i >
    ``q_roi_threshold``).
    Exploration (``train-agent --epsilon``): each algorithm's ``epsilon`` schedule
    (:class:`~pipelines.config.EpsilonSchedule`); "--epsilon decay" runs it as a
    "decay" schedule, "fixed" at its ``fixed`` value (the paper's 0.001), "random" at 1.
    SB3 (stable-baselines3's DQN, MultiInputPolicy, its NatureCNN on the B-scan with
    ``normalize_images=False``): the DQN's budget, replay size, batch, learning rate, gamma,
    train frequency, target update and learning start; its learning rate
    ``sb3_learning_rate`` (0 = the DQN's); linear exploration from the DQN's epsilon start to
    end over ``sb3_exploration_fraction`` of the budget ("decay").
    Evaluation: ``eval_episodes`` on the held-out test sites, episode i on test site
    i mod n_sites, reset seed ``eval_seed + i``; greedy policies (epsilon 0).
    Baselines: ``raster_spacing`` (m between the conventional survey's parallel lines),
    ``raster_window`` (traces per window its offline processing runs the detector on, at
    half-window strides; 64 = the agent's window W, 0 = whole lines);
    the heuristic's ``heuristic_slow_ri`` (slow down when r_i >= it), ``heuristic_pass_m``
    (declare once the RoI's centre lies this far behind the newest trace),
    ``heuristic_shift_m`` (shift between its sweep lines), ``heuristic_declare_ri`` (the
    smallest r_i it declares on).
    Other: ``checkpoint_every`` (episodes), ``threads`` (torch intra-op threads), ``seed``,
    ``device``.
    """

    total_steps: int = 60_000
    total_episodes: int = 0
    dqn: DQNConfig = QUICK_DQN
    qlearning: QLearningConfig = QUICK_QLEARNING
    q_grid: int = 4
    q_battery_bins: int = 3
    q_roi_threshold: float = 0.3
    sb3_exploration_fraction: float = 0.75
    sb3_learning_rate: float = 0.0
    eval_episodes: int = 100
    eval_seed: int = 10_000
    raster_spacing: float = 0.5
    raster_window: int = 64
    heuristic_slow_ri: float = 0.3
    heuristic_pass_m: float = 0.3
    heuristic_shift_m: float = 0.5
    heuristic_declare_ri: float = 0.3
    checkpoint_every: int = 50
    threads: int = 1
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self):
        if self.total_steps < 0 or self.total_episodes < 0:
            raise ValueError("total_steps and total_episodes must be >= 0")
        if self.total_steps == 0 and self.total_episodes == 0:
            raise ValueError("set total_steps or total_episodes (both are 0)")
        if self.eval_episodes < 1:
            raise ValueError(f"eval_episodes must be at least 1 (got {self.eval_episodes})")
        if self.checkpoint_every < 1:
            raise ValueError(f"checkpoint_every must be at least 1 (got {self.checkpoint_every})")
        if self.sb3_learning_rate < 0 or not 0 < self.sb3_exploration_fraction <= 1:
            raise ValueError(f"sb3_learning_rate must be >= 0 and sb3_exploration_fraction in (0, 1] "
                             f"(got {self.sb3_learning_rate}, {self.sb3_exploration_fraction})")
        unset = DQNConfig()
        for name in STAGE_OWNED_DQN_FIELDS:
            if getattr(self.dqn, name) != getattr(unset, name):
                raise ValueError(f"agent.dqn.{name} is set by the stage from agent.{name}: set that instead")
        if self.qlearning.seed != 0:
            raise ValueError("agent.qlearning.seed is set by the stage from agent.seed: set that instead")

    def dqn_for_stage(self) -> DQNConfig:
        """``dqn`` with the stage's seed, device and budget."""
        return replace(self.dqn, seed=self.seed, device=self.device, total_steps=self.total_steps,
                       total_episodes=self.total_episodes)
