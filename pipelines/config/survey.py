"""The ``[survey]`` section: the survey environment and its sites."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields


#: Reward kinds of the survey environment (pipelines.survey.env module doc).
REWARD_KINDS: tuple[str, ...] = ("roi", "class", "combined", "gain")
RM_FORMS: tuple[str, ...] = ("confidence", "literal")
START_MODES: tuple[str, ...] = ("random", "centre")
BELIEF_PROBABILITIES: tuple[str, ...] = ("calibrated", "raw")


@dataclass(frozen=True)
class SurveyConfig:
    """Parameters of :class:`pipelines.survey.SurveyEnv` (the paper gives none of them; units in
    brackets). With the defaults, 100 steps at 0.25 m (25 m, ~700 traces at 3.5 cm) need ~64
    battery units of 50, so moving fast all the time empties the battery before ``max_steps``;
    slow moves do not."""

    area: float = 3.0
    """side A of the survey area [m], used by :func:`pipelines.survey.make_survey_env` to lay out
    sites (a given :class:`pipelines.survey.Site` carries its own)"""
    central: float = 0.5
    """the pipe axis passes through the central square of side central x A"""
    n_directions: int = 8
    """headings evenly spaced over 2 pi"""
    speeds: tuple[float, ...] = (0.1, 0.25)
    """distance per step [m]"""
    trace_spacing: float = 0.0
    """[m] between recorded traces; 0: each site's bank spacing"""
    image_size: int = 64
    """S of the S x S observation"""
    max_line_traces: int = 64
    """W, traces in the observed window"""
    min_line_traces: int = 4
    """fewest traces on the window before the perceptor runs"""
    battery_capacity: float = 50.0
    """[units]"""
    drain_per_metre: float = 2.0
    """[units/m]"""
    drain_per_trace: float = 0.02
    """[units/trace]"""
    max_steps: int = 100
    """steps per episode"""
    max_traces: int = 2000
    """traces per episode (the paper's "B-scan with a predefined number of traces")"""
    reward: str = "gain"
    """one of :data:`REWARD_KINDS` (:mod:`pipelines.survey.env` doc)"""
    eta: float = 1.0
    """weight of r_i"""
    rho: float = 1.0
    """weight of r_m"""
    success_bonus: float = 10.0
    """added on a successful declaration"""
    failure_penalty: float = 2.0
    """subtracted on a failed declaration"""
    step_cost: float = 0.02
    """per step (``gain`` only)"""
    budget_step_cost: float = 0.02
    """per step of an episode with a step budget (``gain`` only; :mod:`pipelines.survey.env`
    doc, "Step budget"); 0 was tried for the budget-aware DQN and did not help it (docs/experiments.md,
    2026-12-24 late night)"""
    exit_penalty: float = 2.0
    """subtracted on the step that leaves the area (:mod:`pipelines.survey.env` doc)"""
    percept_obs: bool = True
    """append the perceptor's r_i, confidence, line fill, RoI lag and width to the platform
    vector (:mod:`pipelines.survey.env` doc)"""
    rm_form: str = "confidence"
    """"confidence" (log N - H, acgpr) or "literal" (H, the paper's eq. 12)"""
    detect_threshold: float = 0.5
    """smallest top class probability a successful declaration needs (and the confidence that
    triggers ``auto_declare``)"""
    auto_declare: bool = False
    """declare automatically once the window has an RoI classified with confidence >=
    detect_threshold (with ``evidence``: once the belief's confidence is)"""
    evidence: bool = False
    """keep the episode's belief (:mod:`pipelines.survey.belief`: one view per line, the material
    posterior fused over the views' class probabilities (``belief_probabilities``), the apexes
    in ground coordinates), show it in the platform vector and judge a declaration on it
    (**beyond the paper**, whose test is the current window's RoI and class;
    :mod:`pipelines.survey.env` doc)"""
    belief_gate: float = 0.0
    """with ``evidence``, the belief fuses the views whose score (r_i x confidence) is at least
    this fraction of its best view's (0: every view, 1: the best only;
    :mod:`pipelines.survey.belief`)"""
    belief_probabilities: str = "calibrated"
    """with ``evidence``, which class probabilities the belief fuses and the success test's
    ``detect_threshold`` reads: "calibrated" (the stages load the perceptor temperature-scaled,
    :attr:`calibrated_perception`) or "raw" (the softmax every method reads without evidence)"""
    relative_actions: bool = False
    """the direction and frequency of a move action are a turn from the current heading and a
    shift from the current frequency (:mod:`pipelines.survey.env` doc)"""
    start: str = "random"
    """where an episode starts: "random" (uniform in the area, ``start_margin`` x A from its
    edges) or "centre" """
    start_margin: float = 0.1
    """distance of a random start from the area's edges, as a fraction of A"""
    start_freq: int = 0
    """the configuration (frequency index) before the first move"""

    def __post_init__(self):
        object.__setattr__(self, "speeds", tuple(float(v) for v in self.speeds))
        if self.reward not in REWARD_KINDS:
            raise ValueError(f"survey reward must be one of {', '.join(REWARD_KINDS)} (got {self.reward!r})")
        if self.rm_form not in RM_FORMS:
            raise ValueError(f"survey rm_form must be one of {', '.join(RM_FORMS)} (got {self.rm_form!r})")
        if self.start not in START_MODES:
            raise ValueError(f"survey start must be one of {', '.join(START_MODES)} (got {self.start!r})")
        if not self.speeds or not all(v > 0 for v in self.speeds):
            raise ValueError(f"survey speeds must be positive distances per step (got {self.speeds})")
        for name in ("area", "battery_capacity"):
            if not getattr(self, name) > 0:
                raise ValueError(f"survey {name} must be positive (got {getattr(self, name)})")
        if self.trace_spacing < 0:
            raise ValueError(f"survey trace_spacing must be >= 0 (0 = the site's spacing; got {self.trace_spacing})")
        for name in ("n_directions", "image_size", "max_line_traces", "max_steps", "max_traces"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"survey {name} must be at least 1 (got {getattr(self, name)})")
        if self.min_line_traces < 2:
            raise ValueError(f"survey min_line_traces must be at least 2 (got {self.min_line_traces})")
        for name in ("drain_per_metre", "drain_per_trace", "success_bonus", "failure_penalty", "step_cost",
                     "budget_step_cost", "exit_penalty"):
            if getattr(self, name) < 0:
                raise ValueError(f"survey {name} must be >= 0 (got {getattr(self, name)})")
        if not 0 <= self.start_margin < 0.5:
            raise ValueError(f"survey start_margin must be in [0, 0.5) (got {self.start_margin})")
        if not 0 < self.central <= 1:
            raise ValueError(f"survey central must be in (0, 1] (got {self.central})")
        if not 0 <= self.belief_gate <= 1:
            raise ValueError(f"survey belief_gate must be in [0, 1] (got {self.belief_gate})")
        if self.belief_probabilities not in BELIEF_PROBABILITIES:
            raise ValueError(f"survey belief_probabilities must be one of {', '.join(BELIEF_PROBABILITIES)} "
                             f"(got {self.belief_probabilities!r})")

    @property
    def calibrated_perception(self) -> bool:
        """Whether the stages load the perceptor temperature-scaled: with ``evidence`` and
        ``belief_probabilities`` "calibrated"."""
        return self.evidence and self.belief_probabilities == "calibrated"

    @classmethod
    def from_dict(cls, d: dict) -> "SurveyConfig":
        known = {f.name for f in fields(cls)}
        extra = set(d) - known
        if extra:
            raise ValueError(f"unknown survey config field(s): {', '.join(sorted(extra))}")
        return cls(**d)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["speeds"] = list(self.speeds)
        return d


@dataclass(frozen=True)
class SurveyStageConfig(SurveyConfig):
    """The ``[survey]`` section: the survey environment of the train-agent stage (every field
    of :class:`SurveyConfig`; ``reward`` is the reward of the headline runs and the default of
    ``train-agent --reward``; the Fig. 10 convergence runs set their own) and its sites.

    Defaults that differ from :class:`SurveyConfig`'s (``relative_actions`` True, ``start_freq`` 1,
    ``exit_penalty`` 2.0, ``percept_obs`` True) and why: docs/experiments.md, "Survey defaults (2026-12-13)";
    ``evidence`` stays False (the paper's last-window test, the classifier's raw softmax) until the
    belief helps: docs/experiments.md, "Evidence over an episode".
    """

    relative_actions: bool = True
    """as :class:`SurveyConfig`'s, on for the stage"""
    start_freq: int = 1
    """as :class:`SurveyConfig`'s (configuration 1 for the stage)"""
    n_train_sites: int = 1000
    """sites laid out from the train split's scenes (scenes are reused under new random pipe
    axes when there are more sites than scenes; 0 = one per scene)"""
    n_test_sites: int = 0
    """sites laid out from the test split's scenes (as ``n_train_sites``)"""
    site_seed: int = 0
    """seeds the layouts (test sites use site_seed + 1)"""

    def env_config(self, reward: str | None = None) -> SurveyConfig:
        """The environment's own :class:`SurveyConfig` (site fields dropped), with ``reward``
        (default: this section's)."""
        values = {f.name: getattr(self, f.name) for f in fields(SurveyConfig)}
        if reward is not None:
            values["reward"] = reward
        return SurveyConfig(**values)
