"""Survey baselines: the conventional raster survey a human would run, a hand-written sweep
heuristic, and the uniform random policy (docs/design.md section 8; paper section V).

All three are judged exactly as the learned agents are (:mod:`pipelines.agents.evaluate`):
success = the declared RoI contains the true apex of the declared line and the predicted
material is right (with the top probability >= ``detect_threshold``), the success rate is
w / (w + l), and the operating cost is counted by the survey environment's own mechanics
(steps, distance, traces; battery from the env's drain rates).

**Conventional raster survey** (:class:`RasterSurvey`). A boustrophedon of parallel lines
across the whole area at one fixed configuration (default: the middle frequency) and the
fast speed: line k at y = spacing / 2 + k spacing (lines along x; ``axis="y"`` turns the
pattern), driven east, a shift of ``spacing`` north, driven west, ... Every line is a full
B-scan. Nothing is decided during the survey: at the end the RoI detector and the classifier
run on every line (**offline**): on the whole line (``window=0``), or on windows of
``window`` traces at half-window strides (``window`` = the agent's W: the same perception
input the agent gets), and the line (window) with the highest r_i x confidence is declared,
with its RoI and material; with the env's ``evidence`` the raster builds the same belief as
the env (each line's best r_i x confidence window is its view, the views fused) and declares it. The
platform is moved by a private :class:`~pipelines.survey.SurveyEnv` over the same site with
the same perception and the same config except that its limits are lifted (battery, steps,
traces, window length): the accounting (distance, traces recorded every ``trace_spacing``
along the path, the extra first trace of every new line, the turns' transits which also
record) is the env's own, and nothing is truncated. The battery used is reported as a
fraction of the env's capacity and **may exceed 1**: a full raster of a 3 m square at 0.5 m
spacing needs more than the agent's battery (say so wherever it is reported). Lines and
shifts are made of whole env steps (fast steps, then slow ones for a remainder), so the line
positions are quantised to the env's step lengths.

**Sweep heuristic** (:class:`SweepHeuristic`), online, from what the platform perceives only
(r_i, the RoI box, the classifier's confidence (with ``evidence``: the belief's), its own
position; never the ground truth): start along the heading with the most room (the longest sweep across the area) at the
middle frequency and the fast speed; slow down while r_i >= ``slow_ri``; declare once the
RoI is classified with confidence >= ``confidence``, r_i >= ``declare_ri``, and its centre lies ``pass_m`` metres
behind the newest trace (the line has crossed the hyperbola's apex); at the boundary turn 90
degrees, shift ``shift_m`` and turn 90 degrees again (a lawnmower pattern), i.e. a raster
with online detection and early stopping.

**Random**: :class:`pipelines.agents.random_agent.RandomAgent` (uniform over all actions,
declare included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pipelines.roi.metrics import apex_hit
from pipelines.survey.belief import Belief, View
from pipelines.survey.env import SurveyConfig, SurveyEnv
from pipelines.survey.judge import judge_belief, judge_window, window_apex
from pipelines.survey.sites import Site, room_along

from .random_agent import RandomAgent

__all__ = ["RasterSurvey", "SweepHeuristic", "RandomPolicy", "battery_used", "room_along", "scene_factors",
           "SCENE_FACTORS"]

_EPS = 1e-9

#: Scene factors copied into every per-episode row (for the paper's Figs. 7-8 by factor).
SCENE_FACTORS: tuple[str, ...] = ("medium", "material", "diameter", "depth", "sand", "clay", "fill", "surface")


def scene_factors(site: Site) -> dict[str, Any]:
    """The site's scene factors (missing ones as None)."""
    return {k: site.scene.get(k) for k in SCENE_FACTORS}


def battery_used(config: SurveyConfig, distance_m: float, traces: int) -> float:
    """Battery used as a fraction of ``config.battery_capacity`` by ``distance_m`` of motion
    and ``traces`` recorded traces (the env's drain rates; not clamped: may exceed 1)."""
    return float((config.drain_per_metre * distance_m + config.drain_per_trace * traces) / config.battery_capacity)


def _step_plan(distance: float, speeds: tuple[float, ...], at_most: bool = False) -> list[int]:
    """Speed indices of whole env steps covering ``distance``: fastest steps first, then the
    slowest for the remainder (rounded to the nearest whole slow step; down with ``at_most``,
    so that the plan never goes farther than ``distance``)."""
    fast = int(np.argmax(speeds))
    slow = int(np.argmin(speeds))
    n_fast = int(math.floor(distance / speeds[fast] + 1e-9))
    rest = distance - n_fast * speeds[fast]
    if fast == slow:
        n_slow = 0
    else:
        n_slow = int(math.floor(rest / speeds[slow] + 1e-9)) if at_most else int(round(rest / speeds[slow]))
    return [fast] * n_fast + [slow] * n_slow


@dataclass
class RasterSurvey:
    """The conventional survey (module doc). ``run_episode(env, site, seed)`` returns one
    per-episode row (:func:`pipelines.agents.evaluate.evaluate_policy`'s schema) plus the
    raster's own columns (lines, line lengths, per-line hit)."""

    spacing: float = 0.5
    freq: int | None = None
    axis: str = "x"
    window: int = 0
    name: str = "raster"

    def __post_init__(self):
        if not self.spacing > 0:
            raise ValueError(f"raster spacing must be positive (got {self.spacing})")
        if self.axis not in ("x", "y"):
            raise ValueError(f"raster axis must be 'x' or 'y' (got {self.axis!r})")

    def survey_env(self, env: SurveyEnv, site: int) -> SurveyEnv:
        """A private env over ``env``'s site ``site``: same config and perception, limits lifted."""
        c = env.config
        if c.n_directions % 4:
            raise ValueError(f"the raster needs n_directions divisible by 4 (got {c.n_directions})")
        s = env.sites[site]
        spacing = c.trace_spacing if c.trace_spacing > 0 else s.spacing
        w = int(math.ceil(s.area * math.sqrt(2.0) / spacing)) + 4  # the longest line, whole
        big = replace(c, battery_capacity=1e30, drain_per_metre=c.drain_per_metre, max_steps=10 ** 9,
                      max_traces=10 ** 9, max_line_traces=w, auto_declare=False)
        return SurveyEnv(sites=[s], config=big, perception=env.perception)

    def run_episode(self, env: SurveyEnv, site: int, seed: int | None = None) -> dict:
        c = env.config
        renv = self.survey_env(env, site)
        s = renv.sites[0]
        freq = env.n_frequencies // 2 if self.freq is None else int(self.freq)
        lines, total_return, info = self._drive_lines(renv, c, freq, seed)

        # offline processing: detector + classifier on every line (whole, or in windows of
        # `window` traces at half-window strides); declare the best (r_i x confidence)
        per = renv.perception
        pieces = self._pieces(lines)
        percepts = [per.perceive(b, s.dt) for _, b, _ in pieces]
        if c.evidence:
            best, best_points, success, success_metal, pred, confidence, views = _declare_fused(
                s, per, c, pieces, percepts, freq)
        else:
            best, best_points, success, success_metal, pred, confidence, views = _declare_best_piece(
                s, per, c, pieces, percepts, freq)
        hits = [False] * len(lines)
        for (k, _, pts), p in zip(pieces, percepts):
            crossed, at, asmp = window_apex(s, pts, freq)
            hits[k] = hits[k] or bool(crossed and p.box is not None and apex_hit(p.box, at, asmp))
        crossed_any = [window_apex(s, ln["points"], freq)[0] for ln in lines]
        steps, dist, traces = int(info["steps"]), float(info["distance_m"]), int(info["traces"])
        return {
            "site": int(site), "scene_id": int(s.scene_id), **scene_factors(s),
            "declared": True, "success": bool(success), "success_metal": bool(success_metal), "truncated": False, "truncation_reason": None,
            "predicted_material": pred, "material_correct": None if pred is None else pred == s.material,
            "confidence": float(confidence), "views": int(views), "steps": steps, "distance_m": dist, "traces": traces,
            "battery_used": battery_used(c, dist, traces), "return": float(total_return),
            "frequency_index": freq,
            # raster diagnostics
            "lines": len(lines), "line_lengths": [ln["length"] for ln in lines],
            "line_offsets": [ln["offset"] for ln in lines],
            "line_traces": [int(len(ln["bscan"])) for ln in lines],
            "turn_distance_m": dist - sum(ln["length"] for ln in lines),
            "declared_line": best, "lines_crossing": int(sum(crossed_any)),
            "lines_apex_hit": int(sum(hits)),
            "declared_line_crosses": bool(window_apex(s, best_points, freq)[0]),
            "pieces": len(pieces),
        }

    def _drive_lines(self, renv: SurveyEnv, c: SurveyConfig, freq: int,
                     seed: int | None) -> tuple[list[dict], float, dict]:
        """Drive the boustrophedon in ``renv`` (its one site; ``c``: the surveyed env's config)
        at frequency index ``freq``.
        Returns (per line: its B-scan copy, trace points (n, 2) m, length m and lateral offset m;
        the summed reward; the last step's info)."""
        A = renv.sites[0].area
        q = c.n_directions // 4  # direction index of +90 degrees
        along, back, across = (0, 2 * q, q) if self.axis == "x" else (q, 3 * q, 0)
        start = (0.0, self.spacing / 2.0) if self.axis == "x" else (self.spacing / 2.0, 0.0)
        if self.spacing / 2.0 > A:
            raise ValueError(f"raster spacing {self.spacing} m does not fit the {A} m area")
        obs, info = renv.reset(seed=seed, options={"site": 0, "position": start, "freq": freq})
        fast = int(np.argmax(c.speeds))
        lines: list[dict] = []
        total_return = 0.0
        direction = along
        while True:
            # one line across the area, at the fast speed, until the boundary
            while room_along(renv.position, renv.heading(direction), A) > _EPS:
                obs, r, _, _, info = renv.step(renv.encode_action(direction, fast, freq))
                total_return += r
            pts = renv.line_points().copy()
            lines.append({"bscan": renv.line_bscan().copy(), "points": pts, "length": float(info["line_length"]),
                          "offset": float(np.mean(pts[:, 1] if self.axis == "x" else pts[:, 0]))})
            # shift to the next line, if it fits
            pos = renv.position
            lateral = pos[1] if self.axis == "x" else pos[0]
            if lateral + self.spacing > A - _EPS:
                break
            for sp in _step_plan(self.spacing, c.speeds):
                obs, r, _, _, info = renv.step(renv.encode_action(across, sp, freq))
                total_return += r
            direction = back if direction == along else along
        return lines, total_return, info

    def _pieces(self, lines: list[dict]) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(line index, B-scan, trace points) of every line whole, or (``window`` > 0) of its
        windows of ``window`` traces at half-window strides, the last one ending at the line's end."""
        pieces = []
        for k, ln in enumerate(lines):
            n = len(ln["bscan"])
            if self.window <= 0 or n <= self.window:
                pieces.append((k, ln["bscan"], ln["points"]))
                continue
            stride = max(1, self.window // 2)
            starts = sorted(set(list(range(0, n - self.window + 1, stride)) + [n - self.window]))
            pieces += [(k, ln["bscan"][i:i + self.window], ln["points"][i:i + self.window]) for i in starts]
        return pieces


def _declare_fused(s: Site, per, c: SurveyConfig, pieces: list, percepts: list, freq: int) -> tuple:
    """The raster's declaration with the env's evidence: every classified piece with a box is a
    view of its line, fused into one belief, which is declared. Returns (declared line, its
    piece's trace points, success, success_metal, predicted material or None, confidence, views)."""
    belief = Belief(per.n_classes, per.tempering, gate=c.belief_gate)
    for (k, _, pts), p in zip(pieces, percepts):
        if p.classified and p.box is not None:
            belief = belief.with_view(View(k, freq, p.box, pts, np.log(np.clip(p.probabilities, 1e-12, None)),
                                           float(p.r_i)))
    view = belief.declared_view
    best_piece = next(i for i, (k, _, pts) in enumerate(pieces)
                      if view is not None and k == view.line and pts is view.points) if view else 0
    best, best_points = pieces[best_piece][0], pieces[best_piece][2]
    success = judge_belief(s, belief, per.classes, c.detect_threshold)
    success_metal = judge_belief(s, belief, per.classes, c.detect_threshold, metal_only=True)
    pred = None if belief.material_index is None else per.classes[belief.material_index]
    return best, best_points, success, success_metal, pred, belief.confidence, belief.n_fused


def _declare_best_piece(s: Site, per, c: SurveyConfig, pieces: list, percepts: list, freq: int) -> tuple:
    """The raster's declaration without evidence: the classified piece of the highest
    r_i x confidence (the first piece where none is classified). Returns as :func:`_declare_fused`."""
    scores = [p.r_i * p.confidence if p.classified else -math.inf for p in percepts]
    best_piece = int(np.argmax(scores))
    chosen = percepts[best_piece]
    best, _, best_points = pieces[best_piece]
    pred = None if chosen.predicted_index is None else per.classes[chosen.predicted_index]
    success = judge_window(s, best_points, freq, chosen.box, pred, chosen.confidence, c.detect_threshold)
    success_metal = judge_window(s, best_points, freq, chosen.box, pred, chosen.confidence,
                                 c.detect_threshold, metal_only=True)
    return best, best_points, success, success_metal, pred, chosen.confidence, int(chosen.classified)


class SweepHeuristic:
    """The hand-written online sweep (module doc). Policy protocol: ``reset(env, obs, info)``
    then ``act(obs, info) -> action``."""

    name = "heuristic"

    def __init__(self, freq: int | None = None, slow_ri: float = 0.3, confidence: float | None = None,
                 pass_m: float = 0.3, shift_m: float = 0.5, declare_ri: float = 0.0):
        self.freq, self.slow_ri, self.confidence = freq, float(slow_ri), confidence
        self.pass_m, self.shift_m, self.declare_ri = float(pass_m), float(shift_m), float(declare_ri)
        self.env: SurveyEnv | None = None

    def reset(self, env: SurveyEnv, obs: Any = None, info: dict | None = None) -> None:
        self.env = env
        c = env.config
        self._freq = env.n_frequencies // 2 if self.freq is None else int(self.freq)
        self._thr = c.detect_threshold if self.confidence is None else max(float(self.confidence),
                                                                           c.detect_threshold)
        s = env.site
        self._spacing = c.trace_spacing if c.trace_spacing > 0 else s.spacing
        pos = env.position
        rooms = [room_along(pos, env.heading(d), s.area) for d in range(env.n_directions)]
        self._dir = int(np.argmax(rooms))
        self._plan: list[tuple[int, int]] = []  # queued (direction, speed) moves of a turn

    def _declare_now(self, info: dict) -> bool:
        box, n = info.get("detected_box"), int(info.get("line_traces", 0))
        if box is None or n == 0 or info.get("predicted_material") is None:
            return False
        key = "belief_confidence" if self.env.config.evidence else "confidence"
        if float(info.get(key, 0.0)) < self._thr or float(info.get("r_i", 0.0)) < self.declare_ri:
            return False
        centre = 0.5 * (box[0] + box[2] - 1)
        return (n - 1 - centre) * self._spacing >= self.pass_m

    def act(self, obs: Any, info: dict) -> int:
        env = self.env
        if env is None:
            raise RuntimeError("call reset(env, obs, info) first")
        c = env.config
        if not self._plan and self._declare_now(info):
            return env.declare_action
        A = env.site.area
        pos = np.asarray(info.get("position", env.position), dtype=np.float64)
        fast, slow = int(np.argmax(c.speeds)), int(np.argmin(c.speeds))
        if self._plan:
            d, sp = self._plan.pop(0)
            if room_along(pos, env.heading(d), A) + _EPS >= c.speeds[sp]:
                if not self._plan:
                    self._dir = self._next_dir
                return env.encode_action(d, sp, self._freq)
            self._plan = []
            self._dir = self._next_dir
        speed = slow if float(info.get("r_i", 0.0)) >= self.slow_ri else fast
        room = room_along(pos, env.heading(self._dir), A)
        if room + _EPS >= c.speeds[speed]:
            return env.encode_action(self._dir, speed, self._freq)
        if room + _EPS >= c.speeds[slow]:
            return env.encode_action(self._dir, slow, self._freq)
        # boundary: turn 90 degrees towards the side with more room, shift, turn again
        n_dir = env.n_directions
        q = max(1, n_dir // 4)
        reverse = (self._dir + 2 * q) % n_dir
        sides = sorted(((self._dir + q) % n_dir, (self._dir - q) % n_dir),
                       key=lambda d: -room_along(pos, env.heading(d), A))
        side_room = room_along(pos, env.heading(sides[0]), A)
        plan = [(sides[0], sp) for sp in _step_plan(min(self.shift_m, side_room), c.speeds, at_most=True)]
        if plan:
            self._next_dir = reverse
            self._plan = plan
            d, sp = self._plan.pop(0)
            if not self._plan:
                self._dir = self._next_dir
            return env.encode_action(d, sp, self._freq)
        # no room to shift: go back, or wherever there is room
        rooms = [room_along(pos, env.heading(d), A) for d in range(n_dir)]
        self._dir = reverse if rooms[reverse] + _EPS >= c.speeds[slow] else int(np.argmax(rooms))
        return env.encode_action(self._dir, fast if rooms[self._dir] + _EPS >= c.speeds[fast] else slow, self._freq)


class RandomPolicy:
    """Uniform random actions (:class:`RandomAgent`), re-seeded per evaluation run."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.seed = int(seed)
        self.agent: RandomAgent | None = None

    def reset(self, env: SurveyEnv, obs: Any = None, info: dict | None = None) -> None:
        if self.agent is None:
            self.agent = RandomAgent(env.action_space, self.seed)

    def act(self, obs: Any, info: dict | None = None) -> int:
        return self.agent.act(obs)
