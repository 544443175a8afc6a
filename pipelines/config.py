"""Typed configurations and presets (smoke, quick, paper) of the pipeline's stages.

Every field can be overridden from the command line (``--set generate.n_traces=32``; a field
of an embedded config by its path, ``--set agent.dqn.epsilon.end=0.1``) or a TOML file
(``[agent.dqn]`` tables); :func:`apply_overrides` does that with type checks and names a bad
field.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pipelines.agents.settings import DQNConfig, EpsilonSchedule, QLearningConfig


class ConfigError(ValueError):
    """A preset, field or value that does not exist or is impossible; names it."""


@dataclass(frozen=True)
class GenerateConfig:
    """The dataset stage (docs/design.md section 4). Lengths in metres, frequencies in Hz, times in s.

    family: "soil" (buried pipes under the four media, every field below) or "wall" (indoor
    walls at 1.6 GHz, the ``[walls]`` section; the fields below are then unused).
    scenes_per_material: scenes per pipe material (each simulated at every frequency).
    frequencies: Ricker centre frequencies (low, mid, high) of the antenna configurations.
    n_traces: traces per B-scan, equally spaced over the scene's survey line (centred on it).
    trace_spacing: metres between traces; 0 = each scene's spatial Nyquist spacing, a quarter
    wavelength at the highest frequency in its medium (pipelines.scenes.line).
    line_length: the longest survey line (m); a scene's line is (n_traces - 1) x spacing,
    capped here.
    n_samples: time samples per stored trace after anti-aliased resampling to ``time_window``.
    diameter, depth, x_offset: (min, max) ranges sampled for the pipe.
    sand, clay: (min, max) ranges for soil fractions; mv: water-fraction range of the soil.
    media, surfaces, materials, fills: the categories sampled (balanced, stratified).
    cells_per_wavelength: grid resolution at ~2.8 x the centre frequency in the soil.
    air_gap: air above the ground inside the domain (antenna at the surface, in the air).
    margin: extra soil below the pipe and beside the line.
    n_soil_materials: Peplinski materials in a heterogeneous (fractal) soil.
    split: (train, val, test) fractions of scenes; shard_size: scenes per shard file.
    seed: master seed of the sampler.
    """

    family: str = "soil"
    scenes_per_material: int = 100
    # quick: 32 traces at a quarter wavelength (500 MHz) hold the whole hyperbola in 97 % of
    # the in-window B-scans; 250/375/500 MHz keep 300 scenes near 8.5 min on 2 cores
    # (7.1e11 cell updates). 250/400/600 MHz needs 36 traces and 1.1e12 (~14 min). Measured
    # in docs/experiments.md. The smoke and paper presets set their own frequencies and lines.
    frequencies: tuple[float, float, float] = (250e6, 375e6, 500e6)
    n_traces: int = 32
    n_samples: int = 256
    trace_spacing: float = 0.0
    line_length: float = 2.0
    time_window: float = 15e-9
    diameter: tuple[float, float] = (0.03, 0.3)
    depth: tuple[float, float] = (0.1, 0.5)
    x_offset: tuple[float, float] = (-0.15, 0.15)
    sand: tuple[float, float] = (0.1, 0.9)
    clay: tuple[float, float] = (0.05, 0.5)
    mv: tuple[float, float] = (0.001, 0.25)
    media: tuple[str, ...] = ("dry_sand", "wet_sand", "pavement", "heterogeneous")
    surfaces: tuple[str, ...] = ("smooth", "rough", "water", "grass")
    materials: tuple[str, ...] = ("metal", "pvc", "concrete")
    fills: tuple[str, ...] = ("solid", "air", "water")
    cells_per_wavelength: float = 10.0
    air_gap: float = 0.06
    margin: float = 0.1
    n_soil_materials: int = 8
    split: tuple[float, float, float] = (0.7, 0.15, 0.15)
    shard_size: int = 16
    seed: int = 0
    store_dtype: str = "float16"



@dataclass(frozen=True)
class WallConfig:
    """The wall scene family (``generate.family = "wall"``, the ``pgpr`` preset): indoor walls
    at 1.6 GHz that resemble P-GPR's acquisition (pipelines.scenes.walls). Lengths in metres,
    times in seconds, frequencies in Hz; (min, max) ranges are sampled uniformly per scene.

    n_scenes, split, seed, shard_size, store_dtype: as the generate section's.
    frequency: the antenna centre frequency; time_window, n_samples: the stored record (8 ns of
    image plus 0.5 ns the renderer may cut from the start as pre-trigger: 272 samples of
    31.25 ps, so 256 rows cover 8 ns as in P-GPR). cells_per_wavelength: at 2.8 x frequency in
    the slowest wall material. trace_spacing: 0 = a quarter wavelength in that material.
    line_length: survey lines of 0.5-3 m (P-GPR's 95-3,081 columns at ~2 mm). chunk_traces,
    margin: each chunk of traces is simulated on its own domain with that much wall beside it.
    wall_types: "concrete" (reinforced) and/or "brick"; thickness of the structural wall;
    concrete_eps/sigma, brick_eps/sigma; plaster_thickness/eps; tile_probability and
    tile_thickness/eps; mortar_spacing/eps (brick joints); rebar_spacing, rebar_diameter,
    rebar_cover (below the plaster), second_layer_probability, layer_gap; pipe_count_weights
    (relative weights of 0, 1, 2, ... pipes per line); ppr_diameter/eps (water-filled PPR),
    pvc_diameter/eps (air-filled PVC conduit), pipe_depth (surface to the pipe's top);
    antenna_gap (air between the antennas and the wall).
    box_delay_periods, box_above_periods, box_below_periods: the label box of a hyperbola
    (pipelines.scenes.walls.wall_truth), fitted to the median size of P-GPR's train labels.
    """

    n_scenes: int = 96
    split: tuple[float, float, float] = (0.8, 0.2, 0.0)
    seed: int = 0
    shard_size: int = 8
    store_dtype: str = "float16"
    frequency: float = 1.6e9
    time_window: float = 8.5e-9
    n_samples: int = 272
    cells_per_wavelength: float = 10.0
    trace_spacing: float = 0.0
    line_length: tuple[float, float] = (0.5, 3.0)
    chunk_traces: int = 32
    margin: float = 0.25
    wall_types: tuple[str, ...] = ("concrete", "brick")
    thickness: tuple[float, float] = (0.1, 0.24)
    concrete_eps: tuple[float, float] = (5.5, 9.0)
    concrete_sigma: tuple[float, float] = (0.005, 0.04)
    brick_eps: tuple[float, float] = (3.0, 5.5)
    brick_sigma: tuple[float, float] = (0.002, 0.02)
    plaster_thickness: tuple[float, float] = (0.01, 0.03)
    plaster_eps: tuple[float, float] = (2.5, 5.0)
    tile_probability: float = 0.3
    tile_thickness: tuple[float, float] = (0.006, 0.012)
    tile_eps: tuple[float, float] = (5.0, 8.0)
    mortar_spacing: tuple[float, float] = (0.2, 0.6)
    mortar_eps: tuple[float, float] = (5.0, 8.0)
    rebar_spacing: tuple[float, float] = (0.1, 0.3)
    rebar_diameter: tuple[float, float] = (0.006, 0.02)
    rebar_cover: tuple[float, float] = (0.015, 0.05)
    second_layer_probability: float = 0.5
    layer_gap: tuple[float, float] = (0.04, 0.1)
    pipe_count_weights: tuple[float, ...] = (0.2, 0.4, 0.25, 0.15)
    ppr_diameter: tuple[float, float] = (0.02, 0.032)
    ppr_eps: tuple[float, float] = (2.2, 2.6)
    pvc_diameter: tuple[float, float] = (0.016, 0.032)
    pvc_eps: tuple[float, float] = (2.8, 3.4)
    pipe_depth: tuple[float, float] = (0.01, 0.05)
    antenna_gap: tuple[float, float] = (0.002, 0.01)
    box_delay_periods: float = 0.5
    box_above_periods: float = 0.5
    box_below_periods: float = 0.5

@dataclass(frozen=True)
class DetectorConfig:
    """The train-detector stage (pipelines.detector.stage): a CenterNet pretrained on the wall
    family's simulations with randomised rendering, fine-tuned on P-GPR's train split, every
    choice (checkpoint, score threshold) made on P-GPR val; P-GPR test is never read.

    pretrain_steps / finetune_steps: optimiser steps of each phase; the real-only baseline
    trains for both together. batch_size, crop_width (columns, a multiple of 32),
    pretrain_lr / finetune_lr (Adam, cosine), eval_every (steps between validation scores),
    size_weight (of the L1 loss on log box size beside the centre heatmap's focal loss).
    real_fractions: also fine-tune on these fractions of the P-GPR train images (seeded
    subsets), to see how many real labels the pretraining saves. experiments: run the real-only
    and fewer-labels experiments too (False: pretrain and fine-tune only, the shipped model).
    pgpr_root: P-GPR ("" = $ACGPR_PGPR_ROOT or shared/datasets/p-gpr beside the checkout).
    threads: torch CPU threads (0 = torch's default). seed.
    """

    pretrain_steps: int = 1200
    finetune_steps: int = 1200
    batch_size: int = 12
    crop_width: int = 320
    pretrain_lr: float = 2e-3
    finetune_lr: float = 1e-3
    eval_every: int = 200
    size_weight: float = 1.0
    real_fractions: tuple[float, ...] = (0.25, 0.5)
    experiments: bool = True
    pgpr_root: str = ""
    threads: int = 0
    seed: int = 0


@dataclass(frozen=True)
class RoiConfig:
    """The build-roi stage: the grid searched to calibrate the detector on the training split.

    alphas: Renyi entropy orders tried; smooth_samples / smooth_traces: entropy-curve smoothing
    windows tried (samples / traces); gains: time-varying gains tried ("none", "power" = t/T,
    "power:P" = (t/T)^P, "exp" = +40 dB over the record, "exp:DB"); thresholds: which Otsu
    threshold bounds the run ("upper", the paper's, and/or "lower"); max_train_bscans: cap on
    training B-scans used for calibration (0 = all); seed: of that sample.
    refine, refine_mute, refine_onset, refine_before, refine_after, refine_lateral: the box
    refinement grid (``RoiDetectorConfig.refine``, ours), searched after the entropy grid with
    its best point on the same B-scans; "none" (the paper's box) competes.

    Why the default grid brackets these values: docs/experiments.md, "RoI calibration grid (2026-12-13)".
    """

    alphas: tuple[float, ...] = (0.5, 1.0)
    smooth_samples: tuple[int, ...] = (31, 61)
    smooth_traces: tuple[int, ...] = (9, 13)
    gains: tuple[str, ...] = ("power:2", "power:3")
    thresholds: tuple[str, ...] = ("upper",)
    max_train_bscans: int = 300
    seed: int = 0
    refine: tuple[str, ...] = ("none", "energy")
    refine_mute: tuple[float, ...] = (1.25, 1.5, 1.75)
    refine_onset: tuple[float, ...] = (0.1, 0.2, 0.3)
    refine_before: tuple[float, ...] = (1.0, 1.5)
    refine_after: tuple[float, ...] = (3.0, 4.0, 5.0)
    refine_lateral: tuple[float, ...] = (0.01, 0.02, 0.05)


@dataclass(frozen=True)
class ClassifierConfig:
    """The train-classifier stage (paper Table II; Adam lr 1e-3, batch 64).

    epochs: maximum epochs; patience: early-stopping epochs without validation improvement;
    crop_source: "detected" (the calibrated RoI detector's box, as the agent sees it) or
    "truth" (the ground-truth box); augment: random flips/shifts of training crops;
    shift_pixels: largest random shift (crop pixels, each axis) of the augmentation;
    dropout, hidden: the Table II network's dropout rate and dense width;
    threads: CPU threads torch uses while training (0 = torch's default; 1 is fastest for
    this small network on a shared 2-core machine: 0.6 s/epoch vs 4 s with 2 contended threads); seed;
    learning_curve: fractions (each in (0, 1)) of the training scenes on which the stage also
    trains and scores the same network, to show how accuracy grows with data (metrics.json
    ``learning_curve``; each costs about one more training of the B-scan crops alone; () skips it).
    survey_sites: survey sites laid out over the training scenes whose survey windows'
    RoI crops join the training crops (0: B-scan crops only; full W-trace windows of lines
    through the area's central square); then the val and test sites' windows (lines from a
    random start, as an agent's) select the epoch, fit the temperature and are scored
    (:mod:`pipelines.classifier.survey_windows`); survey_lines: lines per site;
    survey_stride: traces between the ends of successive val and test windows on a line.

    Crop representations tried: docs/experiments.md, "Classifier crops (2026-12-13)".
    """

    # epochs / patience chosen on the quick preset's val split: with 30 / 6 training stopped
    # near epoch 10 at chance level (val accuracy 0.33-0.38); the best val epochs were 35-85.
    epochs: int = 100
    batch_size: int = 64
    learning_rate: float = 1e-3
    patience: int = 25
    crop_source: str = "detected"
    augment: bool = True
    shift_pixels: int = 4
    dropout: float = 0.3
    hidden: int = 256
    threads: int = 1
    seed: int = 0
    learning_curve: tuple[float, ...] = (0.25, 0.5)
    survey_sites: int = 0
    survey_lines: int = 8
    survey_stride: int = 16

    def __post_init__(self):
        if self.crop_source not in ("detected", "truth"):
            raise ValueError(f"crop_source must be detected or truth (got '{self.crop_source}')")
        for name in ("epochs", "batch_size", "patience", "hidden"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1 (got {getattr(self, name)})")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be positive (got {self.learning_rate})")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"dropout must be in [0, 1) (got {self.dropout})")
        if any(not 0 < f < 1 for f in self.learning_curve):
            raise ValueError(f"learning_curve fractions must lie in (0, 1) (got {list(self.learning_curve)})")
        if self.survey_sites < 0:
            raise ValueError(f"survey_sites must be >= 0 (got {self.survey_sites})")
        for name in ("survey_lines", "survey_stride"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1 (got {getattr(self, name)})")
        if not 0 <= self.shift_pixels < 32:  # half the 64-pixel crop
            raise ValueError(f"shift_pixels must be in [0, 32) (got {self.shift_pixels})")


#: Reward kinds of the survey environment (pipelines.survey.env module doc).
REWARD_KINDS: tuple[str, ...] = ("roi", "class", "combined", "gain")
RM_FORMS: tuple[str, ...] = ("confidence", "literal")
START_MODES: tuple[str, ...] = ("random", "centre")
BELIEF_PROBABILITIES: tuple[str, ...] = ("calibrated", "raw")


@dataclass(frozen=True)
class SurveyConfig:
    """Parameters of :class:`pipelines.survey.SurveyEnv` (the paper gives none of them; units in brackets).

    area: side A of the survey area [m], used by :func:`pipelines.survey.make_survey_env` to lay out sites
    (a given :class:`pipelines.survey.Site` carries its own). central: the pipe axis passes through the
    central square of side central x A.
    n_directions: headings evenly spaced over 2 pi. speeds: distance per step [m].
    trace_spacing: [m] between recorded traces; 0: each site's bank spacing.
    image_size: S of the S x S observation. max_line_traces: W, traces in the observed window.
    min_line_traces: fewest traces on the window before the perceptor runs.
    battery_capacity [units], drain_per_metre [units/m], drain_per_trace [units/trace]:
    with the defaults, 100 steps at 0.25 m (25 m, ~700 traces at 3.5 cm) need ~64 units of 50,
    so moving fast all the time empties the battery before ``max_steps``; slow moves do not.
    max_steps: steps per episode. max_traces: traces per episode (the paper's "B-scan with a
    predefined number of traces").
    reward: one of :data:`REWARD_KINDS` (:mod:`pipelines.survey.env` doc). eta, rho: weights of r_i and r_m.
    success_bonus, failure_penalty: added / subtracted on a declaration. step_cost: per step
    (``gain`` only). exit_penalty: subtracted on the step that leaves the area (:mod:`pipelines.survey.env` doc).
    percept_obs: append the perceptor's r_i, confidence, line fill, RoI lag and width to the
    platform vector (:mod:`pipelines.survey.env` doc).
    rm_form: "confidence" (log N - H, acgpr) or "literal" (H, the paper's eq. 12).
    detect_threshold: smallest top class probability a successful declaration needs (and the
    confidence that triggers ``auto_declare``).
    auto_declare: declare automatically once the window has an RoI classified with
    confidence >= detect_threshold (with ``evidence``: once the belief's confidence is).
    evidence: keep the episode's belief (:mod:`pipelines.survey.belief`: one view per line, the
    material posterior fused over the views' class probabilities (``belief_probabilities``),
    the apexes in ground coordinates), show it in the platform vector and judge a declaration
    on it (**beyond the paper**, whose test is the current window's RoI and class;
    :mod:`pipelines.survey.env` doc).
    belief_gate: with ``evidence``, the belief fuses the views whose score (r_i x confidence) is
    at least this fraction of its best view's (0: every view, 1: the best only;
    :mod:`pipelines.survey.belief`).
    belief_probabilities: with ``evidence``, which class probabilities the belief fuses and the
    success test's ``detect_threshold`` reads: "calibrated" (the stages load the perceptor
    temperature-scaled, :attr:`calibrated_perception`) or "raw" (the softmax every method reads
    without evidence).
    relative_actions: the direction and frequency of a move action are a turn from the
    current heading and a shift from the current frequency (:mod:`pipelines.survey.env` doc).
    start: "random" (uniform in the area, ``start_margin`` x A from its edges) or "centre".
    start_freq: the configuration (frequency index) before the first move.
    """

    area: float = 3.0
    central: float = 0.5
    n_directions: int = 8
    speeds: tuple[float, ...] = (0.1, 0.25)
    trace_spacing: float = 0.0
    image_size: int = 64
    max_line_traces: int = 64
    min_line_traces: int = 4
    battery_capacity: float = 50.0
    drain_per_metre: float = 2.0
    drain_per_trace: float = 0.02
    max_steps: int = 100
    max_traces: int = 2000
    reward: str = "gain"
    eta: float = 1.0
    rho: float = 1.0
    success_bonus: float = 10.0
    failure_penalty: float = 2.0
    step_cost: float = 0.02
    exit_penalty: float = 2.0
    percept_obs: bool = True
    rm_form: str = "confidence"
    detect_threshold: float = 0.5
    auto_declare: bool = False
    evidence: bool = False
    belief_gate: float = 0.0
    belief_probabilities: str = "calibrated"
    relative_actions: bool = False
    start: str = "random"
    start_margin: float = 0.1
    start_freq: int = 0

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
                     "exit_penalty"):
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

    n_train_sites / n_test_sites: sites laid out from the train / test split's scenes (scenes
    are reused under new random pipe axes when there are more sites than scenes; 0 = one per
    scene); site_seed: seeds the layouts (test sites use site_seed + 1).

    Defaults that differ from :class:`SurveyConfig`'s (``relative_actions`` True, ``start_freq`` 1,
    ``exit_penalty`` 2.0, ``percept_obs`` True) and why: docs/experiments.md, "Survey defaults (2026-12-13)";
    ``evidence`` stays False (the paper's last-window test, the classifier's raw softmax) until the
    belief helps: docs/experiments.md, "Evidence over an episode".
    """

    relative_actions: bool = True
    start_freq: int = 1
    n_train_sites: int = 1000
    n_test_sites: int = 0
    site_seed: int = 0

    def env_config(self, reward: str | None = None) -> SurveyConfig:
        """The environment's own :class:`SurveyConfig` (site fields dropped), with ``reward``
        (default: this section's)."""
        values = {f.name: getattr(self, f.name) for f in fields(SurveyConfig)}
        if reward is not None:
            values["reward"] = reward
        return SurveyConfig(**values)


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
    ``dqn``: the DQN's :class:`~pipelines.agents.settings.DQNConfig` (quick: :data:`QUICK_DQN`;
    paper: ``DQNConfig.paper()``, Table II network and Table III values), set field by field
    with ``--set agent.dqn.learning_rate=...``; its seed, device and budget come from this
    section's (``STAGE_OWNED_DQN_FIELDS``). ``qlearning``: the tabular baseline's
    :class:`~pipelines.agents.settings.QLearningConfig`, and its discretised state (``q_grid``
    x ``q_grid`` positions x ``q_battery_bins`` x configuration x whether r_i >
    ``q_roi_threshold``).
    Exploration (``train-agent --epsilon``): each algorithm's ``epsilon`` schedule
    (:class:`~pipelines.agents.settings.EpsilonSchedule`); "--epsilon decay" runs it as a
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


@dataclass(frozen=True)
class EvaluateConfig:
    """The evaluate stage (docs/design.md section 9; the paper's section V). Lengths in metres.

    Controlled-factor test sites (Figs. 7 and 8), each sweep point its own small dataset made
    by the generate stage (cached under ``evaluate/sweeps/<point>/``) from the run's generate
    config with one factor pinned and the others held or sampled as stated:
    ``clay_values`` / ``sand_values``: Fig. 7's fractions, heterogeneous soil, pipe of
    ``sweep_diameter`` at ``sweep_depth`` (the other fraction sampled in its feasible range,
    sand + clay <= 1); ``diameter_values`` / ``depth_values``: Fig. 8, in each of
    ``sweep_media`` (depth held at ``sweep_depth`` / diameter at ``sweep_diameter``).
    Materials, fills and surfaces are sampled as in the dataset. ``sweep_scenes_per_material``
    scenes per material and point; ``sweep_sites`` test sites per point (random pipe axes over
    those scenes) and ``sweep_episodes`` episodes per point and method in ``sweep_methods``.

    Convergence (Fig. 10, Table IV): the DQN under each epsilon policy of
    ``convergence_epsilons`` and tabular Q-learning, each with each reward of
    ``convergence_rewards``, trained for ``convergence_steps`` env steps on the train sites.
    Converged at the first episode after which the moving average of the episode return over
    ``convergence_window`` episodes stays within ``convergence_tolerance`` x (max - min of the
    moving average) of its final value.

    ``pgpr_root``: the P-GPR dataset ("" = ``shared/datasets/p-gpr`` beside the checkout; a
    missing dataset is reported, not an error); ``pgpr_splits``: its splits evaluated (all are
    test data: nothing is fitted to P-GPR); ``pgpr_images``: the first N images of each
    split only (0 = all; the smoke preset reads 8). ``workers``: processes for the independent
    training runs (in ``acgpr run`` with the sweep datasets queued behind them), the headline
    comparison's methods and the sweep evaluations (1 = in process). ``seed``: of the sweep scenes/sites.

    ``headline_seeds``: training seeds of each learned method in the headline (DQN, SB3 DQN,
    Q-learning): ``agent.seed``, ``agent.seed + 1``, ...; the extra runs go to
    ``agent/seeds/`` and the headline reports each seed and their mean and spread.
    """

    clay_values: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    sand_values: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    diameter_values: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3)
    depth_values: tuple[float, ...] = (0.1, 0.2, 0.3, 0.45)
    sweep_media: tuple[str, ...] = ("dry_sand", "pavement", "heterogeneous")
    sweep_diameter: float = 0.15
    sweep_depth: float = 0.3
    sweep_scenes_per_material: int = 1
    sweep_sites: int = 6
    sweep_episodes: int = 12
    sweep_methods: tuple[str, ...] = ("dqn", "raster")
    convergence_rewards: tuple[str, ...] = ("roi", "class", "combined")
    convergence_epsilons: tuple[str, ...] = ("decay", "fixed", "random")
    convergence_steps: int = 4_000
    convergence_window: int = 20
    convergence_tolerance: float = 0.1
    pgpr_root: str = ""
    pgpr_splits: tuple[str, ...] = ("val", "train")
    pgpr_images: int = 0
    workers: int = 2
    seed: int = 7
    headline_seeds: int = 1

    def __post_init__(self):
        if self.headline_seeds < 1:
            raise ValueError(f"headline_seeds must be at least 1 (got {self.headline_seeds})")
        if self.pgpr_images < 0:
            raise ValueError(f"pgpr_images must be >= 0 (0 = every image; got {self.pgpr_images})")


@dataclass(frozen=True)
class PipelineConfig:
    """All stages' configurations; more stages join as they are built."""

    preset: str = "quick"
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    walls: WallConfig = field(default_factory=WallConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    roi: RoiConfig = field(default_factory=RoiConfig)
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    survey: SurveyStageConfig = field(default_factory=SurveyStageConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)


PRESETS: dict[str, PipelineConfig] = {
    "smoke": PipelineConfig("smoke", GenerateConfig(scenes_per_material=4, n_traces=12, n_samples=128,
                                                    frequencies=(200e6, 300e6, 400e6), depth=(0.1, 0.3),
                                                    diameter=(0.05, 0.2), time_window=10e-9,
                                                    line_length=0.6, trace_spacing=0.6 / 11, shard_size=4),
                            survey=SurveyStageConfig(n_train_sites=0),
                            evaluate=EvaluateConfig(clay_values=(0.1, 0.9), sand_values=(0.1, 0.9),
                                                    diameter_values=(0.05, 0.2), depth_values=(0.15, 0.3),
                                                    sweep_media=("dry_sand",), sweep_diameter=0.1,
                                                    sweep_depth=0.2, sweep_sites=2, sweep_episodes=2,
                                                    convergence_steps=150, convergence_window=5, pgpr_splits=("val",),
                                                    pgpr_images=8, headline_seeds=2),
                            agent=AgentConfig(total_steps=300, eval_episodes=6, checkpoint_every=5,
                                              dqn=replace(QUICK_DQN, buffer_size=2_000, batch_size=32,
                                                          learning_starts=100, target_update=100,
                                                          epsilon=replace(QUICK_EPSILON, decay=0.99)),
                                              qlearning=replace(QUICK_QLEARNING,
                                                                epsilon=replace(QUICK_EPSILON, decay=0.99)))),
    # quick: the classifier also trains on 400 survey sites' windows (docs/experiments.md, "2026-12-21"); with
    # ~8x the crops per epoch its best val epochs came at 8-10, so patience 10; the learning curve's two extra
    # trainings are left to the paper preset to keep `acgpr run` within 30 minutes
    "quick": PipelineConfig("quick", GenerateConfig(),
                            classifier=ClassifierConfig(survey_sites=400, patience=10, learning_curve=()),
                            survey=SurveyStageConfig(), agent=AgentConfig()),
    "pgpr": PipelineConfig("pgpr", GenerateConfig(family="wall"), walls=WallConfig()),
    "paper": PipelineConfig("paper", GenerateConfig(scenes_per_material=4480, n_traces=64, n_samples=512,
                                                    frequencies=(400e6, 900e6, 1600e6),
                                                    depth=(0.1, 0.8), diameter=(0.02, 0.3),
                                                    line_length=1.2, trace_spacing=1.2 / 63, time_window=25e-9,
                                                    shard_size=64),
                            classifier=ClassifierConfig(survey_sites=2000),
                            survey=SurveyStageConfig(n_train_sites=0),
                            evaluate=EvaluateConfig(diameter_values=(0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3),
                                                    depth_values=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8),
                                                    clay_values=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
                                                    sand_values=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
                                                    sweep_diameter=0.05, sweep_scenes_per_material=10,
                                                    sweep_sites=60, sweep_episodes=100, convergence_steps=20_000,
                                                    convergence_window=100, workers=4),
                            agent=AgentConfig(total_steps=0, total_episodes=15_000, eval_episodes=500, device="auto",
                                              dqn=DQNConfig.paper(total_episodes=0),
                                              qlearning=replace(QUICK_QLEARNING, gamma=0.99,
                                                                epsilon=DQNConfig.paper().epsilon))),
}


def preset(name: str) -> PipelineConfig:
    """The named preset; ConfigError listing the known ones otherwise."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    return PRESETS[name]


def _coerce(value: Any, template: Any, where: str, fixed_length: bool = False) -> Any:
    """``value`` (a --set string or a TOML value) as the type of ``template``; ConfigError
    naming ``where`` (the key) once. Numbers must be finite; integers whole."""
    if isinstance(template, bool):
        if isinstance(value, str):
            if value.lower() in ("true", "1", "yes"):
                return True
            if value.lower() in ("false", "0", "no"):
                return False
            raise ConfigError(f"{where}: expected true or false, got '{value}'")
        if isinstance(value, bool) or (isinstance(value, int) and value in (0, 1)):
            return bool(value)
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    if isinstance(template, tuple):
        items = value
        if isinstance(value, str):
            items = [v.strip() for v in value.strip("()[]").split(",") if v.strip()]
        if not isinstance(items, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        proto = template[0] if template else ""
        out = tuple(_coerce(v, proto, where) for v in items)
        if fixed_length and len(out) != len(template):
            raise ConfigError(f"{where}: expected {len(template)} values, got {len(out)}")
        return out
    if isinstance(template, (int, float)):
        kind = "an integer" if isinstance(template, int) else "a finite number"
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ConfigError(f"{where}: expected {kind}, got {value!r}")
        try:
            if isinstance(template, int):
                if isinstance(value, int):
                    return value
                try:
                    return int(value)  # exact, also for integers beyond float precision
                except ValueError:
                    f = float(value)  # "1e3"
                    if not math.isfinite(f) or f != int(f):
                        raise ValueError from None
                    return int(f)
            f = float(value)
            if not math.isfinite(f):
                raise ValueError
            return f
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"{where}: expected {kind}, got {value!r}") from None
    if isinstance(value, (list, tuple, dict, bool)) or value is None:
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    return str(value)


def _override_target(sections: dict[str, Any], key: str) -> tuple[str, tuple[str, ...], Any, bool]:
    """(section, field path, template value, fixed length) of an override key such as
    ``generate.n_traces``, ``n_traces`` (a field of generate) or ``agent.dqn.epsilon.end`` (a
    field of a config embedded in a section); ConfigError if unknown."""
    if not isinstance(key, str):
        raise ConfigError(f"config keys must be strings (got {key!r})")
    parts = key.split(".")
    if len(parts) == 1:
        parts = ["generate", *parts]
    section, path = parts[0], tuple(parts[1:])
    if section not in sections:
        raise ConfigError(f"unknown config section '{section}' in '{key}' (known: {', '.join(sections)})")
    current, where = sections[section], f"[{section}]"
    for i, name in enumerate(path):
        known = {f.name for f in fields(current)}
        if name not in known:
            tables = [f.name for f in fields(current) if dataclasses.is_dataclass(getattr(current, f.name))
                      and name in {g.name for g in fields(getattr(current, f.name))}]
            hint = f"; did you mean {'.'.join([section, *path[:i], tables[0], name])}?" if tables else ""
            if section == "agent" and i == 0 and name in MOVED_AGENT_FIELDS:
                hint = f"; it moved to {MOVED_AGENT_FIELDS[name]}"
            raise ConfigError(f"unknown field '{name}' of {where} in '{key}' (known: {', '.join(sorted(known))}){hint}")
        value = getattr(current, name)
        if i < len(path) - 1:
            if not dataclasses.is_dataclass(value):
                raise ConfigError(f"'{key}': {where}.{name} is a value, not a table of fields")
            current, where = value, f"{where}.{name}"
    name = path[-1]
    template = getattr(current, name)
    if dataclasses.is_dataclass(template):
        subs = ", ".join(f.name for f in fields(template))
        raise ConfigError(f"'{key}' is a table of fields ({subs}): set one of them, e.g. {key}.{fields(template)[0].name}=...")
    ftype = str(next(f.type for f in fields(current) if f.name == name))
    fixed = ftype.startswith("tuple[") and "..." not in ftype  # tuple[float, float] vs tuple[str, ...]
    if template == () and ftype.startswith("tuple["):  # an empty default still says its element type
        template = ({"float": 0.0, "int": 0}.get(ftype[6:].split(",")[0].strip(), ""),)
    return section, path, template, fixed


def _replace_path(obj: Any, path: tuple[str, ...], value: Any) -> Any:
    """``obj`` (a frozen dataclass) with the field at ``path`` set to ``value``; each level's
    own validation runs."""
    if len(path) == 1:
        return replace(obj, **{path[0]: value})
    return replace(obj, **{path[0]: _replace_path(getattr(obj, path[0]), path[1:], value)})


def apply_overrides(cfg: PipelineConfig, overrides: dict[str, Any]) -> PipelineConfig:
    """Set ``section.field`` (or ``section.table.field``, or a bare field of ``generate``) to
    values, type-checked."""
    sections = {f.name: getattr(cfg, f.name) for f in fields(cfg) if dataclasses.is_dataclass(getattr(cfg, f.name))}
    new_sections = dict(sections)
    for key, value in overrides.items():
        section, path, template, fixed = _override_target(new_sections, key)
        coerced = _coerce(value, template, key, fixed)  # its ConfigError names the key once
        try:
            new_sections[section] = _replace_path(new_sections[section], path, coerced)
        except (ValueError, TypeError, ArithmeticError) as exc:  # a section's own validation
            msg = str(exc)
            raise ConfigError(msg if msg.startswith(f"{key}:") else f"{key}: {msg}") from None
    return replace(cfg, **new_sections)


def _is_table(sections: dict[str, Any], dotted: str) -> bool:
    """Whether ``dotted`` names a section or a config embedded in one (a TOML table there)."""
    parts = dotted.split(".")
    obj = sections.get(parts[0])
    for name in parts[1:]:
        if not dataclasses.is_dataclass(obj) or name not in {f.name for f in fields(obj)}:
            return False
        obj = getattr(obj, name)
    return dataclasses.is_dataclass(obj)


def _flatten_tables(data: dict[str, Any], sections: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """TOML tables of sections and embedded configs -> dotted override keys (a table anywhere
    else stays a value, for the type check to name)."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and _is_table(sections, name):
            flat.update(_flatten_tables(value, sections, f"{name}."))
        else:
            flat[name] = value
    return flat


def load_overrides(path: str | Path) -> dict[str, Any]:
    """Flatten a TOML file of ``[section] field = value`` tables (and ``[section.table]``
    ones for embedded configs) into override keys."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such config file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a config file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config file ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    # keys and types now, so that the error names this file; values are checked again, with
    # the sections' own validation, when the overrides are applied
    defaults = PipelineConfig()
    sections = {f.name: getattr(defaults, f.name) for f in fields(defaults)
                if dataclasses.is_dataclass(getattr(defaults, f.name))}
    flat = _flatten_tables(data, sections)
    for key, value in flat.items():
        try:
            _, _, template, fixed = _override_target(sections, key)
            _coerce(value, template, key, fixed)
        except ConfigError as exc:
            raise ConfigError(f"{exc} (in {p})") from None
    return flat


def config_dict(cfg: Any) -> dict:
    """A JSON-ready dict of a config dataclass (tuples become lists)."""
    return dataclasses.asdict(cfg)


def parse_sets(items: list[str]) -> dict[str, str]:
    """``section.field=value`` strings -> overrides; ConfigError names a malformed one."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects section.field=value (got '{item}')")
        out[key.strip()] = value.strip()
    return out


def resolve_config(preset_name: str, config_files: list[str | Path] = (), sets: list[str] = ()) -> PipelineConfig:
    """The preset, then each TOML file's overrides in order, then the ``--set`` overrides."""
    overrides: dict[str, Any] = {}
    for path in config_files:
        overrides.update(load_overrides(path))
    overrides.update(parse_sets(list(sets)))
    return apply_overrides(preset(preset_name), overrides)
