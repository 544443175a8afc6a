"""The AC-GPR survey environment (paper sections III-B and IV-A; docs/design.md section 7).

A mobile GPR moves over a square survey area [0, A]^2 above a buried pipe (a
:class:`~pipelines.survey.sites.Site`), records traces along its path, and decides where to
go, how fast, and at which antenna frequency, until it declares a detection.

Actions: ``Discrete(n_directions * n_speeds * n_frequencies + 1)``. Action
``a = (direction * n_speeds + speed) * n_frequencies + freq`` (see :meth:`SurveyEnv.decode_action`)
is the paper's a_t = (xi_t, v_t, p_t): heading xi = 2 pi direction / n_directions (from +x,
counter-clockwise), speed v = ``speeds[speed]`` (metres per step: the paper's v dT with
dT = one step) and configuration p = antenna frequency ``freq``. The platform moves
X_t = X_{t-1} + v dT e^{j xi} and records a trace every ``trace_spacing`` metres of the path
with that frequency. The *last* action, ``declare_action``, moves nothing: the agent stops
and reports the current line's RoI and material. It is an action of its own because the design
says the episode is "terminated when the agent declares a detection": declaring is the
agent's decision, and the success test (RoI contains the true apex, material right) judges it.
(``auto_declare=True`` instead declares as soon as the perceptor is confident, the paper's
"terminate the episode early if it detected the subsurface object".)

With ``relative_actions`` (**beyond the paper**) the same indices mean a turn and a shift:
direction k turns the heading by 2 pi k / n_directions from the current one (0 before the
first move) and freq k shifts the configuration by k (mod F), so "straight on, same
frequency" (which extends the survey line) is one fixed action per speed instead of one
that depends on the state; :meth:`SurveyEnv.encode_action` / :meth:`~SurveyEnv.decode_action`
translate absolute moves in the current state either way (the baselines use them).

Survey lines. Moving on in the same direction with the same frequency extends the current
line (a change of speed does not break it; the trace spacing is fixed); a new direction or a
new frequency starts a new line, i.e. a new B-scan, whose first trace is recorded where
the platform stands. The observed B-scan is the last ``max_line_traces`` (W) traces of the
line.

Observation: ``Dict("bscan": Box(0, 1, (C, S, S)), "platform": Box(0, high, (5 + F + D,)))``:

* ``bscan``: the line's last W traces, preprocessed as the detector preprocesses them,
  placed in W columns with the newest trace on the right (columns of traces not recorded yet
  stay 0.5, no signal, so one column is always the same number of traces) and resized to
  S x S (``image_size``), time down the rows, in one plane per plane of the classifier's
  crops (the perceptor's ``crop_spec``, ``classifier.channels``; C = 1 by default): "shape"
  maps the window to grey levels symmetrically about zero, scaled to its own peak (the
  classifier's :func:`~pipelines.classifier.crops.to_grayscale`); "amplitude" shows the same
  amplitudes relative to the window's direct wave (the raw window's
  :func:`~pipelines.classifier.crops.direct_wave_reference`), compressed by
  :func:`~pipelines.classifier.crops.amplitude_plane` after the resize, so how strong an echo
  is survives. The image keeps the whole record's rows resized to S (``classifier.crop_rows``
  is the RoI crop's rule, not the window's);
* ``platform`` (:attr:`SurveyEnv.platform_fields`): x / A, y / A, remaining battery
  fraction, elapsed steps / max_steps, line length / A (at most sqrt 2), the frequency
  one-hot (F) and the current line's heading one-hot (D; all zero before the first move);
  with ``percept_obs`` (default; **beyond the paper**, whose state is the B-scan and the
  platform) five more, what the platform's own perceptor says about the window (never the
  ground truth): ``r_i`` (clipped to [0, 2]), ``confidence`` (the classifier's top
  probability, 0 without an RoI), ``line_fill`` (traces on the window / W), ``roi_lag``
  (how far the RoI's centre lies behind the newest trace, / W; 0 without an RoI) and
  ``roi_width`` (the RoI's traces / W). A DQN can read them from the image in principle; in
  a 20k-step budget it did not (2026-12-13), at the quick preset's 60,000 steps it does as
  well without them (three seeds, docs/experiments.md 2026-12-18);
  with ``evidence`` (**beyond the paper**) four more, the episode's belief
  (:mod:`pipelines.survey.belief`): ``belief_confidence`` (the fused posterior's top
  probability, 0 without views), ``belief_entropy`` (its entropy / log N), ``views`` (the views
  the posterior fuses / 4, at most 1) and ``apex_distance`` (from the platform to the
  declared view's apex on the ground / A).

Evidence (``evidence``): every window with a classified RoI offers its line's view (the
line's window with the best r_i x confidence is kept); the material posterior fuses the
log-probabilities (calibrated or raw: ``belief_probabilities``) of the views that pass
``belief_gate`` with the perceptor's independence correction tau, and a declaration reports
the belief: the RoI of its best-scoring view, on that view's window, and the posterior's
material. ``info["declared_material"]`` is what a declaration would report, ``info["views"]``
how many views it fuses.

Perception after every move: with at least ``min_line_traces`` traces on the window the
RoI detector runs on it (r_i = its reward, 0 without a box) and the classifier on the RoI's
crop (p, r_m = confidence log N - H(p), or the paper's literal H(p) with
``rm_form="literal"``; r_m = 0 without a box); fewer traces: r_i = r_m = 0.

Rewards (``reward``), with Phi_t = eta r_i + rho r_m of the current window:

* ``"roi"`` r_i, ``"class"`` r_m, ``"combined"`` Phi_t: the paper's per-step rewards (eq. 1);
* ``"gain"`` (default, **beyond the paper**): Phi_t - Phi_{t-1} - step_cost, Phi_0 = 0. It
  is potential-based shaping: summed over an episode it telescopes to Phi_T minus the
  steps' cost, so dawdling on a good line earns nothing, while the paper's per-step reward
  pays the agent for every step it postpones the detection;
* on a declaration every variant adds ``success_bonus`` on success or subtracts
  ``failure_penalty`` on failure (for the paper's variants too: without it their
  declaration would carry no signal at all). The declare step itself adds the variant's value
  of the unchanged window (``gain``: 0 - step_cost).

Success (paper: the success rate w / (w + l); :mod:`pipelines.survey.judge`) = the declared
RoI contains the true apex of the current window (with ``evidence``: of its view's window) and
the predicted (with ``evidence``: fused) material is right (and the top probability is at least
``detect_threshold``). The true apex on the window is its trace nearest the pipe crossing
(least perpendicular distance to the axis) at the site's ground-truth apex sample of the
line's frequency; a window that does not cross the axis (``info["crossed"]`` False: the
distance keeps its sign, or stays constant when moving along the pipe) has no apex, and a
declaration on it fails.

``info["declare_reward"]`` is the reward a declaration in the current state would earn
(:meth:`SurveyEnv.declare_reward`; ground truth, like ``info["crossed"]``): declaring is an
optimal-stopping decision whose payoff depends on the state alone, so a simulator can report
it at every state (the DQN's ``counterfactual_declare`` learns from it).

Episode end: ``terminated`` on a declaration; otherwise ``truncated`` when the platform
would leave the area (the move stops at the boundary, traces up to it are recorded), the
battery is empty (capacity drained by ``drain_per_metre`` and ``drain_per_trace``; the move
that empties it completes), the episode's trace limit ``max_traces`` is reached (recording
stops at it), or after ``max_steps`` steps. ``info["truncation_reason"]`` says which.
Leaving the area also costs ``exit_penalty`` (every reward variant): without it, driving
off the area is the cheapest way to end an episode under a step cost, and a DQN learns
exactly that (measured: 278 of its last 300 training episodes ended so). The truncation
still bootstraps (the penalty is in the reward, not in a terminal state).
The environment applies its own step limit: register/make it without ``max_episode_steps``.

Step budget (**beyond the paper**; issue #30, docs/design.md section 9; off by default, and
then nothing above changes): ``SurveyEnv(..., step_budget=n)`` or ``reset(options={"step_budget":
n})`` (the option wins; ``None`` lifts the constructor's budget for that episode) gives the
episode a budget of n steps. When the n-th step ends without a declaration the budget
*declares for the agent*: the episode ends ``truncated`` (reason "step budget") with
``info["budget_declared"]`` True, ``info["declared"]`` True and ``info["success"]`` the judge's
verdict on what a declaration would report then (the belief with ``evidence``, the current
window without), with the declaration's bonus or penalty in the reward; a declaration on the
n-th step is an ordinary one. With ``budget_obs`` (default: on when the constructor is given a
``step_budget``) the platform vector ends with one more field, ``budget``: the remaining
fraction of the episode's budget, (n - steps) / n (of ``max_steps`` when the episode has no
budget), declared in the observation space from the start. Every step's info also carries
``declare_success`` (whether a declaration now would succeed; ground truth, like
``declare_reward``; ``declare_success_window`` and ``declare_success_belief`` say it for each judge,
the last window's and the fused belief's, whichever the env's own is) and ``step_budget`` (the episode's budget or None), from which a
budget-blind policy's success under every budget can be read off one unbudgeted episode
(:mod:`pipelines.evaluate.budgets`). A sequence ``step_budget=(n1, n2, ..., None)`` draws each
episode's budget from it at reset (uniformly, with the env's seeded RNG, after every other
draw of the reset; None: no budget), as a budget-aware agent is trained. In an episode with a
budget the ``gain`` reward's step costs ``budget_step_cost`` (default 0.02, as ``step_cost``)
instead of ``step_cost``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from collections import deque

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pipelines.classifier.crops import amplitude_plane, direct_wave_reference, to_grayscale
from pipelines.config import REWARD_KINDS, RM_FORMS, SurveyConfig
from pipelines.classifier.reward import confidence_reward, entropy_reward_literal
from .belief import Belief, View
from .judge import judge_belief, judge_window, window_apex
from .perception import Percept, Perception
from .sites import Site, heading_vector, room_along, traces_at

__all__ = ["SurveyConfig", "SurveyEnv", "REWARD_KINDS", "RM_FORMS"]

#: The platform fields ``percept_obs`` appends (module doc), and the clip of the r_i field.
PERCEPT_FIELDS: tuple[str, ...] = ("r_i", "confidence", "line_fill", "roi_lag", "roi_width")
R_I_HIGH = 2.0
#: The platform fields ``evidence`` appends (module doc), and the view count that fills "views".
BELIEF_FIELDS: tuple[str, ...] = ("belief_confidence", "belief_entropy", "views", "apex_distance")
VIEWS_FULL = 4
#: The platform field ``budget_obs`` appends (module doc: the remaining fraction of the step budget).
BUDGET_FIELDS: tuple[str, ...] = ("budget",)
_EPS = 1e-9


class SurveyEnv(gym.Env):
    """The survey environment (module doc). Registered as ``acgpr/Survey-v0``.

    sites: the sites to survey (e.g. :func:`~pipelines.survey.sites.make_sites`; a run's
    sites and perceptor: :func:`pipelines.stages.upstream.make_survey_env`).
    config: a :class:`SurveyConfig` or a dict of its fields (None: defaults).
    perception: a :class:`~pipelines.survey.perception.Perception`, or the string
    "untrained": default detector and an untrained CNN (tests, demos).
    render_mode: None or "rgb_array" (area map with pipe and path beside the observed B-scan).
    Episodes are seeded by ``reset(seed=...)``.

    step_budget: the episodes' step budget (None: none; module doc, "Step budget"), or a
    sequence of budgets (ints or None) each episode draws its own from.
    budget_obs: show the remaining budget fraction in the platform vector (None: when
    ``step_budget`` is given).

    reset(seed=..., options=...): options "site" (index into ``sites``; default: drawn with
    the env's seeded RNG), "position" ((x, y) start; default per ``config.start``),
    "freq" (the configuration before the first move), "step_budget" (this episode's budget
    in steps, or None for none; default: the constructor's).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, sites: list[Site], config: SurveyConfig | dict | None = None,
                 perception: Perception | str | None = None, render_mode: str | None = None,
                 step_budget: int | Sequence[int | None] | None = None, budget_obs: bool | None = None):
        if config is None:
            config = SurveyConfig()
        elif isinstance(config, dict):
            config = SurveyConfig.from_dict(config)
        self.config: SurveyConfig = config
        self.sites: list[Site] = list(sites)
        if not self.sites:
            raise ValueError("SurveyEnv needs at least one site")
        n_f = {s.n_frequencies for s in self.sites}
        if len(n_f) != 1:
            raise ValueError(f"all sites must have the same number of frequencies (got {sorted(n_f)})")
        self.n_frequencies = n_f.pop()
        if not 0 <= config.start_freq < self.n_frequencies:
            raise ValueError(f"survey start_freq {config.start_freq} is not one of the sites' "
                             f"{self.n_frequencies} configurations")
        if perception is None:
            raise ValueError("SurveyEnv needs a perception (a run's: pipelines.stages.upstream.load_perception)")
        if isinstance(perception, str):
            if perception != "untrained":
                raise ValueError(f"perception must be a Perception, None or 'untrained' (got {perception!r})")
            perception = Perception.untrained()
        self.perception: Perception = perception
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        if isinstance(step_budget, (list, tuple)):
            if not step_budget:
                raise ValueError("step_budget: an empty sequence of budgets to draw from")
            self.budget_choices: tuple[int | None, ...] | None = tuple(_check_budget(b) for b in step_budget)
            self.step_budget: int | None = None
        else:
            self.budget_choices = None
            self.step_budget = _check_budget(step_budget)
        self.budget_obs = bool(step_budget is not None if budget_obs is None else budget_obs)

        c = config
        self.n_directions, self.n_speeds = int(c.n_directions), len(c.speeds)
        self.n_move_actions = self.n_directions * self.n_speeds * self.n_frequencies
        self.declare_action = self.n_move_actions
        self.action_space = spaces.Discrete(self.n_move_actions + 1)
        self.platform_fields: tuple[str, ...] = (
            ("x", "y", "battery", "time", "line_length")
            + tuple(f"freq_{k}" for k in range(self.n_frequencies))
            + tuple(f"heading_{k}" for k in range(self.n_directions))
            + (PERCEPT_FIELDS if c.percept_obs else ())
            + (BELIEF_FIELDS if c.evidence else ())
            + (BUDGET_FIELDS if self.budget_obs else ()))
        high = np.ones(len(self.platform_fields), dtype=np.float32)
        high[4] = np.float32(math.sqrt(2.0))
        self._percept_at = 5 + self.n_frequencies + self.n_directions
        self._belief_at = self._percept_at + (len(PERCEPT_FIELDS) if c.percept_obs else 0)
        if c.percept_obs:
            high[self._percept_at] = np.float32(R_I_HIGH)
        if c.evidence:
            high[self._belief_at + 3] = np.float32(math.sqrt(2.0))
        self._platform_high = high
        s = int(c.image_size)
        #: the observation image's planes (module doc): the classifier's crop planes
        self.image_planes: tuple[str, ...] = tuple(self.perception.crop_spec.planes)
        self.observation_space = spaces.Dict({
            "bscan": spaces.Box(0.0, 1.0, (len(self.image_planes), s, s), np.float32),
            "platform": spaces.Box(np.zeros_like(high), high, (len(high),), np.float32),
        })
        self._site: Site | None = None
        self._site_index = -1

    # --- actions -----------------------------------------------------------------------

    def _reference(self) -> tuple[int, int]:
        """(heading, frequency) that relative actions turn and shift from (heading 0 before
        the first move)."""
        heading = getattr(self, "_heading", None)
        return (0 if heading is None else int(heading)), int(getattr(self, "_freq", 0))

    def decode_action(self, action: int) -> tuple[int, int, int] | None:
        """(direction, speed index, frequency index) of a move action in the current state
        (absolute; with ``relative_actions`` turned and shifted from the current heading and
        frequency); None for declare."""
        a = int(action)
        if not 0 <= a <= self.declare_action:
            raise ValueError(f"action {action} is outside the action space (0..{self.declare_action})")
        if a == self.declare_action:
            return None
        freq = a % self.n_frequencies
        rest = a // self.n_frequencies
        direction, speed = rest // self.n_speeds, rest % self.n_speeds
        if self.config.relative_actions:
            h, f = self._reference()
            direction, freq = (h + direction) % self.n_directions, (f + freq) % self.n_frequencies
        return direction, speed, freq

    def encode_action(self, direction: int, speed: int, freq: int) -> int:
        """The move action, in the current state, of the absolute (direction, speed index,
        frequency index)."""
        if not (0 <= direction < self.n_directions and 0 <= speed < self.n_speeds and 0 <= freq < self.n_frequencies):
            raise ValueError(f"no move action ({direction}, {speed}, {freq})")
        if self.config.relative_actions:
            h, f = self._reference()
            direction, freq = (direction - h) % self.n_directions, (freq - f) % self.n_frequencies
        return (direction * self.n_speeds + speed) * self.n_frequencies + freq

    def continue_action(self, action: int) -> int:
        """The action that continues the motion ``action`` started (same heading, speed and
        frequency): ``action`` itself, or with ``relative_actions`` "straight on" at its speed
        (what an exploration that repeats a move should repeat)."""
        a = int(action)
        if not self.config.relative_actions or a == self.declare_action:
            return a
        speed = (a // self.n_frequencies) % self.n_speeds
        return speed * self.n_frequencies  # turn 0, this speed, shift 0

    def heading(self, direction: int) -> float:
        """Heading xi (rad) of a direction index."""
        return 2.0 * math.pi * int(direction) / self.n_directions

    # --- state access (read-only views for tests, baselines and rendering) --------------

    @property
    def site(self) -> Site:
        if self._site is None:
            raise RuntimeError("call reset() first")
        return self._site

    @property
    def position(self) -> np.ndarray:
        return self._pos.copy()

    def line_bscan(self) -> np.ndarray:
        """The observed window of the current line: float32 (n, n_samples), n <= W traces."""
        if not self._line_traces:
            return np.zeros((0, self.site.n_samples), dtype=np.float32)
        return np.stack(self._line_traces)

    def line_points(self) -> np.ndarray:
        """Ground points (n, 2) of the window's traces."""
        if not self._line_points:
            return np.zeros((0, 2))
        return np.stack(self._line_points)

    # --- Gymnasium API -----------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"site", "position", "freq", "step_budget"}
        if unknown:
            raise ValueError(f"unknown reset option(s): {', '.join(sorted(unknown))}")
        c = self.config
        if options.get("site") is not None:
            k = int(options["site"])
            if not 0 <= k < len(self.sites):
                raise IndexError(f"site {k} out of range (the env has {len(self.sites)} sites)")
        else:
            k = int(self.np_random.integers(len(self.sites)))
        self._site_index, self._site = k, self.sites[k]
        A = self._site.area
        if options.get("position") is not None:
            pos = np.asarray(options["position"], dtype=np.float64).reshape(2)
            if not np.all((pos >= 0) & (pos <= A)):
                raise ValueError(f"start position {tuple(pos)} is outside the area [0, {A}]^2")
        elif c.start == "centre":
            pos = np.array([A / 2.0, A / 2.0])
        else:
            m = c.start_margin * A
            pos = self.np_random.uniform(m, A - m, size=2)
        freq = int(options.get("freq", c.start_freq))
        if not 0 <= freq < self.n_frequencies:
            raise IndexError(f"freq {freq} out of range ({self.n_frequencies} configurations)")
        self._pos = pos.astype(np.float64)
        self._freq = freq
        self._heading: int | None = None
        self._spacing = float(c.trace_spacing) if c.trace_spacing > 0 else self._site.spacing
        self._battery = float(c.battery_capacity)
        if "step_budget" in options:
            self._budget = _check_budget(options["step_budget"])
        elif self.budget_choices is not None:
            self._budget = self.budget_choices[int(self.np_random.integers(len(self.budget_choices)))]
        else:
            self._budget = self.step_budget
        self._steps = 0
        self._traces = 0
        self._distance = 0.0
        self._line_traces: deque = deque(maxlen=int(c.max_line_traces))
        self._line_points: deque = deque(maxlen=int(c.max_line_traces))
        self._line_length = 0.0
        self._line_count = 0
        self._s_next = 0.0
        self._percept = Percept.empty(self.perception.n_classes)
        self._belief = Belief(self.perception.n_classes, self.perception.tempering, gate=c.belief_gate)
        self._shadow_belief = self._belief  # without ``evidence``: fused for the belief judge's verdict only
        self._line_index = 0
        self._r_i = self._r_m = 0.0
        self._phi = 0.0
        self._path = [self._pos.copy()]
        obs = self._observation()
        return obs, self._info(declared=False, success=False, reason=None, budget_declared=False)

    def step(self, action):
        if self._site is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r} for {self.action_space}")
        c = self.config
        self._steps += 1
        move = self.decode_action(int(action))
        left = limit_hit = False
        if move is not None:
            left, limit_hit = self._move(*move)
            self._perceive()
        phi = c.eta * self._r_i + c.rho * self._r_m
        if c.reward == "roi":
            reward = self._r_i
        elif c.reward == "class":
            reward = self._r_m
        elif c.reward == "combined":
            reward = phi
        else:
            reward = phi - self._phi - self._step_cost()
        self._phi = phi
        confident = (self._belief.confidence if c.evidence else
                     (self._percept.confidence if self._percept.classified else 0.0)) >= c.detect_threshold
        declared = move is None or (c.auto_declare and confident)
        success = False
        budget_declared = not declared and self._budget is not None and self._steps >= self._budget
        if declared or budget_declared:
            success = self._judge()
            reward += c.success_bonus if success else -c.failure_penalty
        reason = None
        if not declared:
            if budget_declared:
                reason = "step budget"
                if left:
                    reward -= c.exit_penalty
            elif left:
                reason = "left the area"
                reward -= c.exit_penalty
            elif self._battery <= 0.0:
                reason = "battery empty"
            elif limit_hit or self._traces >= c.max_traces:
                reason = "trace limit"
            elif self._steps >= c.max_steps:
                reason = "step limit"
        terminated, truncated = bool(declared), reason is not None
        obs = self._observation()
        return obs, float(reward), terminated, truncated, self._info(declared or budget_declared, success, reason,
                                                                     budget_declared)

    # --- mechanics ---------------------------------------------------------------------

    def _move(self, direction: int, speed: int, freq: int) -> tuple[bool, bool]:
        """Move one step; returns (left the area, trace limit reached)."""
        c = self.config
        if direction != self._heading or freq != self._freq:
            self._heading, self._freq = direction, freq
            self._line_traces.clear()
            self._line_points.clear()
            self._line_length = 0.0
            self._line_count = 0
            self._s_next = 0.0
            self._line_index += 1
        xi = self.heading(direction)
        u = heading_vector(xi)
        length = float(c.speeds[speed])
        room = room_along(self._pos, xi, self._site.area)
        left = length > room + _EPS
        if left:
            length = room
        # traces at arc lengths s_next, s_next + spacing, ... <= line_length + length
        end = self._line_length + length
        n = int(math.floor((end - self._s_next) / self._spacing + _EPS)) + 1 if end + _EPS >= self._s_next else 0
        n = max(n, 0)
        n_allowed = max(int(c.max_traces) - self._traces, 0)
        limit_hit = n >= n_allowed
        n = min(n, n_allowed)
        if n:
            s = self._s_next + self._spacing * np.arange(n)
            pts = self._pos[None, :] + (s - self._line_length)[:, None] * u[None, :]
            tr = traces_at(self._site, pts, freq)
            self._line_traces.extend(tr)
            self._line_points.extend(pts)
            self._s_next = float(s[-1] + self._spacing)
            self._line_count += n
            self._traces += n
        self._pos = self._pos + length * u
        if left:  # land exactly on the boundary despite round-off
            self._pos = np.clip(self._pos, 0.0, self._site.area)
        self._line_length = end
        self._distance += length
        self._battery = max(0.0, self._battery - c.drain_per_metre * length - c.drain_per_trace * n)
        self._path.append(self._pos.copy())
        return left, limit_hit

    def _perceive(self) -> None:
        c = self.config
        n_cls = self.perception.n_classes
        if len(self._line_traces) < c.min_line_traces:
            self._percept = Percept.empty(n_cls)
        else:
            self._percept = self.perception.perceive(self.line_bscan(), self._site.dt)
        p = self._percept
        if p.classified and p.box is not None:
            view = View(self._line_index, int(self._freq), p.box, self.line_points(),
                        np.log(np.clip(p.probabilities, 1e-12, None)), float(p.r_i))
            if c.evidence:
                self._belief = self._belief.with_view(view)
            else:
                self._shadow_belief = self._shadow_belief.with_view(view)
        self._r_i = float(p.r_i)
        if not p.classified:
            self._r_m = 0.0
        elif c.rm_form == "confidence":
            self._r_m = float(confidence_reward(p.probabilities))
        else:
            self._r_m = float(entropy_reward_literal(p.probabilities))

    @property
    def belief(self) -> Belief:
        """The episode's evidence so far (:mod:`pipelines.survey.belief`; kept with ``evidence``)."""
        return self._belief

    def _apex(self) -> tuple[bool, int | None, float]:
        """(window crosses the pipe axis, its apex trace index or None, the apex sample)."""
        return window_apex(self._site, self.line_points(), self._freq)

    def declared_material(self) -> str | None:
        """The material a declaration now reports: the belief's (``evidence``) or the window's."""
        k = self._belief.material_index if self.config.evidence else self._percept.predicted_index
        return None if k is None else self.perception.classes[k]

    def _judge(self, metal_only: bool = False) -> bool:
        """Success of a declaration now (module doc; :mod:`pipelines.survey.judge`); with
        ``metal_only`` the material counts as right when metal vs non-metal is."""
        return self._judge_belief(metal_only) if self.config.evidence else self._judge_window(metal_only)

    def _judge_window(self, metal_only: bool = False) -> bool:
        """The last window's test: its RoI holds the apex and its predicted material is right."""
        c, p = self.config, self._percept
        k = p.predicted_index
        return judge_window(self._site, self.line_points(), self._freq, p.box,
                            None if k is None else self.perception.classes[k], p.confidence, c.detect_threshold,
                            metal_only)

    def _judge_belief(self, metal_only: bool = False) -> bool:
        """The fused belief's test (without ``evidence``: the belief fused beside the episode)."""
        c = self.config
        belief = self._belief if c.evidence else self._shadow_belief
        return judge_belief(self._site, belief, self.perception.classes, c.detect_threshold, metal_only)

    def judges_now(self) -> tuple[bool, bool]:
        """(last window, fused belief): each judge's verdict on a declaration now, whichever the
        env's own is (``evidence``); without ``evidence`` the belief is fused beside the episode,
        read by nothing but this. ``info["declare_success_window"]`` / ``["declare_success_belief"]``."""
        return self._judge_window(), self._judge_belief()

    def declare_reward(self) -> float:
        """The reward a declaration in the current state would earn (the declare action's
        reward is a function of the state alone: the window, its percept and the site). Put in
        ``info["declare_reward"]``, like the other ground-truth entries of ``info`` (``crossed``,
        ``apex_trace``, ``true_material``) for training and analysis, never in the observation."""
        return self._declare_reward(self._judge())

    def _step_cost(self) -> float:
        """The gain reward's cost of a step: ``budget_step_cost`` in an episode with a step
        budget, else ``step_cost``."""
        c = self.config
        return float(c.step_cost if self._budget is None else c.budget_step_cost)

    def _declare_reward(self, success: bool) -> float:
        c = self.config
        phi = c.eta * self._r_i + c.rho * self._r_m
        base = {"roi": self._r_i, "class": self._r_m, "combined": phi}.get(c.reward, -self._step_cost())
        return float(base + (c.success_bonus if success else -c.failure_penalty))

    # --- observation and info ----------------------------------------------------------

    def _image(self) -> np.ndarray:
        import cv2

        c = self.config
        W, S = int(c.max_line_traces), int(c.image_size)
        n_s = self._site.n_samples
        n = len(self._line_traces)
        raw = self.line_bscan() if n else None
        prepared = self.perception.prepare(raw, self._site.dt) if n else None  # (n, n_samples)
        planes = []
        for name in self.image_planes:
            if name == "shape":
                canvas = np.full((n_s, W), 0.5, dtype=np.float32)
                if n:
                    canvas[:, W - n:] = to_grayscale(prepared).T
                img = cv2.resize(canvas, (S, S), interpolation=cv2.INTER_AREA)
            else:  # "amplitude": resize the amplitudes, then compress them against the direct wave
                canvas = np.zeros((n_s, W), dtype=np.float32)
                if n:
                    canvas[:, W - n:] = np.asarray(prepared, dtype=np.float32).T
                img = amplitude_plane(cv2.resize(canvas, (S, S), interpolation=cv2.INTER_AREA),
                                      direct_wave_reference(raw) if n else 0.0)
            planes.append(np.clip(img, 0.0, 1.0).astype(np.float32))
        return np.stack(planes)

    def _platform(self) -> np.ndarray:
        A = self._site.area
        v = np.zeros(len(self.platform_fields), dtype=np.float32)
        v[0:2] = self._pos / A
        v[2] = self._battery / self.config.battery_capacity
        v[3] = self._steps / self.config.max_steps
        v[4] = self._line_length / A
        v[5 + self._freq] = 1.0
        if self._heading is not None:
            v[5 + self.n_frequencies + self._heading] = 1.0
        if self.config.percept_obs:
            W = float(self.config.max_line_traces)
            n = len(self._line_traces)
            p = self._percept
            k = self._percept_at
            v[k] = self._r_i
            v[k + 1] = p.confidence
            v[k + 2] = n / W
            if p.box is not None:
                centre = 0.5 * (p.box[0] + p.box[2] - 1)
                v[k + 3] = (n - 1 - centre) / W
                v[k + 4] = (p.box[2] - p.box[0]) / W
        if self.config.evidence:
            bel, k = self._belief, self._belief_at
            v[k] = bel.confidence
            v[k + 1] = bel.entropy
            v[k + 2] = min(bel.n_fused, VIEWS_FULL) / VIEWS_FULL
            if bel.declared_view is not None:
                v[k + 3] = float(np.linalg.norm(bel.declared_view.apex_point - self._pos)) / A
        if self.budget_obs:
            v[-1] = self.budget_fraction()
        return np.clip(v, 0.0, self._platform_high)

    def budget_fraction(self) -> float:
        """The remaining fraction of the episode's step budget, (n - steps) / n, of
        ``max_steps`` when it has none (the ``budget`` platform field)."""
        n = self._budget if self._budget is not None else int(self.config.max_steps)
        return float(max(n - self._steps, 0) / n)

    @property
    def episode_budget(self) -> int | None:
        """The current episode's step budget (None: none)."""
        return getattr(self, "_budget", self.step_budget)

    def _observation(self) -> dict:
        return {"bscan": self._image(), "platform": self._platform()}

    def _info(self, declared: bool, success: bool, reason: str | None, budget_declared: bool = False) -> dict:
        p = self._percept
        crossed, apex_trace, apex_sample = self._apex()
        window_now, belief_now = self.judges_now()  # the env's own verdict is one of them
        success_now = belief_now if self.config.evidence else window_now
        return {
            "detected_box": p.box,
            "predicted_material": None if p.predicted_index is None else self.perception.classes[p.predicted_index],
            "declared_material": self.declared_material(),
            "belief_confidence": self._belief.confidence,
            "views": self._belief.n_fused,
            "probabilities": np.asarray(p.probabilities, dtype=np.float64).copy(),
            "confidence": p.confidence,
            "true_material": self._site.material,
            "declared": bool(declared),
            "success": bool(success),
            "success_metal": bool(declared and self._judge(metal_only=True)),
            "distance_m": float(self._distance),
            "traces": int(self._traces),
            "battery": float(self._battery / self.config.battery_capacity),
            "steps": int(self._steps),
            "crossed": crossed,
            "apex_trace": apex_trace,
            "apex_sample": apex_sample,
            "r_i": float(self._r_i),
            "r_m": float(self._r_m),
            "position": self._pos.copy(),
            "frequency_index": int(self._freq),
            "line_traces": len(self._line_traces),
            "line_length": float(self._line_length),
            "site": int(self._site_index),
            "scene_id": int(self._site.scene_id),
            "truncation_reason": reason,
            "declare_reward": self._declare_reward(success_now),
            "declare_success": bool(success_now),
            "declare_success_window": bool(window_now),
            "declare_success_belief": bool(belief_now),
            "budget_declared": bool(budget_declared),
            "step_budget": self._budget,
        }

    # --- rendering ---------------------------------------------------------------------

    def render(self):
        if self.render_mode != "rgb_array" or self._site is None:
            return None
        import cv2

        size = 256
        A = self._site.area
        canvas = np.full((size, size, 3), 235, dtype=np.uint8)

        def px(p):
            return int(round(p[0] / A * (size - 1))), int(round((1.0 - p[1] / A) * (size - 1)))

        a = np.asarray(self._site.axis_point)
        u = self._site.axis_direction
        cv2.line(canvas, px(a - 2 * A * u), px(a + 2 * A * u), (150, 90, 40), 2)
        pts = np.array([px(p) for p in self._path], dtype=np.int32)
        if len(pts) > 1:
            cv2.polylines(canvas, [pts], False, (40, 40, 200), 1)
        cv2.circle(canvas, px(self._pos), 4, (200, 30, 30), -1)
        img = (self._image()[0] * 255).astype(np.uint8)
        img = cv2.resize(img, (size, size), interpolation=cv2.INTER_NEAREST)
        return np.concatenate([canvas, np.repeat(img[:, :, None], 3, axis=2)], axis=1)


def _check_budget(budget) -> int | None:
    """A step budget: None or an integer >= 1."""
    if budget is None:
        return None
    if isinstance(budget, bool) or int(budget) != budget or int(budget) < 1:
        raise ValueError(f"a step budget must be a whole number of steps >= 1 or None (got {budget!r})")
    return int(budget)
