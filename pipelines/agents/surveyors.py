"""Strong survey baselines for the budgeted comparison (docs/design.md section 8; issue #30).

Each drives the same survey env (:class:`~pipelines.survey.SurveyEnv`) with the same perceptor
and is judged by the same success test as every other method; none reads the ground truth.

- :class:`CutRaster`: the conventional raster (:class:`~pipelines.agents.baselines.RasterSurvey`:
  the same boustrophedon, private env with the limits lifted, offline perception of the
  recorded lines and the same declaration rule) stopped after ``budget`` steps, the line under
  way kept as far as it got; at one fixed frequency or cycling through the frequencies line
  by line (``cycle``). With a budget of at least the full survey's steps and one frequency it
  is the raster itself.
- :class:`SprtRaster`: the raster driven online in the env (from its start: first to the
  nearest corner line, then the boustrophedon) that stops as soon as a sequential
  probability-ratio test on the perceptor's belief passes: the top class's posterior odds
  p / (1 - p) (the fused belief's with ``evidence``, the window's classifier's without) reach
  Wald's upper threshold A = (1 - beta) / alpha (:func:`sprt_threshold`), on a window with a
  classified RoI whose centre lies ``pass_m`` behind the newest trace (the line has crossed
  the apex: the sweep heuristic's rule). It declares at the end of the raster otherwise.
- :class:`CoarseToFine`: a low-frequency lawnmower at wide spacing (``coarse_spacing``), then
  one high-frequency pass of ``pass_m`` metres through the best apex the coarse lines saw (best
  r_i x confidence), across the pipe's axis as the two best apexes of different coarse lines
  estimate it (``fine_heading="across"``, the default; the nearest of the env's headings), or
  perpendicular to the coarse lines (``"perpendicular"``, and the fallback without two
  apexes), then a declaration (or earlier, with the SPRT, when ``alpha`` is given).
- :class:`InfoGainSurveyor`: a greedy information-gain policy. Belief: the apex position on a
  grid of the site (cells of ``cell_m``; a point model: the place where a crossing finds the
  pipe) times the material. Sensor model: a look at frequency f along a leg of ``look_m``
  metres detects an apex within ``sense_m`` of the leg with probability ``p_detect`` (and
  reports one elsewhere with ``p_false``), localised to ``sigma_m``; a detected apex is
  classified with the per-frequency confusion matrix ``confusion`` (F, K, K) (row: true class,
  column: predicted, rows summing to 1; e.g. the classifier's on the val split). Each decision
  picks the heading and frequency of the next leg with the largest expected drop in entropy,
  position (planning treats a hit as localising the apex to its cell, so the drop is
  H - P(miss) H(position | miss)) plus ``material_weight`` x P(hit) x I(material; prediction |
  f); it drives the leg, updates the belief with what the leg's new traces showed (Bayes with
  the sensor model; the material once per line, from the line's best-scoring window), and stops
  with the SPRT of :class:`SprtRaster`. Without any expected gain within reach it heads for the
  most probable cell.

Policy protocols as :mod:`pipelines.agents.evaluate`: :class:`CutRaster` has
``run_episode(env, site, seed)`` (and ``with_budget(n)`` for :mod:`pipelines.evaluate.budgets`),
the others ``reset(env, obs, info)`` and ``act(obs, info)``. The online ones never leave the
area (a move never exceeds the room along its heading) and use the env's limits and step
budget as every agent does.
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
from pipelines.survey.sites import Site, heading_vector, room_along

from .baselines import RasterSurvey, _step_plan, battery_used, scene_factors

__all__ = ["sprt_threshold", "posterior_odds", "settled_roi", "confident_look", "CutRaster", "SprtRaster", "CoarseToFine",
           "InfoGainSurveyor", "entropy", "expected_position_drop", "material_information", "confusion_by_frequency"]

_EPS = 1e-9
_TINY = 1e-300


# --- the stopping test ------------------------------------------------------------------

def sprt_threshold(alpha: float, beta: float) -> float:
    """Wald's upper threshold A = (1 - beta) / alpha of the sequential probability-ratio test
    (alpha: the error of declaring wrongly, beta: of going on past the truth)."""
    if not (0 < alpha < 1 and 0 <= beta < 1):
        raise ValueError(f"SPRT needs 0 < alpha < 1 and 0 <= beta < 1 (got {alpha}, {beta})")
    return (1.0 - beta) / alpha


def posterior_odds(p: float) -> float:
    """p / (1 - p) (infinite at p = 1)."""
    p = float(p)
    return math.inf if p >= 1.0 else p / max(1.0 - p, _TINY)


def settled_roi(env: SurveyEnv, info: dict, pass_m: float = 0.3, interior: bool = True) -> bool:
    """Whether the current window's RoI is one a look can trust: classified, its centre
    ``pass_m`` metres behind the newest trace (the line has crossed the apex: the sweep
    heuristic's rule) and, with ``interior``, touching neither end of the window. The last
    condition rejects the background-removal ghost: while a hyperbola's flank enters (or
    leaves) a window whose other traces are flat, removing the window's mean trace paints the
    flank's inverse over the flat traces, and the detector boxes them from the window's end on,
    with a higher r_i than the true apex's (measured on synthetic sites, whose edge traces carry
    the hyperbola's tail: 1.6-1.7 against 0.85)."""
    box, n = info.get("detected_box"), int(info.get("line_traces", 0))
    if box is None or n == 0 or info.get("predicted_material") is None:
        return False
    if interior and (box[0] <= 0 or box[2] >= n):
        return False
    c = env.config
    spacing = c.trace_spacing if c.trace_spacing > 0 else env.site.spacing
    centre = 0.5 * (box[0] + box[2] - 1)
    return (n - 1 - centre) * spacing >= pass_m - _EPS


def confident_look(env: SurveyEnv, info: dict, threshold: float, pass_m: float = 0.3) -> bool:
    """The SPRT's stop (module doc): the current window's RoI is settled (:func:`settled_roi`)
    and the top class's posterior odds (the belief's with ``evidence``, the window's without)
    reach ``threshold``."""
    if not settled_roi(env, info, pass_m):
        return False
    key = "belief_confidence" if env.config.evidence else "confidence"
    return posterior_odds(float(info.get(key, 0.0))) >= threshold


# --- routes -----------------------------------------------------------------------------

class _Route:
    """A queue of legs (direction index, distance m (inf: to the boundary), frequency index)
    driven in whole env steps: fast steps while the rest of the leg (and the room along it)
    allows, then slow ones (the rest rounded to the nearest slow step); never past the boundary."""

    def __init__(self):
        self.legs: list[list] = []

    def add(self, direction: int, distance: float, freq: int) -> None:
        if distance > _EPS:
            self.legs.append([int(direction), float(distance), int(freq)])

    def clear(self) -> None:
        self.legs = []

    def __bool__(self) -> bool:
        return bool(self.legs)

    def next_move(self, env: SurveyEnv, pos) -> tuple[int, int, int] | None:
        """(direction, speed index, freq) of the next step, or None when the route is done."""
        c = env.config
        fast, slow = int(np.argmax(c.speeds)), int(np.argmin(c.speeds))
        while self.legs:
            d, rest, f = self.legs[0]
            room = room_along(pos, env.heading(d), env.site.area)
            for sp in (fast, slow):
                v = c.speeds[sp]
                if v <= room + _EPS and (v <= rest + _EPS or (sp == slow and rest >= 0.5 * v - _EPS)):
                    self.legs[0][1] = rest - v
                    return d, sp, f
            self.legs.pop(0)
        return None


def _axis_legs(route: _Route, env: SurveyEnv, pos, target, freq: int) -> None:
    """Legs along x, then along y, from ``pos`` to ``target`` (transits)."""
    q = env.n_directions // 4
    dx, dy = float(target[0] - pos[0]), float(target[1] - pos[1])
    route.add(0 if dx >= 0 else 2 * q, abs(dx), freq)
    route.add(q if dy >= 0 else 3 * q, abs(dy), freq)


def _lawnmower_legs(route: _Route, env: SurveyEnv, start, spacing: float, freqs) -> None:
    """Boustrophedon lines along x from the corner line ``start`` (x at 0 or A, y at spacing / 2
    or A - spacing / 2), shifting by ``spacing`` towards the far side; line k at ``freqs(k)``."""
    A = env.site.area
    q = env.n_directions // 4
    east = start[0] < A / 2
    north = start[1] < A / 2
    y, k = float(start[1]), 0
    while True:
        route.add(0 if east else 2 * q, math.inf, freqs(k))
        ny = y + spacing if north else y - spacing
        if ny > A - _EPS or ny < _EPS:  # the next line would not fit (the raster's rule)
            break
        route.add(q if north else 3 * q, spacing, freqs(k + 1))
        y, east, k = ny, not east, k + 1


def _nearest_corner_line(pos, area: float, spacing: float) -> tuple[float, float]:
    """The raster's four possible first-line starts, the nearest to ``pos``."""
    y_lo, y_hi = min(spacing / 2.0, area), max(area - spacing / 2.0, 0.0)
    starts = [(0.0, y_lo), (area, y_lo), (0.0, y_hi), (area, y_hi)]
    return min(starts, key=lambda s: (s[0] - pos[0]) ** 2 + (s[1] - pos[1]) ** 2)


def _freq_cycle(base: int, n: int, cycle: bool):
    return (lambda k: (base + k) % n) if cycle else (lambda k: base)


# --- (a) the raster cut at a step budget -------------------------------------------------

@dataclass
class CutRaster(RasterSurvey):
    """The raster stopped after ``budget`` steps (module doc); ``budget`` None: the env's
    ``step_budget`` if it has one, else the whole survey. ``cycle``: line k at frequency
    (freq + k) mod F instead of ``freq`` throughout."""

    budget: int | None = None
    cycle: bool = False
    name: str = "cut_raster"

    def with_budget(self, n: int) -> "CutRaster":
        return replace(self, budget=int(n))

    def run_episode(self, env: SurveyEnv, site: int, seed: int | None = None) -> dict:
        c = env.config
        renv = self.survey_env(env, site)
        s = renv.sites[0]
        base = env.n_frequencies // 2 if self.freq is None else int(self.freq)
        freqs = _freq_cycle(base, env.n_frequencies, self.cycle)
        budget = self.budget if self.budget is not None else getattr(env, "step_budget", None)
        cap = 10 ** 9 if budget is None else int(budget)
        if cap < 1:
            raise ValueError(f"a step budget is at least 1 step (got {budget})")
        lines, total_return, info = self._drive_capped(renv, c, freqs, cap, seed)
        per = renv.perception
        pieces = [(k, b, p, ln["freq"]) for k, ln in enumerate(lines) for b, p in self._line_pieces(ln)]
        percepts = [per.perceive(b, s.dt) for _, b, _, _ in pieces]
        best, best_points, best_freq, success, success_metal, pred, confidence, views = _declare_offline(
            s, per, c, pieces, percepts)
        other = bool(_declare_offline(s, per, replace(c, evidence=not c.evidence), pieces, percepts)[3])
        by_judge = {"success_belief": bool(success), "success_window": other} if c.evidence else \
            {"success_window": bool(success), "success_belief": other}
        hits = [False] * len(lines)
        oracle = False  # some classified window would win a declaration (the best any choice of window does)
        for (k, _, pts, f), p in zip(pieces, percepts):
            crossed, at, asmp = window_apex(s, pts, f)
            hits[k] = hits[k] or bool(crossed and p.box is not None and apex_hit(p.box, at, asmp))
            oracle = oracle or bool(p.classified and p.box is not None and judge_window(
                s, pts, f, p.box, per.classes[p.predicted_index], p.confidence, c.detect_threshold))
        steps, dist, traces = int(info.get("steps", 0)), float(info.get("distance_m", 0.0)), int(info.get("traces", 0))
        return {
            "site": int(site), "scene_id": int(s.scene_id), **scene_factors(s),
            "declared": True, "success": bool(success), **by_judge, "success_metal": bool(success_metal),
            "truncated": False,
            "truncation_reason": None, "predicted_material": pred,
            "material_correct": None if pred is None else pred == s.material,
            "confidence": float(confidence), "views": int(views), "steps": steps, "distance_m": dist,
            "traces": traces, "battery_used": battery_used(c, dist, traces), "return": float(total_return),
            "frequency_index": int(best_freq),
            "budget": None if budget is None else int(budget), "lines": len(lines),
            "line_frequencies": [int(ln["freq"]) for ln in lines], "lines_apex_hit": int(sum(hits)),
            "declared_line": best, "pieces": len(pieces), "oracle_success": oracle,
            "declared_line_crosses": bool(best_points is not None and window_apex(s, best_points, best_freq)[0]),
        }

    def _line_pieces(self, ln: dict) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(b, p) for _, b, p in self._pieces([ln])]

    def _drive_capped(self, renv: SurveyEnv, c: SurveyConfig, freqs, cap: int,
                      seed: int | None) -> tuple[list[dict], float, dict]:
        """:meth:`RasterSurvey._drive_lines` with line k at ``freqs(k)`` (the shift to it too)
        and at most ``cap`` steps; the line under way when the budget ends is kept."""
        A = renv.sites[0].area
        q = c.n_directions // 4
        along, back, across = (0, 2 * q, q) if self.axis == "x" else (q, 3 * q, 0)
        start = (0.0, self.spacing / 2.0) if self.axis == "x" else (self.spacing / 2.0, 0.0)
        if self.spacing / 2.0 > A:
            raise ValueError(f"raster spacing {self.spacing} m does not fit the {A} m area")
        obs, info = renv.reset(seed=seed, options={"site": 0, "position": start, "freq": freqs(0)})
        fast = int(np.argmax(c.speeds))
        lines: list[dict] = []
        total, steps, k, direction = 0.0, 0, 0, along

        def keep():
            pts = renv.line_points().copy()
            if len(pts) >= 2:
                lines.append({"bscan": renv.line_bscan().copy(), "points": pts, "freq": int(freqs(k)),
                              "length": float(info["line_length"]),
                              "offset": float(np.mean(pts[:, 1] if self.axis == "x" else pts[:, 0]))})

        while True:
            moved = False
            while steps < cap and room_along(renv.position, renv.heading(direction), A) > _EPS:
                obs, r, _, _, info = renv.step(renv.encode_action(direction, fast, freqs(k)))
                total, steps, moved = total + r, steps + 1, True
            if moved:
                keep()
            if steps >= cap:
                break
            pos = renv.position
            lateral = pos[1] if self.axis == "x" else pos[0]
            if lateral + self.spacing > A - _EPS:
                break
            for sp in _step_plan(self.spacing, c.speeds):
                if steps >= cap:
                    break
                obs, r, _, _, info = renv.step(renv.encode_action(across, sp, freqs(k)))
                total, steps = total + r, steps + 1
            if steps >= cap:
                break
            direction, k = (back if direction == along else along), k + 1
        return lines, total, info


def _declare_offline(s: Site, per, c: SurveyConfig, pieces: list, percepts: list) -> tuple:
    """The raster's declaration over pieces (line, B-scan, points, freq) of lines at their own
    frequencies: with ``evidence`` the fused belief of every classified piece; without, the
    classified piece of the highest r_i x confidence. Returns (declared line, its points, its
    freq, success, success_metal, material or None, confidence, views)."""
    if c.evidence:
        belief = Belief(per.n_classes, per.tempering, gate=c.belief_gate)
        for (k, _, pts, f), p in zip(pieces, percepts):
            if p.classified and p.box is not None:
                belief = belief.with_view(View(k, f, p.box, pts, np.log(np.clip(p.probabilities, 1e-12, None)),
                                               float(p.r_i)))
        view = belief.declared_view
        if view is None:
            return -1, None, 0, False, False, None, 0.0, 0
        pred = per.classes[belief.material_index]
        return (view.line, view.points, view.freq, judge_belief(s, belief, per.classes, c.detect_threshold),
                judge_belief(s, belief, per.classes, c.detect_threshold, metal_only=True), pred, belief.confidence,
                belief.n_fused)
    scores = [p.r_i * p.confidence if p.classified else -math.inf for p in percepts]
    if not scores or max(scores) == -math.inf:
        return (-1 if not pieces else pieces[0][0], None if not pieces else pieces[0][2],
                0 if not pieces else pieces[0][3], False, False, None, 0.0, 0)
    i = int(np.argmax(scores))
    k, _, pts, f = pieces[i]
    p = percepts[i]
    pred = per.classes[p.predicted_index]
    return (k, pts, f, judge_window(s, pts, f, p.box, pred, p.confidence, c.detect_threshold),
            judge_window(s, pts, f, p.box, pred, p.confidence, c.detect_threshold, metal_only=True), pred,
            p.confidence, 1)


# --- (b) the raster with a sequential probability-ratio test ----------------------------

class SprtRaster:
    """The online raster with the SPRT's stop (module doc). ``stop=False``: the raster alone,
    declaring at its end."""

    name = "sprt_raster"

    def __init__(self, spacing: float = 0.5, freq: int | None = None, cycle: bool = False, alpha: float = 0.05,
                 beta: float = 0.05, pass_m: float = 0.3, stop: bool = True):
        if not spacing > 0:
            raise ValueError(f"raster spacing must be positive (got {spacing})")
        self.spacing, self.freq, self.cycle = float(spacing), freq, bool(cycle)
        self.threshold = sprt_threshold(alpha, beta)
        self.pass_m, self.stop = float(pass_m), bool(stop)
        self.env: SurveyEnv | None = None

    def reset(self, env: SurveyEnv, obs: Any = None, info: dict | None = None) -> None:
        if env.n_directions % 4:
            raise ValueError(f"the raster needs n_directions divisible by 4 (got {env.n_directions})")
        self.env = env
        base = env.n_frequencies // 2 if self.freq is None else int(self.freq)
        freqs = _freq_cycle(base, env.n_frequencies, self.cycle)
        self.route = _Route()
        pos = env.position
        start = _nearest_corner_line(pos, env.site.area, self.spacing)
        _axis_legs(self.route, env, pos, start, freqs(0))
        _lawnmower_legs(self.route, env, start, self.spacing, freqs)

    def act(self, obs: Any, info: dict) -> int:
        env = self.env
        if env is None:
            raise RuntimeError("call reset(env, obs, info) first")
        if self.stop and confident_look(env, info, self.threshold, self.pass_m):
            return env.declare_action
        move = self.route.next_move(env, env.position)
        return env.declare_action if move is None else env.encode_action(*move)


# --- (c) coarse to fine ------------------------------------------------------------------

class CoarseToFine:
    """Low-frequency lawnmower at wide spacing, then a high-frequency pass over the best apex
    (module doc). ``coarse_freq`` / ``fine_freq``: frequency indices (None: the lowest / the
    highest); ``pass_m``: the fine pass's length; ``alpha``: None for no SPRT, else the SPRT
    (with ``beta``) may stop the survey early."""

    name = "coarse_to_fine"

    def __init__(self, coarse_spacing: float = 1.0, coarse_freq: int | None = None, fine_freq: int | None = None,
                 pass_m: float = 1.2, fine_heading: str = "across", alpha: float | None = None, beta: float = 0.05,
                 pass_behind_m: float = 0.3, min_apex_gap_m: float = 0.2):
        if fine_heading not in ("across", "perpendicular"):
            raise ValueError(f"fine_heading must be 'across' or 'perpendicular' (got {fine_heading!r})")
        if not (coarse_spacing > 0 and pass_m > 0):
            raise ValueError("coarse_spacing and pass_m must be positive")
        self.coarse_spacing, self.coarse_freq, self.fine_freq = float(coarse_spacing), coarse_freq, fine_freq
        self.pass_m, self.fine_heading = float(pass_m), fine_heading
        self.threshold = None if alpha is None else sprt_threshold(alpha, beta)
        self.pass_behind_m, self.min_apex_gap_m = float(pass_behind_m), float(min_apex_gap_m)
        self.env: SurveyEnv | None = None

    def reset(self, env: SurveyEnv, obs: Any = None, info: dict | None = None) -> None:
        if env.n_directions % 4:
            raise ValueError(f"coarse-to-fine needs n_directions divisible by 4 (got {env.n_directions})")
        self.env = env
        F = env.n_frequencies
        self._coarse = 0 if self.coarse_freq is None else int(self.coarse_freq)
        self._fine = F - 1 if self.fine_freq is None else int(self.fine_freq)
        self.route = _Route()
        pos = env.position
        start = _nearest_corner_line(pos, env.site.area, self.coarse_spacing)
        _axis_legs(self.route, env, pos, start, self._coarse)
        _lawnmower_legs(self.route, env, start, self.coarse_spacing, lambda k: self._coarse)
        self.phase = "coarse"
        self.views: dict[int, tuple[float, np.ndarray]] = {}  # coarse line -> (score, apex point)
        self._line, self._last = -1, None
        self.pass_heading: int | None = None
        self.pass_centre: np.ndarray | None = None

    def _note(self, info: dict) -> None:
        """Keep the coarse line's best apex (r_i x confidence) from the window's RoI."""
        box = info.get("detected_box")
        if not settled_roi(self.env, info, self.pass_behind_m):
            return
        pts = self.env.line_points()
        if len(pts) == 0:
            return
        centre = int(np.clip(round(0.5 * (box[0] + box[2] - 1)), 0, len(pts) - 1))
        score = float(info.get("r_i", 0.0)) * float(info.get("confidence", 0.0))
        old = self.views.get(self._line)
        if old is None or score > old[0]:
            self.views[self._line] = (score, pts[centre].copy())

    def _plan_pass(self) -> None:
        env = self.env
        A = env.site.area
        n_dir = env.n_directions
        q = n_dir // 4
        ranked = sorted(self.views.values(), key=lambda v: -v[0])
        centre = ranked[0][1] if ranked else np.array([A / 2.0, A / 2.0])
        heading = q  # perpendicular to the coarse lines (along y)
        if self.fine_heading == "across" and len(ranked) >= 2:
            other = next((v[1] for v in ranked[1:] if np.linalg.norm(v[1] - centre) >= self.min_apex_gap_m), None)
            if other is not None:
                axis = other - centre
                across = math.atan2(axis[1], axis[0]) + math.pi / 2.0
                heading = int(round(across / (2.0 * math.pi / n_dir))) % n_dir
        # go through the centre the way with more room ahead
        u = heading_vector(env.heading(heading))
        back_dir = (heading + 2 * q) % n_dir
        back = min(self.pass_m / 2.0, room_along(centre, env.heading(back_dir), A))
        fwd = min(self.pass_m / 2.0, room_along(centre, env.heading(heading), A))
        start = centre - back * u
        self.pass_heading, self.pass_centre = heading, centre
        self.route.clear()
        _axis_legs(self.route, env, env.position, start, self._fine)
        self.route.add(heading, back + fwd, self._fine)
        self.phase = "fine"

    def act(self, obs: Any, info: dict) -> int:
        env = self.env
        if env is None:
            raise RuntimeError("call reset(env, obs, info) first")
        if self.threshold is not None and confident_look(env, info, self.threshold, self.pass_behind_m):
            return env.declare_action
        if self.phase == "coarse":
            self._note(info)
        move = self.route.next_move(env, env.position)
        if move is None and self.phase == "coarse":
            self._plan_pass()
            move = self.route.next_move(env, env.position)
        if move is None:
            return env.declare_action
        if self.phase == "coarse" and (move[0], move[2]) != self._last:
            self._line += 1
            self._last = (move[0], move[2])
        return env.encode_action(*move)


# --- (d) greedy information gain ---------------------------------------------------------

def entropy(p: np.ndarray, axis: int = -1) -> np.ndarray:
    """Shannon entropy (nats) of distributions along ``axis`` (0 log 0 = 0)."""
    p = np.asarray(p, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
    return -t.sum(axis=axis)


def expected_position_drop(prior: np.ndarray, covered: np.ndarray, p_detect: float) -> np.ndarray:
    """Expected entropy drop (nats) of the position belief ``prior`` (G,) from looks whose
    coverage masks are ``covered`` (L, G) bool, when a hit localises the apex to its cell:
    H(prior) - P(miss) H(prior | miss), P(miss) = 1 - p_detect x mass covered."""
    prior = np.asarray(prior, dtype=np.float64).reshape(-1)
    cov = np.asarray(covered, dtype=bool).reshape(-1, prior.size)
    miss_like = np.where(cov, 1.0 - p_detect, 1.0)  # (L, G)
    joint = miss_like * prior[None, :]
    p_miss = joint.sum(axis=1)
    post = joint / np.maximum(p_miss, _TINY)[:, None]
    return float(entropy(prior)) - p_miss * entropy(post, axis=1)


def material_information(material: np.ndarray, confusion: np.ndarray) -> np.ndarray:
    """I(material; prediction | f) in nats for each frequency f: ``material`` (K,) the belief,
    ``confusion`` (F, K, K) P(prediction = k | true m, f)."""
    pm = np.asarray(material, dtype=np.float64).reshape(-1)
    C = np.asarray(confusion, dtype=np.float64)
    joint = pm[None, :, None] * C  # (F, m, k)
    pk = joint.sum(axis=1)  # (F, k)
    post = joint / np.maximum(pk, _TINY)[:, None, :]  # P(m | k, f)
    h_post = entropy(np.moveaxis(post, 1, 2), axis=2)  # (F, k)
    return float(entropy(pm)) - (pk * h_post).sum(axis=1)


def confusion_by_frequency(frequencies, true_labels, probabilities, frequency_values, classes,
                           prior_count: float = 1.0) -> np.ndarray:
    """The (F, K, K) per-frequency confusion matrices (row: true class, column: the arg-max
    prediction; rows sum to 1) of classified crops: ``frequencies`` (n,) each crop's centre
    frequency, ``true_labels`` (n,) its class name, ``probabilities`` (n, K) the classifier's,
    ``frequency_values`` (F,) the site's frequencies in index order, ``classes`` (K,) the class
    names in the probabilities' order. ``prior_count`` pseudo-counts per cell (Laplace) keep a
    row with few crops from claiming certainty. Use crops of the val split (the classifier's
    ``predictions.csv`` when it evaluated val), never the sites the policy is scored on."""
    f = np.asarray(frequencies, dtype=np.float64).reshape(-1)
    P = np.asarray(probabilities, dtype=np.float64).reshape(f.size, -1)
    fv = np.asarray(frequency_values, dtype=np.float64).reshape(-1)
    classes = [str(c) for c in classes]
    K = len(classes)
    if P.shape[1] != K:
        raise ValueError(f"{P.shape[1]} probabilities per crop for {K} classes")
    fi = np.argmin(np.abs(f[:, None] - fv[None, :]), axis=1)
    ti = np.array([classes.index(str(t)) for t in true_labels], dtype=np.int64).reshape(-1)
    if ti.size != f.size:
        raise ValueError("one true label per crop")
    counts = np.full((fv.size, K, K), float(prior_count))
    np.add.at(counts, (fi, ti, np.argmax(P, axis=1)), 1.0)
    return counts / counts.sum(axis=2, keepdims=True)


class InfoGainSurveyor:
    """The greedy information-gain policy (module doc).

    confusion: (F, K, K) per-frequency confusion matrices (rows: true class, summing to 1).
    cell_m: grid cell side; look_m: a leg's length; sense_m: how near a leg an apex must lie
    to be seen; p_detect, p_false: detection and false-report probabilities; sigma_m: how
    well a hit locates the apex; hit_ri: the least r_i of a window counted as a hit;
    material_weight: weight of the material's expected drop; position_prior (G, G) and
    material_prior (K,): the initial belief (None: uniform; the grid's rows are y, columns x);
    alpha, beta, pass_m: the SPRT's stop (:func:`confident_look`).
    """

    name = "info_gain"

    def __init__(self, confusion, cell_m: float = 0.1, look_m: float = 0.5, sense_m: float = 0.15,
                 p_detect: float = 0.8, p_false: float = 0.05, sigma_m: float = 0.1, hit_ri: float = 0.3,
                 material_weight: float = 1.0, position_prior=None, material_prior=None, alpha: float = 0.05,
                 beta: float = 0.05, pass_m: float = 0.3):
        C = np.asarray(confusion, dtype=np.float64)
        if C.ndim != 3 or C.shape[1] != C.shape[2] or np.any(C < 0):
            raise ValueError(f"confusion must be (n_freq, n_class, n_class) probabilities, got {C.shape}")
        self.confusion = C / np.maximum(C.sum(axis=2, keepdims=True), _TINY)
        if not (0 < p_detect <= 1 and 0 <= p_false < p_detect):
            raise ValueError(f"need 0 <= p_false < p_detect <= 1 (got {p_false}, {p_detect})")
        if not (cell_m > 0 and look_m > 0 and sense_m > 0 and sigma_m > 0):
            raise ValueError("cell_m, look_m, sense_m and sigma_m must be positive")
        self.cell_m, self.look_m, self.sense_m, self.sigma_m = float(cell_m), float(look_m), float(sense_m), float(sigma_m)
        self.p_detect, self.p_false, self.hit_ri = float(p_detect), float(p_false), float(hit_ri)
        self.material_weight = float(material_weight)
        self.position_prior = None if position_prior is None else np.asarray(position_prior, dtype=np.float64)
        self.material_prior = None if material_prior is None else np.asarray(material_prior, dtype=np.float64)
        self.threshold = sprt_threshold(alpha, beta)
        self.pass_m = float(pass_m)
        self.env: SurveyEnv | None = None

    # --- belief ----------------------------------------------------------------------

    def reset(self, env: SurveyEnv, obs: Any = None, info: dict | None = None) -> None:
        F, K = self.confusion.shape[:2]
        if F != env.n_frequencies or K != env.perception.n_classes:
            raise ValueError(f"confusion is for {F} frequencies x {K} classes; the env has "
                             f"{env.n_frequencies} x {env.perception.n_classes}")
        self.env = env
        A = env.site.area
        G = max(1, int(math.ceil(A / self.cell_m - 1e-9)))
        c = (np.arange(G) + 0.5) * (A / G)
        gx, gy = np.meshgrid(c, c)  # rows y, columns x
        self.cells = np.stack([gx.ravel(), gy.ravel()], axis=1)  # (G*G, 2)
        self.grid = G
        if self.position_prior is None:
            pos = np.full(G * G, 1.0 / (G * G))
        else:
            if self.position_prior.shape != (G, G):
                raise ValueError(f"position_prior must be ({G}, {G}) for cells of {A / G:.3f} m")
            pos = self.position_prior.ravel() / self.position_prior.sum()
        self.position = pos
        self.material = (np.full(K, 1.0 / K) if self.material_prior is None
                         else self.material_prior / self.material_prior.sum())
        self._material0 = self.material.copy()
        self.lines: dict[int, tuple[float, int, int]] = {}  # line -> (score, freq, predicted class)
        self._line, self._last = -1, None
        self._plan: list[tuple[int, int, int]] = []
        self._leg_traces0 = int((info or {}).get("traces", 0))

    def _covered(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(L, G*G) bool: the cells within ``sense_m`` of each segment start -> end."""
        a, b = starts[:, None, :], ends[:, None, :]
        ab = b - a
        t = np.clip(((self.cells[None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), _TINY), 0.0, 1.0)
        nearest = a + t[..., None] * ab
        return np.linalg.norm(self.cells[None] - nearest, axis=-1) <= self.sense_m + _EPS

    def _update_position(self, points: np.ndarray, hit_point: np.ndarray | None) -> None:
        if len(points) == 0:
            return
        if hit_point is not None:
            d2 = ((self.cells - hit_point[None]) ** 2).sum(-1)
            like = self.p_false + self.p_detect * np.exp(-0.5 * d2 / self.sigma_m ** 2)
        else:
            cov = self._covered(points[:-1] if len(points) > 1 else points, points[1:] if len(points) > 1 else points)
            like = np.where(cov.any(axis=0), 1.0 - self.p_detect, 1.0 - self.p_false)
        post = self.position * like
        self.position = post / max(post.sum(), _TINY)

    def _update_material(self) -> None:
        m = np.log(np.maximum(self._material0, _TINY))
        for _, f, k in self.lines.values():
            m = m + np.log(np.maximum(self.confusion[f, :, k], _TINY))
        m = np.exp(m - m.max())
        self.material = m / m.sum()

    def observe(self, info: dict) -> None:
        """Update the belief with the leg just driven: its new traces' window (a hit or a miss)."""
        env = self.env
        pts = env.line_points()
        new = min(int(info.get("traces", 0)) - self._leg_traces0, len(pts))
        self._leg_traces0 = int(info.get("traces", 0))
        if new <= 0:
            return
        fresh = pts[len(pts) - new:]
        box = info.get("detected_box")
        hit_point = None
        if settled_roi(env, info, 0.0) and float(info.get("r_i", 0.0)) >= self.hit_ri:
            centre = int(np.clip(round(0.5 * (box[0] + box[2] - 1)), 0, len(pts) - 1))
            if centre >= len(pts) - new:
                hit_point = pts[centre]
            k = int(np.argmax(info["probabilities"]))
            score = float(info.get("r_i", 0.0)) * float(info.get("confidence", 0.0))
            old = self.lines.get(self._line)
            if old is None or score > old[0]:
                self.lines[self._line] = (score, int(info.get("frequency_index", 0)), k)
                self._update_material()
        self._update_position(fresh, hit_point)

    # --- planning ----------------------------------------------------------------------

    def gains(self, pos) -> tuple[np.ndarray, np.ndarray]:
        """(expected entropy drop (n_directions, F) in nats, leg lengths (n_directions,)) of a
        leg from ``pos`` along each heading at each frequency (0 where there is no room)."""
        env = self.env
        A = env.site.area
        slow = float(min(env.config.speeds))
        n_dir = env.n_directions
        pos = np.asarray(pos, dtype=np.float64)
        lengths = np.array([min(self.look_m, room_along(pos, env.heading(d), A)) for d in range(n_dir)])
        ends = np.stack([pos + lengths[d] * heading_vector(env.heading(d)) for d in range(n_dir)])
        cov = self._covered(np.repeat(pos[None], n_dir, axis=0), ends)
        d_pos = expected_position_drop(self.position, cov, self.p_detect)
        p_hit = self.p_detect * (cov * self.position[None]).sum(axis=1)
        info_m = material_information(self.material, self.confusion)  # (F,)
        g = d_pos[:, None] + self.material_weight * p_hit[:, None] * info_m[None, :]
        g[lengths < slow - _EPS] = -math.inf
        return g, lengths

    def _choose(self) -> tuple[int, int, float]:
        """(direction, freq, leg length) of the next leg."""
        env = self.env
        pos = env.position
        g, lengths = self.gains(pos)
        cur = self._last
        if cur is not None and np.isfinite(g[cur]):
            g = g.copy()
            g[cur] += 1e-9  # a tie: keep the line going
        best = np.unravel_index(int(np.argmax(g)), g.shape)
        if g[best] > 1e-6:
            return int(best[0]), int(best[1]), float(lengths[best[0]])
        # nothing to gain within reach: head for the most probable cell
        target = self.cells[int(np.argmax(self.position))]
        bearing = math.atan2(target[1] - pos[1], target[0] - pos[0])
        n_dir = env.n_directions
        order = sorted(range(n_dir), key=lambda d: abs(math.remainder(env.heading(d) - bearing, 2 * math.pi)))
        d = next((d for d in order if np.isfinite(g[d, 0])), order[0])
        f = int(np.argmax(material_information(self.material, self.confusion)))
        return d, f, float(min(lengths[d], max(np.linalg.norm(target - pos), min(env.config.speeds))))

    def act(self, obs: Any, info: dict) -> int:
        env = self.env
        if env is None:
            raise RuntimeError("call reset(env, obs, info) first")
        if confident_look(env, info, self.threshold, self.pass_m):
            return env.declare_action
        if not self._plan:
            if self._last is not None:
                self.observe(info)
            d, f, length = self._choose()
            route = _Route()
            route.add(d, length, f)
            at = env.position
            while (m := route.next_move(env, at)) is not None:  # the leg's steps, planned ahead
                self._plan.append(m)
                at = at + env.config.speeds[m[1]] * heading_vector(env.heading(m[0]))
            if not self._plan:
                return env.declare_action
            if (d, f) != self._last:
                self._line += 1
                self._last = (d, f)
        return env.encode_action(*self._plan.pop(0))
