"""The ``train-classifier`` stage: training loop, crop dataset, CLI artefacts, skip, and its errors.

The smoke dataset has train and val scenes but no test split, so the stage evaluates on val
(and says so). The CLI runs here use a detector calibrated by ``acgpr build-roi`` on a one-point
grid (seconds); without a roi.json the stage names the command to run.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cli import run_cli
from conftest import copy_smoke_run
import torch

from pipelines.artefacts import ArtefactError, sha256_of
from pipelines.classifier.data import CLASSES, build_crops, classifier_input, truth_box
from pipelines.classifier.model import MaterialCNN
from pipelines.stages.train_classifier import load_classifier
from pipelines.classifier.train import augment_batch, train_classifier
from pipelines.config import ClassifierConfig
from pipelines.generate.dataset import Dataset
from pipelines.roi.detector import RoiDetectorConfig
from pipelines.stages.build_roi import load_roi_detector




#: build-roi on a one-point grid: a calibrated detector in a few seconds
ONE_POINT_ROI = ("--set", "roi.alphas=1", "--set", "roi.smooth_samples=31", "--set", "roi.smooth_traces=9",
                 "--set", "roi.gains=power:2", "--set", "roi.refine=none")


# --- the training loop ---------------------------------------------------------------------

def _synthetic_crops(n_per_class: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Three separable kinds of 64 x 64 crops on a 0.5 background with noise: a bright arc,
    a dark arc, a bright-over-dark doublet; random position, left-right symmetric shapes."""
    yy, xx = np.mgrid[0:64, 0:64].astype(np.float32)
    xs, ys = [], []
    for label in range(3):
        for _ in range(n_per_class):
            cx, cy = rng.uniform(24, 40), rng.uniform(16, 40)
            arc = np.exp(-(((yy - cy) - 0.02 * (xx - cx) ** 2) ** 2) / 24.0)
            if label == 0:
                img = 0.5 + 0.4 * arc
            elif label == 1:
                img = 0.5 - 0.4 * arc
            else:
                below = np.exp(-(((yy - cy - 8) - 0.02 * (xx - cx) ** 2) ** 2) / 24.0)
                img = 0.5 + 0.3 * arc - 0.3 * below
            img = img + rng.normal(0, 0.05, img.shape)
            xs.append(np.clip(img, 0, 1).astype(np.float32))
            ys.append(label)
    order = rng.permutation(len(ys))
    return np.stack(xs)[order], np.asarray(ys, dtype=np.int64)[order]


def test_training_loop_learns_a_separable_crop_set_in_a_few_epochs():
    rng = np.random.default_rng(1)
    tx, ty = _synthetic_crops(100, rng)
    vx, vy = _synthetic_crops(20, rng)
    cfg = ClassifierConfig(epochs=12, patience=4, seed=3)
    model, history = train_classifier(tx, ty, vx, vy, cfg)
    assert len(history) <= 12
    assert {"epoch", "train_loss", "train_acc", "val_loss", "val_acc", "seconds", "improved"} <= set(history[0])
    assert max(r["val_acc"] for r in history) >= 0.95
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    assert not model.training
    # The returned weights are the best epoch's: re-evaluating gives its validation accuracy.
    with torch.no_grad():
        acc = float((model(torch.from_numpy(vx).unsqueeze(1)).argmax(1).numpy() == vy).mean())
    assert acc == pytest.approx(max(r["val_acc"] for r in history))
    # Seeded: the same config gives the same history (its first epochs, run again).
    _, again = train_classifier(tx, ty, vx, vy, replace(cfg, epochs=3))
    assert [r["val_loss"] for r in again] == pytest.approx([r["val_loss"] for r in history[:3]])


def test_augmentation_flips_and_shifts_with_neutral_fill():
    x = np.full((64, 16, 16), 0.5, np.float32)
    x[:, 8, 3] = 1.0
    out = augment_batch(x, np.random.default_rng(0), shift_pixels=2)
    assert out.shape == x.shape and out.dtype == np.float32
    assert np.all((out == 0.5) | (out == 1.0)) and np.all((out == 1.0).sum(axis=(1, 2)) == 1)
    where = np.array([np.argwhere(o == 1.0)[0] for o in out])
    assert np.all(np.abs(where[:, 0] - 8) <= 2)
    plain, mirrored = np.abs(where[:, 1] - 3) <= 2, np.abs(where[:, 1] - 12) <= 2
    assert np.all(plain | mirrored) and plain.any() and mirrored.any()
    assert len({tuple(w) for w in where}) > 5  # shifted, not a constant offset
    assert np.array_equal(augment_batch(x, np.random.default_rng(0), 0)[~mirrored], x[~mirrored])


# --- the crop dataset from a generated smoke dataset ----------------------------------------

@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> Path:
    """A fresh smoke dataset: data/s/scenes with 9 train and 3 val scenes, 3 frequencies."""
    return copy_smoke_run(tmp_path_factory.mktemp("clf"))


def test_build_crops_shapes_labels_and_metadata(smoke):
    ds = Dataset(smoke / "s")
    det = RoiDetectorConfig()
    sets = build_crops(ds, det, "detected", features=True)
    assert {s: len(c) for s, c in sets.items()} == {"train": 27, "val": 9, "test": 0}
    assert sets["train"].features.shape == (27, 8) and np.all(np.isfinite(sets["train"].features))
    assert sets["test"].features is None  # empty split
    for c in sets.values():
        assert c.crops.shape == (len(c), 64, 64) and c.crops.dtype == np.float32
        assert c.labels.dtype == np.int64
        if len(c):
            assert c.crops.min() >= 0.0 and c.crops.max() <= 1.0
            assert all(CLASSES[k] == m for k, m in zip(c.labels, c.meta["material"]))
            assert all(v.shape == (len(c),) for v in c.meta.values())
    tr = sets["train"]
    assert set(tr.meta["frequency"].tolist()) == {200e6, 300e6, 400e6}
    assert np.all(tr.meta["box_area"] == tr.meta["box_traces"] * tr.meta["box_samples"])
    # A "detected" crop comes from the detector's box unless it found none (then the truth box).
    assert np.array_equal(tr.meta["fallback"], ~tr.meta["detector_found"])
    assert np.array_equal(tr.meta["box_source"] == "truth", tr.meta["fallback"])
    # The same crop as the shared entry point used by `detect` and the environment.
    rec = next(ds.records(split="train"))
    crop, box, result = classifier_input(rec.bscan, rec.dt, det)
    if box is not None:
        assert np.array_equal(crop, tr.crops[0]) and tuple(box) == (
            tr.meta["box_trace0"][0], tr.meta["box_sample0"][0], tr.meta["box_trace1"][0], tr.meta["box_sample1"][0])
    # The soil's permittivity above each pipe, from the truth travel time, lies within the media's range
    # and is lowest in dry sand.
    eps = tr.meta["soil_eps"]
    assert np.all(eps > 2.0) and np.all(eps < 40.0)
    assert eps[tr.meta["medium"] == "dry_sand"].mean() < eps[tr.meta["medium"] == "wet_sand"].mean()
    # "truth": every crop is cut from the inclusive truth box_index, converted to exclusive ends.
    truth = build_crops(ds, det, "truth", splits=("val",))["val"]
    recs = list(ds.records(split="val"))
    assert len(truth) == len(recs) and np.all(truth.meta["box_source"] == "truth")
    for i, r in enumerate(recs):
        t0, t1, s0, s1 = (int(v) for v in r.truth["box_index"])
        assert truth_box(r.truth) == (t0, s0, t1 + 1, s1 + 1)
        assert (truth.meta["box_traces"][i], truth.meta["box_samples"][i]) == (t1 - t0 + 1, s1 - s0 + 1)


# --- the CLI --------------------------------------------------------------------------------

def _train_args(data: Path, run: str = "s", *extra: str) -> list[str]:
    return ["train-classifier", "--preset", "smoke", "--run", run, "--data-dir", str(data),
            "--set", "classifier.epochs=2", "--no-progress", *extra]


@pytest.fixture(scope="module")
def calibrated(smoke) -> Path:
    r = run_cli("build-roi", "--preset", "smoke", "--run", "s", "--data-dir", str(smoke), "--no-progress",
                *ONE_POINT_ROI)
    assert r.returncode == 0, r.stderr
    return smoke


@pytest.fixture(scope="module")
def trained(calibrated) -> Path:
    smoke = calibrated
    r = run_cli(*_train_args(smoke))
    assert r.returncode == 0, r.stderr
    assert "val split" in r.stdout and "no test split" in r.stdout
    return smoke / "s" / "classifier"


def test_cli_writes_model_metrics_and_figures_then_skips(trained, smoke):
    for name in ("model.pt", "classifier.json", "history.csv", "metrics.json", "confusion.png",
                 "fig9_accuracy_vs_roi.png", "learning_curve.png", "manifest.json"):
        assert (trained / name).is_file(), name
    for png in ("confusion.png", "fig9_accuracy_vs_roi.png", "learning_curve.png"):
        assert (trained / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = json.loads((trained / "metrics.json").read_text())
    assert m["evaluated_split"] == "val" and "no test split" in m["note"]
    assert m["n"] == 9
    for key in ("accuracy", "metal_vs_nonmetal_accuracy"):
        assert math.isfinite(m[key]) and 0.0 <= m[key] <= 1.0
    assert np.asarray(m["confusion_matrix"]["counts"]).sum() == 9
    assert set(m["per_class"]) == set(CLASSES)
    assert set(m["fig9_accuracy_vs_roi"]["per_medium"]) == {"dry_sand", "wet_sand", "pavement", "heterogeneous"}
    assert len(m["pvc_vs_concrete_per_depth"]) == 4
    assert set(m["per_frequency"]) == {"200 MHz", "300 MHz", "400 MHz"}
    per_md = m["pvc_vs_concrete_per_medium_depth"]
    assert all(len(rows) == 4 for rows in per_md.values())
    assert sum(r["n"] for rows in per_md.values() for r in rows) == sum(r["n"] for r in m["pvc_vs_concrete_per_depth"])
    assert m["training_scenes"] == 9  # 27 training B-scans, 3 frequencies each
    assert [r["fraction"] for r in m["learning_curve"]] == [0.25, 0.5]  # the default fractions
    assert all(3 <= r["scenes"] < 27 // 3 and r["bscans"] == 3 * r["scenes"] for r in m["learning_curve"])
    contrast = m["physics"]["contrast"]  # every split: 27 train + 9 val B-scans
    assert contrast["all"]["n"] == 36 and contrast["all"]["median_R"]["metal"] == -1.0
    assert sum(contrast[k]["n"] for k in contrast if k != "all") == 36
    assert m["physics"]["amplitude_overlap"]["metal"]["n"] == 12
    assert len(m["pvc_vs_concrete_solid_per_soil_band"]) == 4
    assert sum(r["n"] for rows in m["metal_vs_nonmetal_per_fill_diameter"].values() for r in rows) == 9
    sep = m["separability"]  # logistic regression on truth-box features: train -> val, and CV on train
    assert sep["n"] == 9 and 0.0 <= sep["accuracy"] <= 1.0 and len(sep["features"]) == 8
    assert sep["cross_validated"]["n"] == 27 and np.asarray(sep["cross_validated"]["confusion_matrix"]["counts"]).sum() == 27
    history = (trained / "history.csv").read_text().splitlines()
    assert history[0].startswith("epoch,train_loss,train_acc,val_loss,val_acc") and len(history) == 3
    meta = json.loads((trained / "classifier.json").read_text())
    assert meta["classes"] == list(CLASSES) and meta["crop_size"] == 64
    # no test split: val chose the epoch, so no temperature is fitted on it
    assert m["calibration"] is None and meta["temperature"] == 1.0 and not (trained / "reliability.png").exists()
    assert meta["roi_sha256"] == sha256_of(smoke / "s" / "roi" / "roi.json") and meta["training"]["epochs"] == 2
    manifest = json.loads((trained / "manifest.json").read_text())
    assert manifest["inputs"]["dataset_manifest"] == Dataset(smoke / "s").manifest_sha256

    stamp = (trained / "model.pt").stat().st_mtime_ns
    again = run_cli(*_train_args(smoke))
    assert again.returncode == 0, again.stderr
    assert "skipped" in again.stdout and (trained / "model.pt").stat().st_mtime_ns == stamp

    model, meta = load_classifier(smoke / "s")
    assert isinstance(model, MaterialCNN) and not model.training
    assert meta["detector_config"] == load_roi_detector(smoke / "s")[0]
    assert model(torch.zeros(2, 1, 64, 64)).shape == (2, 3)


def test_predictions_csv_feeds_the_separability_section(trained, smoke):
    """predictions.csv: one row per evaluated crop with the model's probabilities on the detected
    and on the truth-box crops; the separability section reads it with scenes.csv (the smoke
    preset's 200 / 300 / 400 MHz: no ceiling measured, the nearest measured frequency shown)."""
    from pipelines.evaluate.report import render_markdown
    from pipelines.evaluate.separability import read_predictions, run_separability, separability_blocks

    pred = read_predictions(trained / "predictions.csv")
    assert pred["split"] == "val" and len(pred["label"]) == 9 and pred["crop_source"] == "detected"
    assert pred["probs"]["main"].shape == pred["probs"]["truth"].shape == (9, 3)
    np.testing.assert_allclose(pred["probs"]["main"].sum(1), 1.0, atol=1e-4)
    m = json.loads((trained / "metrics.json").read_text())
    assert np.mean(pred["probs"]["main"].argmax(1) == pred["label"]) == pytest.approx(m["accuracy"])
    assert np.mean(pred["probs"]["truth"].argmax(1) == pred["label"]) == pytest.approx(m["on_truth_crops"]["accuracy"])
    section = run_separability(smoke / "s")
    assert section["available"] and section["world"] == "paper" and section["n"] == 9
    assert set(section["sources"]) == {"detected", "truth"}
    rows = section["rows"]
    assert {r["frequency_mhz"] for r in rows} == {200.0, 300.0, 400.0}
    assert not any(r["ceiling"]["measured"] or r["difference"] for r in rows)
    overall = [r for r in rows if (r["task"], r["fill"], r["band"]) == ("three-class", "all", "all")]
    assert sum(r["cnn"]["detected"]["n"] for r in overall) == 9
    assert all(r["ceiling"]["nearest"]["frequency_mhz"] in (250.0, 500.0) for r in overall)
    md = render_markdown(separability_blocks(section))
    assert "Separability" in md and "no ceiling (paper world; the utilities probe's 250 MHz: 0.75)" in md


def test_missing_roi_json_names_build_roi(smoke, tmp_path):
    shutil.copytree(smoke / "s" / "scenes", tmp_path / "s" / "scenes")
    r = run_cli(*_train_args(tmp_path))
    assert r.returncode == 2
    assert "acgpr build-roi --run s" in r.stderr and "Traceback" not in r.stderr


def test_load_classifier_refuses_other_architecture_corrupt_and_missing(trained, smoke, tmp_path):
    run = tmp_path / "copy"
    (run / "classifier").mkdir(parents=True)
    (run / "classifier" / "classifier.json").write_text((trained / "classifier.json").read_text())
    with pytest.raises(ArtefactError, match="no trained classifier.*acgpr train-classifier"):
        load_classifier(run)
    torch.save(MaterialCNN(hidden=128).state_dict(), run / "classifier" / "model.pt")
    with pytest.raises(ArtefactError, match="checkpoint from another config"):
        load_classifier(run)
    (run / "classifier" / "model.pt").write_bytes((trained / "model.pt").read_bytes()[:200])
    with pytest.raises(ArtefactError, match="corrupt"):
        load_classifier(run)


def test_empty_splits_are_a_clear_error(smoke):
    r = run_cli("generate", "--preset", "smoke", "--data-dir", str(smoke), "--run", "e", "--no-progress",
                "--set", "generate.scenes_per_material=1", "--set", "generate.split=1,0,0")
    assert r.returncode == 0, r.stderr
    r = run_cli(*_train_args(smoke, "e"))
    assert r.returncode == 2 and "neither test nor validation" in r.stderr and "Traceback" not in r.stderr


def test_bad_learning_curve_fraction_is_one_clear_error(smoke, trained):
    stamp = (trained / "metrics.json").stat().st_mtime_ns
    r = run_cli(*_train_args(smoke, "s", "--set", "classifier.learning_curve=0.5,1.5"))
    assert r.returncode == 2 and "classifier.learning_curve" in r.stderr and "(0, 1)" in r.stderr
    assert "Traceback" not in r.stderr
    assert (trained / "metrics.json").stat().st_mtime_ns == stamp  # nothing already written is lost


def test_detection_crop_equals_the_training_crop(smoke):
    """One crop path: what the survey perceptor and acgpr detect classify for a B-scan is what
    train-classifier trained on for that B-scan (same detected box, same preprocessing)."""
    from pipelines.classifier.data import classifier_input, crops_from
    from pipelines.classifier.entropy_inference import crop_image
    from pipelines.survey.perception import Perception

    ds = Dataset(smoke / "s")
    det = RoiDetectorConfig()
    train = build_crops(ds, det, "detected")["train"]
    rec = next(iter(ds.records(split="train")))
    crop, box, _ = classifier_input(rec.bscan, rec.dt, det)
    assert np.array_equal(crop, train.crops[0])
    assert box == tuple(int(train.meta[k][0]) for k in ("box_trace0", "box_sample0", "box_trace1", "box_sample1"))
    seen = {}
    perceptor = Perception(det, classifier=lambda c: seen.setdefault("crop", c) is not None and np.ones(3) / 3,
                           crop_detector=det)
    perceptor.perceive(rec.bscan, rec.dt)
    assert np.array_equal(seen["crop"], train.crops[0])
    assert np.array_equal(crops_from(crop_image(rec.bscan, rec.dt, det, None), [box])[0], train.crops[0])


def test_survey_windows_join_training_select_the_epoch_and_are_scored(calibrated, tmp_path):
    """classifier.survey_sites: the survey sites' window crops join the B-scan crops, the val
    sites' windows select the epoch, and metrics.json scores every split's windows."""
    shutil.copytree(calibrated / "s", tmp_path / "s")
    args = _train_args(tmp_path, "s", "--set", "classifier.survey_sites=4", "--set", "classifier.survey_lines=3",
                       "--set", "classifier.learning_curve=[0.5]")
    r = run_cli(*args)
    assert r.returncode == 0, r.stderr
    assert "survey windows: train" in r.stdout
    stage = tmp_path / "s" / "classifier"
    m = json.loads((stage / "metrics.json").read_text())
    sw = m["survey_windows"]
    assert sw["train"]["sites"] <= 4 and sw["train"]["n"] > 0 and sw["val"]["n"] > 0 and sw["test"]["n"] == 0  # the smoke dataset has no test
    assert sw["train"]["windows"] >= sw["train"]["n"]
    for split in ("train", "val"):
        assert 0.0 <= sw[split]["accuracy"] <= 1.0 and 0.0 <= sw[split]["rule"] <= sw[split]["oracle"] <= 1.0
    assert "survey windows" in m["selected_by"] and "calibration" not in sw  # no test split: no temperature
    manifest = json.loads((stage / "manifest.json").read_text())
    assert manifest["config"]["survey_windows"]["survey_sites"] == 4
    assert manifest["counts"]["survey_windows"]["train"] == sw["train"]["n"]
    history = (stage / "history.csv").read_text().splitlines()
    assert len(history) == 3  # two epochs, selected on windows
    (row,) = m["learning_curve"]  # the half of the scenes trains with those scenes' windows only
    assert 0 <= row["windows"] <= sw["train"]["n"] and row["bscans"] == 3 * row["scenes"]
    again = run_cli(*args[:-2], "--set", "classifier.survey_lines=2", "--set", "classifier.learning_curve=[]")
    assert again.returncode == 0, again.stderr
    assert "skipped" not in again.stdout and "survey windows: train" in again.stdout


def test_survey_windows_do_not_depend_on_the_worker_count(calibrated):
    from pipelines.survey.windows import build_window_sets
    from pipelines.config import resolve_config

    cfg = resolve_config("smoke", [], ["classifier.survey_sites=3", "classifier.survey_lines=2"])
    det, a, b = load_roi_detector(calibrated / "s")
    one = build_window_sets(Dataset(calibrated / "s"), cfg, det, a, b, CLASSES, workers=1)
    two = build_window_sets(Dataset(calibrated / "s"), cfg, det, a, b, CLASSES, workers=2)
    assert len(one["train"]) > 0 and len(one["val"]) > 0 and len(one["test"]) == 0
    for split in one:
        assert one[split].windows == two[split].windows
        for name in ("crops", "labels", "r_i", "apex_in", "site", "freq", "traces"):
            np.testing.assert_array_equal(getattr(one[split], name), getattr(two[split], name))
    assert np.all(np.diff(one["train"].site) >= 0) and set(one["train"].site) <= {0, 1, 2}
