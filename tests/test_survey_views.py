"""Survey windows cut from a site's banks (pipelines.survey.views) against the env's own lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.roi.detector import RoiDetectorConfig
from pipelines.survey import Perception, SurveyConfig, SurveyEnv, synthetic_site
from pipelines.survey.perception import CLASSES
from pipelines.survey.views import SurveyLine, WindowSet, line_points, random_lines, site_windows, window_ends


def _site(material="pvc"):
    # a pipe along y through x = 1.4: a line heading east crosses it at right angles
    return synthetic_site(material=material, axis_point=(1.4, 1.6), axis_angle=math.pi / 2)


def test_line_points_are_the_env_traces_of_a_straight_line():
    site = _site()
    env = SurveyEnv(sites=[site], config=SurveyConfig(max_line_traces=10_000, max_traces=10_000, max_steps=500),
                    perception=Perception.untrained())
    env.reset(seed=0, options={"site": 0, "position": (0.3, 0.7), "freq": 2})
    fast = int(np.argmax(env.config.speeds))
    while True:
        *_, truncated, _ = env.step(env.encode_action(1, fast, 2))  # heading 45 degrees
        if truncated:
            break
    pts = line_points(site, SurveyLine((0.3, 0.7), math.pi / 4, 2), site.spacing)
    assert pts.shape == env.line_points().shape
    np.testing.assert_allclose(pts, env.line_points(), atol=1e-9)
    # the last point is on the area's edge (y = 3 first, from y = 0.7 at 45 degrees) within one spacing
    assert 3.0 - site.spacing / math.sqrt(2) - 1e-9 <= pts[-1, 1] <= 3.0 + 1e-9


def test_window_ends_and_their_errors():
    assert window_ends(3, 4, 16) == []
    assert window_ends(4, 4, 16) == [4]
    assert window_ends(40, 4, 16) == [4, 20, 36, 40]
    with pytest.raises(ValueError, match="stride"):
        window_ends(40, 4, 0)
    with pytest.raises(ValueError, match="outside the area"):
        line_points(_site(), SurveyLine((3.5, 1.0), 0.0, 0), 0.02)
    with pytest.raises(ValueError, match="'pvc' is not one of the classes metal, concrete"):
        site_windows(_site("pvc"), [SurveyLine((0.8, 1.0), 0.0, 0)], RoiDetectorConfig(), RoiDetectorConfig(),
                     ("metal", "concrete"))


def test_random_lines_cover_headings_and_frequencies_inside_the_margin():
    lines = random_lines(np.random.default_rng(0), 3.0, 400, 8, 3, margin=0.1)
    starts = np.array([ln.start for ln in lines])
    assert starts.min() >= 0.3 and starts.max() <= 2.7
    headings = {round(ln.heading / (math.pi / 4)) for ln in lines}
    assert headings == set(range(8))
    assert {ln.freq for ln in lines} == {0, 1, 2}


def test_site_windows_find_the_crossing_and_label_it():
    site = _site("concrete")
    det = RoiDetectorConfig()
    crossing = SurveyLine((0.8, 1.0), 0.0, 1)  # east, across the pipe at x = 1.4
    along = SurveyLine((2.5, 0.3), math.pi / 2, 1)  # north, parallel to the pipe 1.1 m away: one trace repeated
    ws = site_windows(site, [crossing, along], det, det, CLASSES, window=64, stride=16, min_traces=4)
    n_cross = len(window_ends(len(line_points(site, crossing, site.spacing)), 4, 16))
    n_along = len(window_ends(len(line_points(site, along, site.spacing)), 4, 16))
    assert ws.windows == n_cross + n_along
    assert 0 < len(ws) <= ws.windows
    assert ws.crops.shape == (len(ws), 64, 64) and ws.crops.dtype == np.float32
    assert np.all((ws.crops >= 0) & (ws.crops <= 1))
    assert set(ws.labels) == {CLASSES.index("concrete")}
    assert 0 < ws.crossed.sum() <= n_cross, "only windows of the crossing line cross the axis"
    assert ws.apex_in.any(), "some window over the crossing holds the apex"
    assert not np.any(ws.apex_in & ~ws.crossed), "an RoI holds the apex only on a window that crosses"
    assert np.all(ws.traces <= 64) and np.all(ws.traces >= 4)
    # a window cut here is the perceptor's crop of the same traces
    per = Perception(det, classifier=lambda crop: np.array([1.0, 0.0, 0.0]))
    pts = line_points(site, crossing, site.spacing)
    from pipelines.classifier.data import classifier_input
    from pipelines.survey.sites import traces_at

    win = traces_at(site, pts, 1)[max(0, len(pts) - 64):]
    p = per.perceive(win, site.dt)
    crop = classifier_input(win, site.dt, det, p.box)[0]
    assert any(np.array_equal(crop, c) for c in ws.crops)


def test_window_sets_concatenate():
    site = _site()
    det = RoiDetectorConfig()
    a = site_windows(site, [SurveyLine((0.8, 1.0), 0.0, 0)], det, det, CLASSES, site_index=0)
    b = site_windows(site, [SurveyLine((0.8, 2.0), 0.0, 2)], det, det, CLASSES, site_index=1)
    both = WindowSet.concat([a, b])
    assert len(both) == len(a) + len(b) and both.windows == a.windows + b.windows
    assert list(both.site) == [0] * len(a) + [1] * len(b)
    assert len(WindowSet.concat([])) == 0


def test_crossing_lines_run_edge_to_edge_through_the_central_square():
    from pipelines.survey.views import crossing_lines

    site = _site()
    rng = np.random.default_rng(1)
    lines = crossing_lines(rng, 3.0, 200, 8, 3, central=0.5)
    assert {ln.freq for ln in lines} == {0, 1, 2}
    for ln in lines:
        pts = line_points(site, ln, 0.02)
        on_edge = lambda p: min(p[0], p[1], 3.0 - p[0], 3.0 - p[1]) < 0.02 + 1e-9  # noqa: E731
        assert on_edge(pts[0]) and on_edge(pts[-1])
        # the line passes within one spacing of the central square [0.75, 2.25]^2
        inside = np.all((pts >= 0.75 - 0.02) & (pts <= 2.25 + 0.02), axis=1)
        assert inside.any()
    # the pipe along y through x = 1.4 lies in the central square: every line not parallel to it crosses it
    from pipelines.survey.judge import window_apex

    crossed = [window_apex(site, line_points(site, ln, 0.02), ln.freq)[0] for ln in lines]
    parallel = [abs(math.cos(ln.heading)) < 1e-9 for ln in lines]
    assert all(c for c, p in zip(crossed, parallel) if not p)
