"""The ``acgpr build-roi`` stage: calibration (grid search + reward fit), artefacts, caching, errors."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cli import run_cli
from conftest import copy_smoke_run

from pipelines.artefacts import ArtefactError
from pipelines.roi import RoiDetectorConfig, apex_hit, box_iou, detect_roi, synthetic_hyperbola
from pipelines.roi.calibrate import (CalibrationSample, calibrate, detector_config_from_dict, detector_config_to_dict,
                                     detector_grid, evaluate_grid, fit_reward_weights, parse_gain, select_samples,
                                     truth_box)
from pipelines.stages.build_roi import load_roi_detector
from pipelines.layout import METRICS, ROI_BARS_PNG, ROI_FIG5, ROI_JSON




def synthetic_samples(n: int = 14, n_traces: int = 24, n_samples: int = 128) -> list[CalibrationSample]:
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        x0 = float(rng.uniform(6, n_traces - 6))
        t0 = float(rng.uniform(25, 70))
        b, box = synthetic_hyperbola(n_traces, n_samples, apex_trace=x0, apex_sample=t0,
                                     curvature=float(rng.uniform(0.05, 0.5)), noise=float(rng.uniform(0.05, 0.4)),
                                     direct_wave=3.0, seed=i)
        out.append(CalibrationSample(b, 1e-10, box, x0, t0))
    return out


# --- calibration (pure functions) ---------------------------------------------------------------

def test_grid_evaluation_matches_the_detector_and_does_not_depend_on_workers():
    samples = synthetic_samples(5) + [CalibrationSample(np.zeros((24, 128)), 1e-10, (0, 0, 4, 4), 1.0, 1.0)]
    points = detector_grid((1.0, 3.0), (5, 9), (3,), ("none", "power:0.5", "exp:20"), 128e-10)
    scores = evaluate_grid(samples, points)
    for i, s in enumerate(samples):
        for k, p in enumerate(points):
            r = detect_roi(s.bscan, s.dt, p.config)
            expect = [box_iou(r.box, s.box), float(apex_hit(r.box, s.apex_trace, s.apex_sample)), float(r.detected)]
            np.testing.assert_allclose(scores[i, k, :3], expect)
            if r.detected:
                assert scores[i, k, 3] == pytest.approx(r.delta_time * r.delta_trace)
    assert np.array_equal(evaluate_grid(samples * 3, points, workers=2), np.concatenate([scores] * 3))


def test_calibration_picks_a_config_at_least_as_good_as_the_default():
    samples = synthetic_samples()
    d = RoiDetectorConfig()
    cal = calibrate(samples, (0.5, d.alpha, 3.0), (5, d.smooth_samples, 15), (3, d.smooth_traces), ("none", "power"))
    best = cal.table[cal.best_index]
    assert best["mean_iou"] == max(row["mean_iou"] for row in cal.table)
    assert best["mean_iou"] >= cal.default["mean_iou"] - 1e-12
    # the default detector is one grid point: its score is the same there
    same = [r for r in cal.table if (r["alpha"], r["smooth_samples"], r["smooth_traces"], r["gain"])
            == (d.alpha, d.smooth_samples, d.smooth_traces, "none")]
    assert same[0]["mean_iou"] == pytest.approx(cal.default["mean_iou"])
    assert cal.detector.a >= 0 and cal.detector.b >= 0 and cal.detector.a + cal.detector.b > 0
    # the calibrated config reproduces its table score through the public detector
    iou = np.mean([box_iou(detect_roi(s.bscan, s.dt, cal.detector).box, s.box) for s in samples])
    assert iou == pytest.approx(best["mean_iou"])


def test_reward_fit_is_non_negative_least_squares_of_iou():
    rng = np.random.default_rng(0)
    x1, x2 = rng.uniform(0, 2, 200), rng.uniform(0, 0.3, 200)
    fit = fit_reward_weights(x1, x2, 0.2 * x1 + 1.5 * x2)
    assert fit["a"] == pytest.approx(0.2) and fit["b"] == pytest.approx(1.5) and not fit["fallback"]
    assert fit["r2"] == pytest.approx(1.0)
    fit = fit_reward_weights(x1, x2, -(0.2 * x1 + x2))          # both terms anti-correlated: clipped at 0
    assert fit["fallback"] and (fit["a"], fit["b"]) == (1.0, 1.0)
    fit = fit_reward_weights(x1, x2, 0.3 * x1 - 0.1 * x2)      # one term negative: only the other is kept
    assert fit["b"] == 0.0 and fit["a"] > 0


def test_small_helpers():
    assert truth_box([2, 9, 30, 70]) == (2, 30, 10, 71)        # inclusive (t0, t1, s0, s1) -> exclusive box
    picked = select_samples(range(1000), 10, seed=3)
    assert picked == select_samples(range(1000), 10, seed=3) and len(picked) == 10 and picked == sorted(picked)
    assert select_samples(range(5), 10, seed=3) == list(range(5)) == select_samples(range(5), 0, seed=1)
    assert parse_gain("exp:20", 2.0)["gain_rate"] == pytest.approx(math.log(10) / 2.0)
    assert parse_gain("power", 1.0)["gain_power"] == 1.0
    with pytest.raises(ValueError, match="unknown gain"):
        parse_gain("agc", 1.0)
    cfg = replace(RoiDetectorConfig(), alpha=0.5, a=0.3)
    assert detector_config_from_dict(json.loads(json.dumps(detector_config_to_dict(cfg)))) == cfg
    bad = detector_config_to_dict(cfg)
    bad["alpha"] = "two"
    with pytest.raises(ValueError, match="alpha"):
        detector_config_from_dict(bad)


# --- the stage through the real entry point ------------------------------------------------------

@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    return copy_smoke_run(tmp_path_factory.mktemp("roi"))


def test_build_roi_writes_artefacts_and_is_cached(smoke_run):
    small_grid = ("--set", "roi.alphas=1,2", "--set", "roi.gains=none,power:2")  # keeps the test short
    args = ("build-roi", "--preset", "smoke", "--run", "s", "--data-dir", str(smoke_run), "--no-progress", *small_grid)
    r = run_cli(*args)
    assert r.returncode == 0, r.stderr
    roi_dir = smoke_run / "s" / "roi"
    for name in (ROI_JSON, METRICS, ROI_FIG5, ROI_BARS_PNG, "manifest.json"):
        assert (roi_dir / name).is_file(), name
    for name in (ROI_FIG5, ROI_BARS_PNG):
        assert (roi_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    metrics = json.loads((roi_dir / METRICS).read_text())
    assert metrics["split"] == "val" and "no test split" in metrics["split_note"]   # smoke has no test split
    o = metrics["overall"]
    assert o["n"] > 0
    for key in ("hit_rate", "mean_iou", "no_roi_rate", "mean_reward"):
        assert math.isfinite(o[key]) and 0 <= o[key] <= (1 if key != "mean_reward" else 10), key
    for group in ("per_medium", "per_material", "per_frequency", "per_medium_material"):
        assert metrics[group] and all(v["n"] > 0 for v in metrics[group].values())
    assert sum(v["n"] for v in metrics["per_medium_material"].values()) == o["n"]
    roi = json.loads((roi_dir / ROI_JSON).read_text())
    manifest = json.loads((roi_dir / "manifest.json").read_text())
    dataset_sha = manifest["inputs"]["scenes/manifest.json"]
    cfg, a, b = load_roi_detector(smoke_run / "s", dataset_sha256=dataset_sha)
    assert (a, b) == (roi["a"], roi["b"]) and cfg.alpha == roi["detector"]["alpha"]
    assert roi["calibration"]["best"]["mean_iou"] >= roi["calibration"]["default_detector"]["mean_iou"]
    assert len(roi["calibration"]["table"]) == 2 * 2 * 2 * 2   # alphas x default windows (2 x 2) x gains
    assert roi["calibration"]["best"]["gain"] in ("none", "power:2")
    ref = roi["calibration"]["refinement"]   # step 1b: "none" + 3 x 3 x 2 x 3 x 3 energy refinements
    assert ref["n_points"] == len(ref["table"]) == 1 + 3 * 3 * 2 * 3 * 3
    assert roi["calibration"]["best"]["mean_iou"] >= ref["none"]["mean_iou"]
    assert cfg.refine == roi["calibration"]["best"]["refine"]
    stamp = (roi_dir / ROI_JSON).stat().st_mtime_ns
    again = run_cli(*args)
    assert again.returncode == 0 and "nothing to do" in again.stderr and "(cached)" in again.stdout
    assert (roi_dir / ROI_JSON).stat().st_mtime_ns == stamp
    with pytest.raises(ArtefactError, match="another dataset"):
        load_roi_detector(smoke_run / "s", dataset_sha256="0" * 64)


def test_load_roi_detector_errors(smoke_run, tmp_path):
    with pytest.raises(ArtefactError, match="acgpr build-roi"):
        load_roi_detector(tmp_path / "nothing")
    src = smoke_run / "s" / "roi"
    if not (src / ROI_JSON).exists():
        pytest.skip("needs the build-roi run of the previous test")
    roi_dir = tmp_path / "r" / "roi"
    roi_dir.mkdir(parents=True)
    text = (src / ROI_JSON).read_text()
    (roi_dir / ROI_JSON).write_text(text[: len(text) // 2])                    # truncated
    with pytest.raises(ArtefactError, match="not a readable roi.json"):
        load_roi_detector(tmp_path / "r")
    data = json.loads(text)
    del data["detector"]["alpha"]
    (roi_dir / ROI_JSON).write_text(json.dumps(data))                           # a field missing
    with pytest.raises(ArtefactError, match="missing field"):
        load_roi_detector(tmp_path / "r")
    (roi_dir / ROI_JSON).write_text(json.dumps({**json.loads(text), "format_version": 99}))
    with pytest.raises(ArtefactError, match="format version"):
        load_roi_detector(tmp_path / "r")
    (roi_dir / ROI_JSON).write_text(text.replace('"a":', '"a": 7.5, "a_old":', 1))
    (roi_dir / "manifest.json").write_text((src / "manifest.json").read_text())
    with pytest.raises(ArtefactError, match="does not match the build-roi manifest"):  # edited after the stage
        load_roi_detector(tmp_path / "r")


def test_build_roi_user_errors(smoke_run, tmp_path):
    r = run_cli("build-roi", "--preset", "smoke", "--run", "absent", "--data-dir", str(tmp_path), "--no-progress")
    assert r.returncode == 2 and "acgpr generate --run absent" in r.stderr and "Traceback" not in r.stderr
    sets = ("--set", "generate.split=1,0,0", "--set", "generate.scenes_per_material=1")
    r = run_cli("generate", "--preset", "smoke", "--data-dir", str(tmp_path), "--run", "e", "--no-progress", *sets)
    assert r.returncode == 0, r.stderr
    # the dataset's generate config comes from its manifest: no repeated --set generate.*
    r = run_cli("build-roi", "--preset", "smoke", "--run", "e", "--data-dir", str(tmp_path), "--no-progress")
    assert r.returncode == 2 and "test and val splits are empty" in r.stderr and "Traceback" not in r.stderr


def test_later_stages_take_the_generate_config_from_the_manifest(smoke_run):
    from pipelines.config import preset
    from pipelines.generate.dataset import with_dataset_config

    quick = preset("quick")
    cfg = with_dataset_config(quick, smoke_run / "s")
    assert cfg.generate == preset("smoke").generate and cfg.roi == quick.roi
    assert with_dataset_config(quick, smoke_run / "absent") is quick


# --- the box refinement search (step 1b) ----------------------------------------------------------

def test_refinement_scores_match_the_detector_and_the_best_one_is_kept():
    from pipelines.roi.calibrate import evaluate_refinements, refine_grid

    samples = synthetic_samples(6)
    base = RoiDetectorConfig(alpha=1.0)
    points = refine_grid(base, ("none", "energy"), mute=(0.5, 1.0), onset=(0.3,), before=(1.0,), after=(2.0, 3.0),
                         lateral=(0.0, 0.05))
    assert len(points) == 1 + 2 * 2 * 2 and points[0][0] == {"refine": "none"}
    scores = evaluate_refinements(samples, points)
    for i, s in enumerate(samples):
        for k, (_, cfg) in enumerate(points):
            r = detect_roi(s.bscan, s.dt, cfg)
            np.testing.assert_allclose(scores[i, k, :3], [box_iou(r.box, s.box),
                                                          float(apex_hit(r.box, s.apex_trace, s.apex_sample)),
                                                          float(r.detected)])
    refine = {"kinds": ("none", "energy"), "mute": (0.5, 1.0), "onset": (0.3,), "before": (1.0,),
              "after": (2.0, 3.0), "lateral": (0.0, 0.05)}
    cal = calibrate(samples, (1.0,), (9,), (5,), ("none",), refine=refine)
    ious = [row["mean_iou"] for row in cal.refinement["table"]]
    assert cal.best["mean_iou"] == pytest.approx(max(ious))
    assert cal.detector.refine == cal.point["refine"]
    with pytest.raises(ValueError, match="roi.refine"):
        refine_grid(base, ("fancy",))


def test_detector_files_without_the_refine_fields_load_as_the_papers_box():
    d = detector_config_to_dict(replace(RoiDetectorConfig(), alpha=0.5))
    for name in [k for k in d if k.startswith("refine")]:
        del d[name]
    cfg = detector_config_from_dict(d)
    assert cfg.refine == "none" and cfg.alpha == 0.5
    bad = detector_config_to_dict(RoiDetectorConfig())
    bad["refine"] = "magic"
    with pytest.raises(ValueError, match="refine"):
        detector_config_from_dict(bad)
