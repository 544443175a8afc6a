"""Survey windows for ``train-classifier`` (``classifier.survey_sites`` > 0; docs/design.md section 6).

The agents' perceptor classifies the RoI of a survey window (the last W traces of a line at
any heading, :mod:`pipelines.survey.views`), not of a whole simulated B-scan. With
``survey_sites`` = N the stage lays out N survey sites over the training scenes and cuts, on
``survey_lines`` lines per site from edge to edge through the central square where the pipes
lie (:func:`~pipelines.survey.views.crossing_lines`), the full W-trace windows at half-window
strides: the windows that show the hyperbola, as a raster's lines do. Their RoI crops,
labelled with the site's material, join the B-scan crops the network trains on.

The val and test sites (the agents' own layouts: ``survey.n_test_sites``,
``survey.site_seed + 1``) give the windows an agent meets: ``survey_lines`` lines per site
from a random start as an episode's first line (:func:`~pipelines.survey.views.random_lines`),
windows every ``survey_stride`` traces from ``survey.min_line_traces`` on. The val windows
select the epoch and fit the temperature the perceptor reads; every split's windows are
scored in ``metrics.json``'s ``survey_windows``: window accuracy, and per site whether some
window would win a declaration (the oracle) and whether the window with the best r_i x
confidence does (the raster's rule).

Why these windows: docs/experiments.md, "2026-12-21".
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from pipelines.config import PipelineConfig
from pipelines.roi.detector import RoiDetectorConfig

from pipelines.classifier.metrics import metal_vs_nonmetal

__all__ = ["SPLITS", "window_config", "build_window_sets", "window_metrics"]

SPLITS: tuple[str, ...] = ("train", "val", "test")


def window_config(cfg: PipelineConfig) -> dict:
    """The fields that shape the windows, for the stage's identity (its manifest config)."""
    s, c = cfg.survey, cfg.classifier
    return {"survey_sites": c.survey_sites, "survey_lines": c.survey_lines, "survey_stride": c.survey_stride,
            "area": s.area, "central": s.central, "n_directions": s.n_directions,
            "trace_spacing": s.trace_spacing, "max_line_traces": s.max_line_traces,
            "min_line_traces": s.min_line_traces, "start_margin": s.start_margin, "site_seed": s.site_seed,
            "n_test_sites": s.n_test_sites, "detect_threshold": s.detect_threshold}


def _split_windows(job: tuple):
    """The windows of the sites ``i`` with i % n_workers == worker of one split (a
    :class:`WindowSet`, its ``site`` the index among all the split's sites) and the site count."""
    from pipelines.classifier.crops import CropSpec
    from pipelines.survey.sites import stage_sites
    from pipelines.survey.views import WindowSet, crossing_lines, random_lines, site_windows

    dataset, cfg, split, detector, a, b, classes, worker, n_workers = job
    s, c = cfg.survey, cfg.classifier
    spec = CropSpec.from_config(c)
    sites = stage_sites(s, dataset, split, c.survey_sites if split == "train" else None)
    parts = []
    w = s.max_line_traces
    for i in range(worker, len(sites), n_workers):
        site = sites[i]
        rng = np.random.default_rng([c.seed, SPLITS.index(split), i])
        if split == "train":
            lines = crossing_lines(rng, site.area, c.survey_lines, s.n_directions, site.n_frequencies, s.central)
            stride, first = max(1, w // 2), w
        else:
            lines = random_lines(rng, site.area, c.survey_lines, s.n_directions, site.n_frequencies, s.start_margin)
            stride, first = c.survey_stride, s.min_line_traces
        parts.append(site_windows(site, lines, detector, detector, classes, window=w, stride=stride,
                                  min_traces=first, spacing=s.trace_spacing, a=a, b=b,
                                  detect_threshold=s.detect_threshold, site_index=i, crop_spec=spec))
    return WindowSet.concat(parts, spec.shape()), len(sites)


def build_window_sets(dataset, cfg: PipelineConfig, detector: RoiDetectorConfig, a: float, b: float,
                      classes, say: Callable[[str], None] = lambda m: None, workers: int = 1) -> dict:
    """split -> :class:`~pipelines.survey.views.WindowSet` of the train, val and test sites
    (module doc; a split without scenes gives an empty set), windows in site order. Each site's
    lines are drawn from its own seed (the classifier's seed, the split, the site index), so
    ``workers`` (processes sharing the sites) does not change the result. ``dataset``: a
    :class:`pipelines.generate.dataset.Dataset`."""
    from pipelines.classifier.crops import CropSpec
    from pipelines.survey.views import WindowSet

    shape = CropSpec.from_config(cfg.classifier).shape()
    splits = [s for s in SPLITS if dataset.count(s) > 0]
    jobs = [(dataset, cfg, split, detector, a, b, tuple(classes), w, max(1, workers))
            for split in splits for w in range(max(1, workers))]
    t = time.perf_counter()
    if workers <= 1:
        results = [_split_windows(j) for j in jobs]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            results = list(pool.map(_split_windows, jobs))
    out = {split: WindowSet.concat([], shape) for split in SPLITS}
    for split in splits:
        mine = [r for j, r in zip(jobs, results) if j[2] == split]
        merged = WindowSet.concat([ws for ws, _ in mine], shape)
        out[split] = merged.take(np.argsort(merged.site, kind="stable"))
        say(f"survey windows ({split}): {mine[0][1]} sites, {merged.windows} windows, {len(merged)} with an RoI")
    say(f"survey windows cut in {time.perf_counter() - t:.1f} s ({max(1, workers)} process(es))")
    return out


def window_metrics(probs: np.ndarray, windows, detect_threshold: float) -> dict:
    """Scores of class probabilities ``probs`` (M, K) on a :class:`WindowSet` (module doc):
    n, windows, accuracy, metal_vs_nonmetal_accuracy, accuracy_on_apex (windows whose RoI
    holds the apex), sites (those with a window with an RoI), oracle and rule (shares of them)."""
    if not len(windows):
        return {"n": 0, "windows": int(windows.windows)}
    pred = probs.argmax(1)
    right = pred == windows.labels
    win = right & (probs.max(1) >= detect_threshold) & windows.apex_in
    score = windows.r_i * probs.max(1)
    oracle, rule = [], []
    for s in np.unique(windows.site):
        idx = np.flatnonzero(windows.site == s)
        oracle.append(bool(win[idx].any()))
        rule.append(bool(win[idx[int(np.argmax(score[idx]))]]))
    on_apex = right[windows.apex_in]
    return {"n": int(len(windows)), "windows": int(windows.windows),
            "accuracy": float(right.mean()),
            "metal_vs_nonmetal_accuracy": float(metal_vs_nonmetal(pred, windows.labels).mean()),
            "accuracy_on_apex": float(on_apex.mean()) if on_apex.size else None,
            "sites": len(oracle), "oracle": float(np.mean(oracle)), "rule": float(np.mean(rule))}
