"""Survey windows of a site, cut the way a survey platform sees them (docs/design.md sections 6 and 7).

The classifier is trained on crops of whole simulated B-scans, but a survey platform classifies
the RoI of its current *window*: the last W traces of a straight line at any heading over the
site, stretched by 1 / sin(phi) where the line crosses the pipe at angle phi, often cut off
before or after the apex, and at first holding only a few traces. :func:`site_windows` cuts those
windows directly from a site's trace banks, with the environment's own geometry (a line starts at
a point, runs to the area's edge, records a trace every ``spacing`` metres,
:func:`pipelines.survey.sites.traces_at`), without stepping an environment, so that
``train-classifier`` can train, select and calibrate on the windows its perceptor will meet
(``classifier.survey_sites``).

A line is a :class:`SurveyLine` (start point, heading, configuration); :func:`random_lines`
draws them as an episode's first line is drawn (start uniform in the area minus a margin,
heading one of the env's ``n_directions``, any configuration). On a line of n traces, the
windows end after ``min_traces``, ``min_traces + stride``, ... traces and after the last one;
each holds the last W traces before its end (fewer at the line's start), as the platform's
window after a step does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipelines.roi.detector import RoiDetectorConfig, detect_roi, roi_reward

from .judge import judge_window, window_apex
from .sites import Site, heading_vector, room_along, traces_at

__all__ = ["SurveyLine", "WindowSet", "crossing_lines", "line_points", "random_lines", "site_windows", "window_ends"]

_EPS = 1e-9


@dataclass(frozen=True)
class SurveyLine:
    """A straight survey line: ``start`` (x, y) metres in the area, ``heading`` radians from +x
    counter-clockwise, ``freq`` the configuration (frequency index) it records with."""

    start: tuple[float, float]
    heading: float
    freq: int


@dataclass
class WindowSet:
    """The windows of one or more sites that have an RoI (the others are counted only).

    crops: float32 (M, 64, 64) (or (M, n_planes, 64, 64)), the classifier's input of each
    window's RoI (:func:`pipelines.classifier.data.classifier_input`). labels: int64 (M,), the site's
    material as an index into ``classes``. r_i: float64 (M,), the RoI reward. apex_in: bool
    (M,), whether the RoI holds the window's true apex (the success test with the right
    material). crossed: bool (M,), whether the window crosses the pipe axis. site: int64 (M,),
    the site's index in the list it came from; scene: int64 (M,), the site's scene id. freq:
    int64 (M,). traces: int64 (M,), the window's trace count. windows: how many windows were
    cut (with or without an RoI).
    """

    crops: np.ndarray
    labels: np.ndarray
    r_i: np.ndarray
    apex_in: np.ndarray
    crossed: np.ndarray
    site: np.ndarray
    scene: np.ndarray
    freq: np.ndarray
    traces: np.ndarray
    windows: int

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def take(self, index: np.ndarray) -> "WindowSet":
        """The windows at ``index`` (same ``windows`` count)."""
        return WindowSet(self.crops[index], self.labels[index], self.r_i[index], self.apex_in[index],
                         self.crossed[index], self.site[index], self.scene[index], self.freq[index],
                         self.traces[index], self.windows)

    @staticmethod
    def concat(parts: list["WindowSet"], crop_shape: tuple[int, ...] = (64, 64)) -> "WindowSet":
        """The windows of ``parts`` in order; no parts: an empty set of ``crop_shape`` crops."""
        if not parts:
            z = lambda dtype: np.zeros(0, dtype)  # noqa: E731
            return WindowSet(np.zeros((0, *crop_shape), np.float32), z(np.int64), z(np.float64), z(bool), z(bool),
                             z(np.int64), z(np.int64), z(np.int64), z(np.int64), 0)
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
        return WindowSet(cat("crops"), cat("labels"), cat("r_i"), cat("apex_in"), cat("crossed"), cat("site"),
                         cat("scene"), cat("freq"), cat("traces"), sum(p.windows for p in parts))


def line_points(site: Site, line: SurveyLine, spacing: float) -> np.ndarray:
    """Ground points (n, 2) metres of the traces of ``line``: its start, then every ``spacing``
    metres along its heading while inside the area [0, A]^2 (the env's trace accounting)."""
    if not spacing > 0:
        raise ValueError(f"trace spacing must be positive (got {spacing})")
    start = np.asarray(line.start, dtype=np.float64)
    area = site.area
    if not np.all((start >= -_EPS) & (start <= area + _EPS)):
        raise ValueError(f"line start {tuple(start)} is outside the area [0, {area}]^2")
    room = room_along(np.clip(start, 0.0, area), line.heading, area)
    n = int(math.floor(room / spacing + _EPS)) + 1
    return start[None, :] + (spacing * np.arange(n))[:, None] * heading_vector(line.heading)[None, :]


def window_ends(n: int, min_traces: int, stride: int) -> list[int]:
    """Trace counts after which a window is cut on a line of ``n`` traces: ``min_traces``,
    ``min_traces + stride``, ... and ``n`` (none when n < min_traces)."""
    if min_traces < 1 or stride < 1:
        raise ValueError(f"min_traces and stride must be at least 1 (got {min_traces}, {stride})")
    if n < min_traces:
        return []
    return sorted(set(range(min_traces, n + 1, stride)) | {n})


def random_lines(rng: np.random.Generator, area: float, n_lines: int, n_directions: int, n_frequencies: int,
                 margin: float = 0.1) -> list[SurveyLine]:
    """``n_lines`` lines drawn as an episode's first line: start uniform in
    [margin A, (1 - margin) A]^2, heading 2 pi k / n_directions with k uniform, configuration
    uniform over ``n_frequencies``."""
    lo, hi = margin * area, (1.0 - margin) * area
    lines = []
    for _ in range(int(n_lines)):
        start = rng.uniform(lo, hi, size=2)
        k = int(rng.integers(n_directions))
        lines.append(SurveyLine((float(start[0]), float(start[1])), 2.0 * math.pi * k / n_directions,
                                int(rng.integers(n_frequencies))))
    return lines


def crossing_lines(rng: np.random.Generator, area: float, n_lines: int, n_directions: int, n_frequencies: int,
                   central: float = 0.5) -> list[SurveyLine]:
    """``n_lines`` lines from edge to edge of the area through a uniform random point of its
    central square of side ``central`` A (where the sites' pipe axes pass,
    :func:`~pipelines.survey.sites.make_sites`), heading 2 pi k / n_directions with k uniform,
    configuration uniform over ``n_frequencies``: lines that mostly cross the pipe, as a raster's do."""
    lo, hi = 0.5 * (1.0 - central) * area, 0.5 * (1.0 + central) * area
    lines = []
    for _ in range(int(n_lines)):
        p = rng.uniform(lo, hi, size=2)
        heading = 2.0 * math.pi * int(rng.integers(n_directions)) / n_directions
        start = np.clip(p - room_along(p, heading + math.pi, area) * heading_vector(heading), 0.0, area)
        lines.append(SurveyLine((float(start[0]), float(start[1])), heading, int(rng.integers(n_frequencies))))
    return lines


def site_windows(site: Site, lines: list[SurveyLine], detector: RoiDetectorConfig, crop_detector: RoiDetectorConfig,
                 classes, window: int = 64, stride: int = 16, min_traces: int = 4, spacing: float = 0.0,
                 a: float | None = None, b: float | None = None, detect_threshold: float = 0.5,
                 site_index: int = 0, crop_spec=None) -> WindowSet:
    """Every window (module doc) of ``lines`` over ``site``: the RoI detector (``detector``,
    r_i weights ``a``, ``b``; default the detector's) runs on each, and the windows with an
    RoI are kept with the classifier's crop (cut with ``crop_detector``'s preprocessing).

    window: W, the most traces on a window. spacing: metres between traces (0: the site's
    bank spacing, the env's default). detect_threshold: the success test's threshold, for
    ``apex_in`` (judged with confidence 1). classes: the class names (``labels`` index them).
    crop_spec: the classifier's :class:`~pipelines.classifier.crops.CropSpec` (planes and rows
    of the crops; default one "shape" plane, rows resized).
    """
    from pipelines.classifier.crops import CropSpec
    from pipelines.classifier.data import classifier_input

    crop_spec = crop_spec if crop_spec is not None else CropSpec()

    a = float(detector.a if a is None else a)
    b = float(detector.b if b is None else b)
    spacing = float(spacing) if spacing > 0 else site.spacing
    if site.material not in list(classes):
        raise ValueError(f"site {site.scene_id}: material {site.material!r} is not one of the classes "
                         f"{', '.join(classes)}")
    label = list(classes).index(site.material)
    crops, r_i, apex_in, crossed, freqs, traces = [], [], [], [], [], []
    n_windows = 0
    for line in lines:
        pts = line_points(site, line, spacing)
        bank = traces_at(site, pts, line.freq)
        for end in window_ends(len(pts), min_traces, stride):
            lo = max(0, end - window)
            win, wpts = bank[lo:end], pts[lo:end]
            n_windows += 1
            result = detect_roi(win, site.dt, detector)
            if result.box is None:
                continue
            box = tuple(int(v) for v in result.box)
            crops.append(classifier_input(win, site.dt, crop_detector, box, spec=crop_spec)[0])
            r_i.append(roi_reward(result, a=a, b=b))
            apex_in.append(judge_window(site, wpts, line.freq, box, site.material, 1.0, detect_threshold))
            crossed.append(window_apex(site, wpts, line.freq)[0])
            freqs.append(line.freq)
            traces.append(end - lo)
    m = len(crops)
    return WindowSet(np.stack(crops).astype(np.float32) if m else np.zeros((0, *crop_spec.shape()), np.float32),
                     np.full(m, label, np.int64), np.asarray(r_i, np.float64), np.asarray(apex_in, bool),
                     np.asarray(crossed, bool), np.full(m, site_index, np.int64),
                     np.full(m, int(site.scene_id), np.int64), np.asarray(freqs, np.int64),
                     np.asarray(traces, np.int64), n_windows)
