"""Typed configurations and presets (smoke, quick, paper) of the pipeline's stages.

Every field can be overridden from the command line (``--set generate.n_traces=32``) or a
TOML file; :func:`apply_overrides` does that with type checks and names a bad field.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A preset, field or value that does not exist or is impossible; names it."""


@dataclass(frozen=True)
class GenerateConfig:
    """The dataset stage (DESIGN section 4). Lengths in metres, frequencies in Hz, times in s.

    scenes_per_material: scenes per pipe material (each simulated at every frequency).
    frequencies: Ricker centre frequencies (low, mid, high) of the antenna configurations.
    n_traces: traces per B-scan, equally spaced over ``line_length`` centred on the scene.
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

    scenes_per_material: int = 100
    # quick: 250/400/600 MHz keeps 300 scenes x 3 frequencies near 7 min of engine time on
    # 2 cores (~1.4 s a scene at ~1.2 Gcells/s on Debye soils); 300/500/800 MHz would take
    # ~16 min (cost grows as f^3). The smoke and paper presets set their own frequencies.
    frequencies: tuple[float, float, float] = (250e6, 400e6, 600e6)
    n_traces: int = 24
    n_samples: int = 256
    line_length: float = 0.8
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

    Defaults. Entropy grid: a wider search (4 alphas x 4 x 4 windows x 3 gains = 192 points,
    86 s on 2 cores) put the optimum at alpha 0.5, E(tau) window 61, E(w) window 13, gain
    (t/T)^2 (train mean IoU 0.427, hit 0.69; detector defaults 0.243); alpha 0.5-1, windows
    31-61 / 9-13 and gains (t/T)^2-(t/T)^3 were within 0.01 of it and "none" / the "lower"
    threshold far below, so the default grid is that 2 x 2 x 2 x 2 corner. Refinement: on the
    same 300 training B-scans of the quick dataset (2026-12-13) the energy refinement raised
    the mean IoU from 0.427 to 0.751 (hit 0.69 -> 0.92; test 0.426 -> 0.751, hit 0.733 ->
    0.925); mute 1.25-1.5 periods, onset 0.2, 1 period before and 4 after, lateral 0.02 were
    best (lateral 0, the entropy run's traces: 0.53; before 0.5: 0.68; after 2: 0.66), so the
    grid brackets those values.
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
    ``learning_curve``; each costs about one more training; () skips it).

    Crops (evidence, quick dataset, 3-fold scene-grouped cross-validation on train + val,
    2026-12-13; three-class / metal-vs-non-metal accuracy): the per-crop symmetric grayscale
    x / (2 max|x|) + 0.5 of the detector-preprocessed box (kept) 0.529 / 0.801; without
    background removal 0.537 / 0.791; a second plane with the amplitude relative to the
    direct wave (signed sqrt) 0.544 / 0.800; ground-truth boxes 0.582 / 0.856. On the val
    split alone a single-plane crop normalised by the direct wave instead of its own peak
    fell to 0.39 / 0.62. The differences between the detector-box variants are within the
    fold spread (+-0.04), so the defaults were left as they were; the energy-refined RoI
    boxes of build-roi (IoU 0.43 -> 0.75) did not change the accuracy either (0.531 / 0.775).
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


#: Reward kinds of the survey environment (pipelines.survey.env module doc).
REWARD_KINDS: tuple[str, ...] = ("roi", "class", "combined", "gain")
RM_FORMS: tuple[str, ...] = ("confidence", "literal")
START_MODES: tuple[str, ...] = ("random", "centre")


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
    confidence >= detect_threshold.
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

    Defaults that differ from :class:`SurveyConfig`'s, changed for the agents (issue #5 item 3;
    measured on data/quick_agent, 2026-12-13): ``relative_actions`` True: a move's direction
    and frequency are a turn and a shift, so "straight on" (extending the survey line) is one
    action per speed for the learner rather than one of 24 that depend on the state; the
    baselines move the same (heuristic on val: 16 % either way). ``start_freq`` 1: the middle
    frequency. ``exit_penalty`` 2.0 (= the failure penalty, also SurveyConfig's): without it
    the DQN learned to drive off the area, the cheapest end of an episode under the step cost
    (278 of its last 300 training episodes, 12 steps in the test evaluation). ``percept_obs``
    True: the perceptor's r_i, confidence, line fill, RoI lag and width join the platform
    vector; on heuristic sweeps over the train sites a declaration succeeds at 18 % of the
    steps with confidence 0.5-0.6 and 69 % with confidence >= 0.9, and at 7 % with the RoI
    centre < 0.1 W behind the newest trace against 29-33 % beyond 0.2 W, so these numbers
    carry the declare decision.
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


@dataclass(frozen=True)
class AgentConfig:
    """The train-agent stage (DESIGN section 8; the paper's Algorithm 1 and Table III).

    Budget: ``total_steps`` env steps per training run (every policy: DQN, Q-learning, SB3's
    DQN and the random baseline get the same number); ``total_episodes`` (0 = no episode
    limit; the paper preset: 15,000).
    DQN: ``dqn`` "ours" (pipelines.agents.DQNConfig defaults: light CNN, Double DQN, Huber loss)
    or "paper" (DQNConfig.paper(): Table II network, Table III values; meant for a GPU); the
    other DQN fields override DQNConfig's (network, learning_rate, gamma, buffer_size,
    batch_size, learning_starts, train_frequency, target_update, double_dqn, dueling).
    Exploration (``train-agent --epsilon``): "decay" multiplies epsilon by ``epsilon_decay``
    per ``epsilon_decay_unit`` from ``epsilon_start`` down to ``epsilon_end``; "fixed" is
    ``epsilon_fixed`` (the paper's 0.001); "random" is epsilon = 1.
    Q-learning (the paper's comparison): ``q_learning_rate``, and the discretised state
    (``q_grid`` x ``q_grid`` positions x ``q_battery_bins`` x configuration x whether r_i >
    ``q_roi_threshold``).
    SB3 (stable-baselines3's DQN, MultiInputPolicy, its NatureCNN on the B-scan with
    ``normalize_images=False``): same budget, replay size, batch, learning rate, gamma,
    train frequency, target update and learning start as ours; linear exploration from
    epsilon_start to epsilon_end over ``sb3_exploration_fraction`` of the budget ("decay").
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

    DQN additions (beyond the paper; pipelines.agents.dqn module doc): ``conv_channels`` of the
    light CNN; ``explore_repeat`` (an exploratory move is repeated 1..n steps, ez-greedy);
    ``counterfactual_declare`` (every visited state also teaches Q(s, declare) the payoff a
    declaration would earn there, an optimal-stopping device); ``loss`` ("mse" or "huber");
    ``n_step`` (n-step returns). SB3 and Q-learning get the same env, budget and gamma.

    Budget: ``total_steps`` 60,000 (from 20,000): on the fresh quick run's val sites (100 greedy
    episodes, seed 20,000, 2026-12-13) the DQN succeeded in 19 % of episodes
    after 60,000 steps against 7 % after 20,000 (declared 64 % vs 29 %, 48 vs 69 steps); 60,000
    steps took 478 s alone on one thread (126 steps/s), inside the 10-minute budget.
    The defaults are the quick preset's, chosen on the val split and the training curves of
    data/quick_agent (2026-12-13, 2-core machine shared with two other jobs, so wall times are
    1.5-2x inflated): ``conv_channels`` (16, 32, 32) instead of (32, 64, 64): one Adam step on
    a batch of 32 costs 12.7 ms instead of 38.6 ms (one thread), 20,000 env steps now take
    180-260 s (80-110 steps/s) instead of 436 s (46 steps/s). ``explore_repeat`` 16: uniform
    random moves reach a state where declaring would succeed at 0.23 % of steps, repeated ones
    (up to 8 / 16 steps) at 1.8 % / 4.7 %. ``counterfactual_declare``: without it the DQN made
    7-14 random declarations per 100 training episodes, none successful, and learned never to
    declare (Q(declare) -2.01 on good states vs -2.02 on bad). ``loss`` "mse": fitting
    Q(declare) to those payoffs offline, Huber separated good from bad states by 0.3 (-1.67 vs
    -1.96), the squared loss by 2.3 (0.56 vs -1.76) with the same ranking. ``gamma`` 0.9 and
    ``n_step`` 4 (with relative actions): greedy val success 6 % (75 % declared) against 0 %
    for gamma 0.99 / 0.95 and for n_step 8, 5 % for gamma 0.8; with gamma 0.99 the greedy
    policy drove about until the step limit (a bootstrapped truncation makes wandering look
    as good as a failed declaration). The paper preset keeps Table III's 0.99.
    Result on the 43 quick test sites (``acgpr train-agent --run quick_agent --policy dqn
    --compare``, 100 episodes, 20,000 env steps each): DQN 10 % success (95 % CI 6-17 %; 48
    steps, 7.1 m, 218 traces), SB3's DQN, Q-learning and random 0 %, the sweep heuristic 10 %
    (16 steps), the offline raster 15 % (82 steps, 20.5 m, 597 traces); DQN training took
    149 s (134 steps/s), SB3 324 s, Q-learning 74 s.
    """

    total_steps: int = 60_000
    total_episodes: int = 0
    dqn: str = "ours"
    network: str = "auto"
    conv_channels: tuple[int, ...] = (16, 32, 32)
    learning_rate: float = 5e-4
    gamma: float = 0.9
    buffer_size: int = 20_000
    batch_size: int = 32
    learning_starts: int = 1_000
    train_frequency: int = 4
    target_update: int = 1_000
    double_dqn: bool = True
    dueling: bool = False
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay: float = 0.9997
    epsilon_decay_unit: str = "step"
    epsilon_fixed: float = 0.001
    explore_repeat: int = 16
    counterfactual_declare: bool = True
    loss: str = "mse"
    n_step: int = 4
    q_learning_rate: float = 0.1
    q_grid: int = 4
    q_battery_bins: int = 3
    q_roi_threshold: float = 0.3
    sb3_exploration_fraction: float = 0.75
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


@dataclass(frozen=True)
class EvaluateConfig:
    """The evaluate stage (DESIGN section 9; the paper's section V). Lengths in metres.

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
    test data: nothing is fitted to P-GPR). ``workers``: processes for the independent
    training runs and sweep evaluations (1 = in process). ``seed``: of the sweep scenes/sites.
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
    workers: int = 2
    seed: int = 7


@dataclass(frozen=True)
class PipelineConfig:
    """All stages' configurations; more stages join as they are built."""

    preset: str = "quick"
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    roi: RoiConfig = field(default_factory=RoiConfig)
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    survey: SurveyStageConfig = field(default_factory=SurveyStageConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)


PRESETS: dict[str, PipelineConfig] = {
    "smoke": PipelineConfig("smoke", GenerateConfig(scenes_per_material=4, n_traces=12, n_samples=128,
                                                    frequencies=(200e6, 300e6, 400e6), depth=(0.1, 0.3),
                                                    diameter=(0.05, 0.2), time_window=10e-9,
                                                    line_length=0.6, shard_size=4),
                            survey=SurveyStageConfig(n_train_sites=0),
                            evaluate=EvaluateConfig(clay_values=(0.1, 0.9), sand_values=(0.1, 0.9),
                                                    diameter_values=(0.05, 0.2), depth_values=(0.15, 0.3),
                                                    sweep_media=("dry_sand",), sweep_diameter=0.1,
                                                    sweep_depth=0.2, sweep_sites=2, sweep_episodes=2,
                                                    convergence_steps=150, convergence_window=5, pgpr_splits=("val",)),
                            agent=AgentConfig(total_steps=300, buffer_size=2_000, batch_size=32, learning_starts=100,
                                              target_update=100, epsilon_decay=0.99, eval_episodes=6,
                                              checkpoint_every=5)),
    "quick": PipelineConfig("quick", GenerateConfig(), survey=SurveyStageConfig(), agent=AgentConfig()),
    "paper": PipelineConfig("paper", GenerateConfig(scenes_per_material=4480, n_traces=64, n_samples=512,
                                                    frequencies=(400e6, 900e6, 1600e6),
                                                    depth=(0.1, 0.8), diameter=(0.02, 0.3),
                                                    line_length=1.2, time_window=25e-9,
                                                    shard_size=64),
                            survey=SurveyStageConfig(n_train_sites=0),
                            evaluate=EvaluateConfig(diameter_values=(0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3),
                                                    depth_values=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8),
                                                    clay_values=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
                                                    sand_values=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
                                                    sweep_diameter=0.05, sweep_scenes_per_material=10,
                                                    sweep_sites=60, sweep_episodes=100, convergence_steps=20_000,
                                                    convergence_window=100, workers=4),
                            agent=AgentConfig(dqn="paper", total_steps=0, total_episodes=15_000, gamma=0.99,
                                              buffer_size=50_000, batch_size=32, learning_rate=0.01,
                                              target_update=5, double_dqn=False, epsilon_end=0.001,
                                              epsilon_decay=0.99975, epsilon_decay_unit="episode",
                                              eval_episodes=500, device="auto")),
}


def preset(name: str) -> PipelineConfig:
    """The named preset; ConfigError listing the known ones otherwise."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    return PRESETS[name]


def _coerce(value: Any, template: Any, where: str, fixed_length: bool = False) -> Any:
    if isinstance(template, bool):
        if isinstance(value, str):
            if value.lower() in ("true", "1", "yes"):
                return True
            if value.lower() in ("false", "0", "no"):
                return False
            raise ConfigError(f"{where}: expected true or false, got '{value}'")
        return bool(value)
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
    try:
        if isinstance(template, int):
            f = float(value)
            if f != int(f):
                raise ValueError
            return int(f)
        if isinstance(template, float):
            return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a {type(template).__name__}, got {value!r}") from None
    return str(value)


def apply_overrides(cfg: PipelineConfig, overrides: dict[str, Any]) -> PipelineConfig:
    """Set ``section.field`` (or a bare field of ``generate``) to values, type-checked."""
    sections = {f.name: getattr(cfg, f.name) for f in fields(cfg) if dataclasses.is_dataclass(getattr(cfg, f.name))}
    new_sections = dict(sections)
    for key, value in overrides.items():
        section, _, name = key.rpartition(".")
        section = section or "generate"
        if section not in sections:
            raise ConfigError(f"unknown config section '{section}' in '{key}' (known: {', '.join(sections)})")
        current = new_sections[section]
        known = {f.name for f in fields(current)}
        if name not in known:
            raise ConfigError(f"unknown field '{name}' of [{section}] (known: {', '.join(sorted(known))})")
        ftype = str(next(f.type for f in fields(current) if f.name == name))
        fixed = ftype.startswith("tuple[") and "..." not in ftype  # tuple[float, float] vs tuple[str, ...]
        template = getattr(current, name)
        if template == () and ftype.startswith("tuple["):  # an empty default still says its element type
            template = ({"float": 0.0, "int": 0}.get(ftype[6:].split(",")[0].strip(), ""),)
        try:
            new_sections[section] = replace(current, **{name: _coerce(value, template, key, fixed)})
        except ValueError as exc:  # a section's own validation (e.g. SurveyConfig's)
            raise ConfigError(f"{key}: {exc}") from None
    return replace(cfg, **new_sections)


def load_overrides(path: str | Path) -> dict[str, Any]:
    """Flatten a TOML file of ``[section] field = value`` tables into override keys."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            for k, v in value.items():
                flat[f"{key}.{k}"] = v
        else:
            flat[key] = value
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
