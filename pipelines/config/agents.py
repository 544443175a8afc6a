"""The ``[agent]`` section and the agents' configs it embeds: :class:`EpsilonSchedule` (one exploration schedule type for the DQN, Q-learning and the
stage), :class:`DQNConfig` and :class:`QLearningConfig`. Each validates its fields where they
are declared (``__post_init__``); the algorithms live in :mod:`.dqn` and :mod:`.tabular`.

**Epsilon schedules** (the paper's Fig. 10 / Table IV compare three):

- ``"decay"``: epsilon = max(end, start * decay ** n), i.e. multiplied by ``decay`` (0.99975)
  once per unit, n counted in ``unit`` ("step" or "episode"). The paper does not say which
  unit; :data:`PAPER_DQN` decays per **episode**: the paper's training is counted in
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

__all__ = ["EpsilonSchedule", "DQNConfig", "QLearningConfig", "AgentConfig", "EPSILON_SCHEDULES", "UNITS", "LOSSES",
           "NETWORK_KINDS", "IMAGE_STORAGE", "PAPER_EPISODES", "PAPER_DQN", "QUICK_DQN", "QUICK_EPSILON",
           "QUICK_QLEARNING", "RESUMABLE_FIELDS", "MOVED_AGENT_FIELDS", "STAGE_OWNED_DQN_FIELDS"]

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
    """The exploration probability over training (the kinds: module doc)."""

    kind: Literal["linear", "decay", "fixed", "random"] = "linear"
    """"linear", "decay", "fixed" or "random" (module doc)"""
    start: float = 1.0
    """epsilon at the start ("linear", "decay")"""
    end: float = 0.05
    """the end of "linear", the floor of "decay" (epsilon)"""
    decay_steps: int = 50_000
    """steps from ``start`` to ``end`` ("linear")"""
    decay: float = 0.99975
    """factor per ``unit`` ("decay")"""
    unit: Literal["step", "episode"] = "step"
    """what ``decay`` counts: "step" or "episode" ("decay")"""
    fixed: float = 0.001
    """epsilon of "fixed" (the paper's 0.001)"""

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

    The defaults are generic values in the CleanRL / stable-baselines3 style (double DQN, Huber
    loss, gradient clip 10, linear exploration over 50k steps, an update every 4 steps). On
    CartPole-v1 they learn without solving it; ``benchmarks/dqn_cartpole.py`` holds the
    settings that solve CartPole. :data:`PAPER_DQN` is Table III; the ``[agent]`` section's
    default for the survey is :data:`QUICK_DQN`.
    """

    network: Literal["auto", "mlp", "light", "paper"] = "auto"
    """the Q-network: "auto", "mlp", "light" or "paper" (see :mod:`.networks`)"""
    mlp_hidden: tuple[int, ...] = (120, 84)
    """widths of the MLP encoder"""
    head_hidden: tuple[int, ...] = (128,)
    """hidden widths of the light network's head"""
    conv_channels: tuple[int, ...] = (32, 64, 64)
    """the light network's three convolutions' channels"""
    dueling: bool = False
    """V + A - mean A head"""
    double_dqn: bool = True
    """online argmax, target value"""
    learning_rate: float = 2.5e-4
    """Adam's learning rate"""
    gamma: float = 0.99
    """discount"""
    loss: Literal["huber", "mse"] = "huber"
    """"huber" = smooth L1 with beta 1, "mse" = the paper's squared TD error (15)"""
    max_grad_norm: float = 10.0
    """global gradient norm clip; 0 = none"""
    buffer_size: int = 50_000
    """replay capacity (L)"""
    batch_size: int = 64
    """minibatch (B)"""
    learning_starts: int = 1_000
    """env steps before the first update"""
    train_frequency: int = 4
    """env steps per update round"""
    gradient_steps: int = 1
    """Adam steps per round"""
    target_update: int = 1_000
    """target network update period (H), in ``target_update_unit``"""
    target_update_unit: Literal["step", "episode"] = "step"
    """the unit of ``target_update``: "step" or "episode" """
    tau: float = 1.0
    """1 = hard copy; < 1 = Polyak theta^ <- tau theta + (1 - tau) theta^ at each target update"""
    epsilon: EpsilonSchedule = field(default_factory=EpsilonSchedule)
    """the exploration schedule"""
    explore_repeat: int = 1
    """temporally extended epsilon-greedy ("ez-greedy" of Dabney et al. 2021, beyond the paper):
    an exploratory action is repeated for n steps, n uniform in 1..explore_repeat, during which
    the greedy policy is not consulted; 1 = plain epsilon-greedy. What is repeated is the env's
    ``continue_action(a)`` when the env has one (the survey env with relative actions:
    "straight on" after a sampled turn), else ``a``. Random single actions over the survey's
    48 moves rarely drive a straight survey line long enough to show a hyperbola; repeated
    ones do."""
    counterfactual_declare: bool = False
    """counterfactual declarations (beyond the paper; :mod:`.dqn` module doc): for an env with a
    terminal ``declare_action`` that reports ``info["declare_reward"]``, also store
    (s, declare, info["declare_reward"], s, terminated) for every state s in which the agent
    moved instead"""
    n_step: int = 1
    """n-step returns (:mod:`.dqn` module doc; 1 = Algorithm 1's one-step target)"""
    total_steps: int = 0
    """budget in env steps (0 = unset; the arguments of :func:`~pipelines.agents.dqn.train_dqn`
    override it; training stops at the first budget reached, counted over all resumed runs)"""
    total_episodes: int = 0
    """budget in episodes (as ``total_steps``)"""
    image_storage: Literal["float16", "uint8", "float32"] = "float16"
    """array type of the replay memory's images ("float16", "uint8", "float32")"""
    checkpoint_replay: bool = False
    """also checkpoint the replay memory"""
    seed: int = 0
    """seed of the training"""
    device: str = "cpu"
    """torch device ("cpu", "cuda", "auto")"""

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
        """:data:`PAPER_DQN` with the paper's own budget, M = :data:`PAPER_EPISODES` episodes (for
        :func:`~pipelines.agents.dqn.train_dqn` outside the stage, whose budget is the
        ``[agent]`` section's); ``overrides`` replace fields (e.g.
        ``epsilon=EpsilonSchedule("fixed")``)."""
        return replace(PAPER_DQN, **{"total_episodes": PAPER_EPISODES, **overrides})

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
    """Tabular Q-learning (:mod:`.tabular`)."""

    learning_rate: float = 0.1
    """alpha"""
    gamma: float = 0.99
    """discount"""
    epsilon: EpsilonSchedule = field(
        default_factory=lambda: EpsilonSchedule(kind="decay", end=0.01, decay_steps=10_000, unit="episode"))
    """the exploration schedule, the same type as the DQN's"""
    initial_q: float = 0.0
    """value of unvisited entries; > 0 = optimistic exploration"""
    seed: int = 0
    """seed of the training"""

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


#: The paper's Table III (and Table II's network): Adam lr 0.01, gamma 0.99, L = 5e4, B = 32,
#: epsilon 1 decayed by 0.99975 per episode to 0.001, target update every H = 5 steps, squared TD
#: loss, no gradient clipping, plain (not double) DQN, one update per step from the first full
#: minibatch on (Algorithm 1 samples from D at every step). Its M = 15,000 episodes
#: (:data:`PAPER_EPISODES`) is the paper preset's ``agent.total_episodes``: the stage owns the budget.
PAPER_DQN = DQNConfig(
    network="paper", dueling=False, double_dqn=False, learning_rate=0.01, gamma=0.99, loss="mse",
    max_grad_norm=0.0, buffer_size=50_000, batch_size=32, learning_starts=32, train_frequency=1,
    gradient_steps=1, target_update=5, target_update_unit="step", tau=1.0,
    epsilon=EpsilonSchedule(kind="decay", start=1.0, end=0.001, decay=0.99975, unit="episode", fixed=0.001))
#: the ``[agent]`` section's default exploration (the quick preset's): epsilon 1 -> 0.05,
#: multiplied by 0.9997 per env step
QUICK_EPSILON = EpsilonSchedule(kind="decay", start=1.0, end=0.05, decay=0.9997, unit="step", fixed=0.001)
#: the ``[agent]`` section's default DQN for the survey (the quick preset's: a light CNN, Double
#: DQN, squared loss, 4-step returns with gamma 0.9, repeated exploratory moves, counterfactual
#: declarations); why these values: docs/experiments.md, "Agent defaults (2026-12-13)"
QUICK_DQN = DQNConfig(network="auto", conv_channels=(16, 32, 32), learning_rate=5e-4, gamma=0.9, loss="mse",
                      buffer_size=20_000, batch_size=32, learning_starts=1_000, train_frequency=4,
                      target_update=1_000, double_dqn=True, dueling=False, epsilon=QUICK_EPSILON,
                      explore_repeat=16, counterfactual_declare=True, n_step=4)
#: the ``[agent]`` section's default tabular Q-learning (the paper's comparison), same gamma and
#: exploration as :data:`QUICK_DQN`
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

    Exploration (``train-agent --epsilon``): each algorithm's ``epsilon`` schedule
    (:class:`EpsilonSchedule`); "--epsilon decay" runs it as a "decay" schedule, "fixed" at its
    ``fixed`` value (the paper's 0.001), "random" at 1. SB3 (stable-baselines3's DQN,
    MultiInputPolicy, its NatureCNN on the B-scan with ``normalize_images=False``) gets the DQN's
    budget, replay size, batch, learning rate, gamma, train frequency, target update and
    learning start. Evaluation: ``eval_episodes`` on the held-out test sites, episode i on test
    site i mod n_sites, reset seed ``eval_seed + i``; greedy policies (epsilon 0).
    """

    total_steps: int = 60_000
    """env steps per training run (every policy: DQN, Q-learning, SB3's DQN and the random
    baseline get the same number)"""
    total_episodes: int = 0
    """episodes per training run (0 = no episode limit; the paper preset: 15,000)"""
    dqn: DQNConfig = QUICK_DQN
    """the DQN's :class:`DQNConfig` (default :data:`QUICK_DQN`; paper: :data:`PAPER_DQN`, Table II
    network and Table III values), set field by field with ``--set agent.dqn.learning_rate=...``;
    its seed, device and budget come from this section's (:data:`STAGE_OWNED_DQN_FIELDS`)"""
    qlearning: QLearningConfig = QUICK_QLEARNING
    """the tabular baseline's :class:`QLearningConfig`"""
    q_grid: int = 4
    """Q-learning's discretised state: ``q_grid`` x ``q_grid`` positions (x ``q_battery_bins`` x
    configuration x whether r_i > ``q_roi_threshold``)"""
    q_battery_bins: int = 3
    """Q-learning's discretised state: battery bins"""
    q_roi_threshold: float = 0.3
    """Q-learning's discretised state: the r_i threshold"""
    sb3_exploration_fraction: float = 0.75
    """SB3: linear exploration from the DQN's epsilon start to end over this fraction of the
    budget ("decay")"""
    sb3_learning_rate: float = 0.0
    """SB3's learning rate (0 = the DQN's)"""
    eval_episodes: int = 100
    """evaluation episodes on the held-out test sites"""
    eval_seed: int = 10_000
    """reset seed of evaluation episode 0 (episode i: ``eval_seed + i``)"""
    raster_spacing: float = 0.5
    """m between the conventional survey's parallel lines"""
    raster_window: int = 64
    """traces per window the conventional survey's offline processing runs the detector on, at
    half-window strides (64 = the agent's window W, 0 = whole lines)"""
    heuristic_slow_ri: float = 0.3
    """the heuristic slows down when r_i >= it"""
    heuristic_pass_m: float = 0.3
    """the heuristic declares once the RoI's centre lies this far behind the newest trace (m)"""
    heuristic_shift_m: float = 0.5
    """shift between the heuristic's sweep lines (m)"""
    heuristic_declare_ri: float = 0.3
    """the smallest r_i the heuristic declares on"""
    checkpoint_every: int = 50
    """episodes between checkpoints"""
    threads: int = 1
    """torch intra-op threads"""
    seed: int = 0
    """seed of the training runs (also the DQN's and Q-learning's)"""
    device: str = "cpu"
    """torch device of the training runs (also the DQN's)"""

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
