"""Evidence over an episode: the perceptor's belief about the pipe (docs/design.md section 12).

An operator who is unsure looks again, across the pipe on another line or at another
frequency, and combines what each look showed. :class:`Belief` is that record: one
:class:`View` per survey line (the line's best window by the score r_i x confidence, the RoI
reward times the top class probability: the raster's offline choice,
:class:`pipelines.agents.baselines.RasterSurvey`), and from the views

- the material posterior over the fused views: log p(m | views) = (V_eff / V) sum_i log p_i(m)
  + const, renormalised, with p_i the calibrated (temperature-scaled) class probabilities of
  view i and V_eff = 1 + tau (V - 1) the independence correction: tau 1 treats the V views as
  independent, 0 counts them as one (:func:`pipelines.classifier.calibration.fit_tempering`
  fits tau on the val split's scenes, each seen at several frequencies). The fused views are
  those scoring at least ``gate`` times the best view's score: 0 fuses every line, 1 only the
  best one (so the declared RoI and material come from one window); a line that never crossed
  the pipe shows clutter, whose r_i is low, and its class probabilities are noise about the
  pipe;
- the apex positions: each view's RoI centre trace mapped to its ground point (x, y), so
  crossings of the same pipe from several lines agree on where it lies;
- the declaration: the RoI of the best-scoring view and the posterior's material.

Pure functions and a small immutable record; the survey env keeps one per episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from pipelines.classifier.calibration import fuse_log_probabilities

__all__ = ["View", "Belief", "normalised_entropy"]

_TINY = 1e-12


def normalised_entropy(p: np.ndarray) -> float:
    """Shannon entropy of ``p`` (K,) divided by log K: 0 for certainty, 1 for uniform."""
    p = np.clip(np.asarray(p, dtype=np.float64), _TINY, 1.0)
    return float(-(p * np.log(p)).sum() / np.log(len(p)))


@dataclass(frozen=True, eq=False)
class View:
    """One survey line's evidence.

    line: the line's index in the episode. freq: its configuration index.
    box: the RoI (trace0, sample0, trace1, sample1) on ``points``' traces, exclusive ends.
    points: float (n, 2) ground points (metres) of the window's traces.
    log_probs: float (K,) class log-probabilities of the RoI crop (calibrated or raw, as the
    perceptor gives them).
    r_i: the RoI reward of the window.
    """

    line: int
    freq: int
    box: tuple[int, int, int, int]
    points: np.ndarray
    log_probs: np.ndarray
    r_i: float

    @property
    def score(self) -> float:
        """r_i x the top class probability: how the belief ranks windows (module doc)."""
        return float(self.r_i * np.exp(np.max(self.log_probs)))

    @property
    def apex_point(self) -> np.ndarray:
        """Ground point (2,) of the RoI's centre trace (metres)."""
        centre = int(round(0.5 * (self.box[0] + self.box[2] - 1)))
        return self.points[int(np.clip(centre, 0, len(self.points) - 1))].copy()


@dataclass(frozen=True)
class Belief:
    """The views of an episode (one per line) and what follows from them (module doc).

    n_classes: K. tempering: tau in [0, 1]. gate: in [0, 1], the fused views' least score as
    a fraction of the best view's. views: one per line.
    """

    n_classes: int
    tempering: float = 1.0
    views: tuple[View, ...] = field(default_factory=tuple)
    gate: float = 0.0

    def __post_init__(self):
        if not 0 <= self.gate <= 1:
            raise ValueError(f"belief gate must lie in [0, 1] (got {self.gate})")

    def with_view(self, view: View) -> "Belief":
        """The belief with ``view`` in place of its line's view when it scores higher (or
        when the line had none)."""
        old = next((v for v in self.views if v.line == view.line), None)
        if old is not None and old.score >= view.score:
            return self
        rest = tuple(v for v in self.views if v.line != view.line)
        return Belief(self.n_classes, self.tempering, rest + (view,), self.gate)

    @property
    def n_views(self) -> int:
        return len(self.views)

    @property
    def n_fused(self) -> int:
        """How many views the posterior fuses (:attr:`fused_views`)."""
        return len(self.fused_views)

    @cached_property
    def fused_views(self) -> tuple[View, ...]:
        """The views the posterior fuses: score >= gate * the best view's score."""
        if not self.views:
            return ()
        least = self.gate * max(v.score for v in self.views)
        return tuple(v for v in self.views if v.score >= least)

    @cached_property
    def posterior(self) -> np.ndarray:
        """The fused material posterior (K,), computed once per belief (the env reads it
        several times a step)."""
        views = self.fused_views
        lp = np.array([v.log_probs for v in views]).reshape(len(views), self.n_classes)
        return fuse_log_probabilities(lp, self.tempering)

    @property
    def material_index(self) -> int | None:
        return int(np.argmax(self.posterior)) if self.views else None

    @property
    def confidence(self) -> float:
        """The posterior's top probability (0 without views)."""
        return float(np.max(self.posterior)) if self.views else 0.0

    @property
    def entropy(self) -> float:
        """:func:`normalised_entropy` of the posterior (1 without views)."""
        return normalised_entropy(self.posterior)

    @property
    def declared_view(self) -> View | None:
        """The view whose RoI a declaration reports: the best score."""
        return max(self.views, key=lambda v: v.score) if self.views else None
