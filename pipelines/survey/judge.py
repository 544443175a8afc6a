"""The success test of a declaration (docs/design.md sections 7 and 12), one for every method.

A window's true apex is its trace nearest the pipe crossing (least perpendicular distance to
the axis) at the site's ground-truth apex sample of the window's frequency; a window whose
traces do not cross the axis (the distance keeps its sign, or stays constant along the pipe)
has none. A declaration succeeds when its RoI holds that apex and its material is right with
a top probability of at least ``detect_threshold``:

- :func:`judge_window`: the paper's test, on one window's RoI and class probabilities;
- :func:`judge_belief`: on an episode's :class:`~pipelines.survey.belief.Belief`: the RoI of
  its declared view (on that view's own window) and the fused posterior's material.

``metal_only``: the material is right when metal vs non-metal is (the physics separates a
metal pipe from PVC and concrete, while PVC, eps 4.0, and concrete, 4.94, reflect alike).
"""

from __future__ import annotations

import numpy as np

from pipelines.roi.metrics import apex_hit

from .belief import Belief
from .sites import Site, perpendicular_distance

__all__ = ["window_apex", "judge_window", "judge_belief"]

_EPS = 1e-9


def window_apex(site: Site, points: np.ndarray, freq: int) -> tuple[bool, int | None, float]:
    """(the window of trace positions ``points`` (n, 2) metres crosses the pipe axis, its apex
    trace index or None, the apex sample of configuration ``freq``)."""
    apex_sample = float(site.apex_samples[freq])
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return False, None, apex_sample
    d = perpendicular_distance(pts, site.axis_point, site.axis_angle)
    crossed = bool(d.min() <= 0.0 <= d.max() and d.max() - d.min() > _EPS)
    return crossed, (int(np.argmin(np.abs(d))) if crossed else None), apex_sample


def judge_window(site: Site, points: np.ndarray, freq: int, box, material: str | None, confidence: float,
                 detect_threshold: float, metal_only: bool = False) -> bool:
    """Whether RoI ``box`` (trace0, sample0, trace1, sample1) on the window ``points`` of
    configuration ``freq``, declared as ``material`` with top probability ``confidence``, is a
    success (module doc)."""
    if box is None or material is None or confidence < detect_threshold:
        return False
    crossed, apex_trace, apex_sample = window_apex(site, points, freq)
    right = (material == "metal") == (site.material == "metal") if metal_only else material == site.material
    return bool(crossed and right and apex_hit(box, apex_trace, apex_sample))


def judge_belief(site: Site, belief: Belief, classes, detect_threshold: float, metal_only: bool = False) -> bool:
    """Whether declaring ``belief`` is a success (module doc); False without views."""
    view = belief.declared_view
    if view is None:
        return False
    return judge_window(site, view.points, view.freq, view.box, classes[belief.material_index], belief.confidence,
                        detect_threshold, metal_only)
