"""The classifier crop's planes and rows (``classifier.channels``, ``classifier.crop_rows``;
docs/design.md section 6) on cases with known answers, their refusal of bad values, the
classifier.json round trip, and the smoke pipeline's train-classifier stage through the CLI
with two planes and stored rows, whose perceptor and survey observation then load."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from cli import run_cli
from conftest import copy_smoke_run

from pipelines.artefacts import ArtefactError
from pipelines.classifier.crops import (AMPLITUDE_RANGE_DB, CROP_PLANES, STORED_LEAD, CropSpec, amplitude_plane,
                                        direct_wave_reference, roi_crop)
from pipelines.classifier.data import build_crops, classifier_input
from pipelines.classifier.model import MaterialCNN
from pipelines.config import ClassifierConfig, ConfigError, resolve_config
from pipelines.roi.detector import RoiDetectorConfig

TWO = CropSpec(("shape", "amplitude"), "resize")
TWO_STORED = CropSpec(("shape", "amplitude"), "stored")
DT = 1e-10


def _ricker(n: int, centre: float, width: float) -> np.ndarray:
    """A zero-mean Ricker wavelet of peak 1 at ``centre`` (samples)."""
    t = (np.arange(n) - centre) / width
    return (1.0 - 2.0 * t ** 2) * np.exp(-t ** 2)


def _bscan(echo: float, direct: float = 1.0, n_traces: int = 32, n_samples: int = 256) -> np.ndarray:
    """A direct wave of peak ``direct`` at sample 12 on every trace and a hyperbola of peak
    ``echo`` (apex trace 16, sample 100): float64 (n_traces, n_samples)."""
    b = np.zeros((n_traces, n_samples))
    for i in range(n_traces):
        b[i] += direct * _ricker(n_samples, 12.0, 2.0)
        b[i] += echo * _ricker(n_samples, float(np.hypot(100.0, 4.0 * (i - 16))), 2.5)
    return b


BOX = (4, 80, 29, 170)  # around the apex and both legs


def test_amplitude_plane_known_values():
    a = np.array([1.0, -1.0, 0.1, -0.01, 1e-5, 1e-7, 0.0, 3.0])
    expected = [1.0, 0.0, 0.9, 0.2, 0.5, 0.5, 0.5, 1.0]  # 0, 0, -20, -40, -100, -140 dB, zero, clipped
    np.testing.assert_allclose(amplitude_plane(a, 1.0), expected, atol=1e-6)
    np.testing.assert_allclose(amplitude_plane(a, -1.0), 1.0 - np.array(expected), atol=1e-6)  # polarity vs the reference
    np.testing.assert_allclose(amplitude_plane(0.5 * a, 0.5), expected, atol=1e-6)  # only the ratio counts
    assert np.all(amplitude_plane(a, 0.0) == 0.5)  # no reference: no signal
    assert AMPLITUDE_RANGE_DB == 100.0 and CROP_PLANES == ("shape", "amplitude")
    # the reference: the signed largest sample of the DC-removed mean trace
    b = _bscan(0.0) + 0.3  # a DC offset on every trace
    assert direct_wave_reference(b) == pytest.approx(1.0, abs=1e-3)
    assert direct_wave_reference(-b) == pytest.approx(-1.0, abs=1e-3)


def test_amplitude_pair_same_shape_plane_amplitude_plane_20_db_apart():
    """Echoes 10x apart (-40 and -20 dB of the same direct wave): the shape plane cannot tell
    them apart, the amplitude plane sits 20 dB = 0.1 higher wherever the weak one's signal is
    above the -100 dB floor, and its peak is where -20 dB puts it."""
    det = RoiDetectorConfig()
    weak, _, _ = classifier_input(_bscan(0.01), DT, det, BOX, spec=TWO)
    strong, _, _ = classifier_input(_bscan(0.1), DT, det, BOX, spec=TWO)
    assert weak.shape == strong.shape == (2, 64, 64) and weak.dtype == np.float32
    np.testing.assert_allclose(weak[0], strong[0], atol=1e-6)  # "shape": identical (float32 rounding)
    above = np.abs(weak[1] - 0.5) > 0.01  # the weak echo above the floor (20 dB margin below)
    assert above.mean() > 0.2
    np.testing.assert_allclose(np.abs(strong[1] - 0.5)[above] - np.abs(weak[1] - 0.5)[above], 0.1, atol=2e-3)
    # the one-plane default is the shape plane itself
    one, _, _ = classifier_input(_bscan(0.01), DT, det, BOX)
    np.testing.assert_array_equal(one, weak[0])
    # a -20 dB echo (preprocessing leaves it ~-20 dB after background removal) peaks near 0.5 + 0.5 * 0.8
    assert np.abs(strong[1] - 0.5).max() == pytest.approx(0.4, abs=0.02)


def test_polarity_pair_and_a_reversed_direct_wave():
    """A reversed echo mirrors both planes about 0.5; reversing the whole B-scan (direct wave
    too) mirrors the shape plane but leaves the amplitude plane, whose sign is relative to the
    direct wave's, as it was."""
    det = RoiDetectorConfig()
    pos, _, _ = classifier_input(_bscan(0.1), DT, det, BOX, spec=TWO)
    neg, _, _ = classifier_input(_bscan(-0.1), DT, det, BOX, spec=TWO)
    np.testing.assert_allclose(neg, 1.0 - pos, atol=2e-3)
    assert np.abs(neg - pos).max() > 0.5  # both planes tell the pair apart
    flipped, _, _ = classifier_input(-_bscan(0.1), DT, det, BOX, spec=TWO)
    np.testing.assert_allclose(flipped[0], 1.0 - pos[0], atol=1e-6)
    np.testing.assert_allclose(flipped[1], pos[1], atol=1e-6)


def test_stored_rows_keep_a_two_sample_feature_two_rows_wide():
    b = np.zeros((16, 256), dtype=np.float32)
    b[:, 50:52] = 1.0  # two samples wide
    box = (0, 20, 16, 148)  # 128 samples tall
    resized = roi_crop(b, box)  # 128 samples -> 64 rows: the feature is one row
    stored = roi_crop(b, box, spec=CropSpec(("shape",), "stored"))
    assert np.flatnonzero(np.abs(resized - 0.5).max(axis=1) > 1e-6).tolist() == [15]
    rows = np.flatnonzero(np.abs(stored - 0.5).max(axis=1) > 1e-6)
    assert rows.tolist() == [50 - (20 - STORED_LEAD), 51 - (20 - STORED_LEAD)] == [38, 39]
    assert np.all(stored[38:40] == 1.0)
    # past the record's ends the rows are no signal: a box at the top and one at the bottom
    ones = np.ones((8, 40), dtype=np.float32)
    top = roi_crop(ones, (0, 3, 8, 40), spec=CropSpec(("shape",), "stored"))  # rows start at sample -5
    assert np.all(top[:5] == 0.5) and np.all(top[5:45] == 1.0) and np.all(top[45:] == 0.5)
    # columns are still the box's traces resized to 64: 2 traces -> 32 columns each
    half = np.zeros((2, 64), dtype=np.float32)
    half[0], half[1] = 1.0, -1.0
    crop = roi_crop(half, (0, 8, 2, 64), spec=CropSpec(("shape",), "stored"))
    assert crop.shape == (64, 64) and np.all(crop[:56, :31] == 1.0) and np.all(crop[:56, 33:] == 0.0)


def test_detect_path_cuts_the_training_crops_and_classifies_two_planes():
    """``acgpr detect``'s path (and P-GPR's) cuts with classifier.json's crop spec."""
    from pipelines.classifier.entropy_inference import classifier_crops, detect_and_classify

    det = RoiDetectorConfig()
    b = _bscan(0.1)
    meta = {"classes": ["metal", "pvc", "concrete"], "crop_spec": TWO_STORED, "detector_config": det}
    want, _, _ = classifier_input(b, DT, det, BOX, spec=TWO_STORED)
    np.testing.assert_array_equal(classifier_crops(b, DT, det, meta, [BOX])[0], want)
    torch.manual_seed(0)
    found = detect_and_classify(b, DT, det, classifier=MaterialCNN(in_channels=2).eval(), meta=meta)
    assert found.rois and all(sum(r.probabilities.values()) == pytest.approx(1.0) for r in found.rois)


def test_bad_values_are_refused_naming_the_field():
    for kw, field in (({"channels": ("shape", "colour")}, "classifier.channels"),
                      ({"channels": ()}, "classifier.channels"),
                      ({"channels": ("shape", "shape")}, "classifier.channels"),
                      ({"channels": "shape"}, "classifier.channels"),
                      ({"crop_rows": "squeeze"}, "classifier.crop_rows")):
        with pytest.raises(ValueError, match=field):
            ClassifierConfig(**kw)
    with pytest.raises(ConfigError, match=r"classifier\.channels.*colour"):
        resolve_config("smoke", [], ["classifier.channels=shape,colour"])
    with pytest.raises(ConfigError, match=r"classifier\.crop_rows.*resize, stored"):
        resolve_config("smoke", [], ["classifier.crop_rows=squeeze"])
    cfg = resolve_config("smoke", [], ["classifier.channels=shape,amplitude", "classifier.crop_rows=stored"])
    assert (cfg.classifier.channels, cfg.classifier.crop_rows) == (("shape", "amplitude"), "stored")
    assert CropSpec.from_config(cfg.classifier) == TWO_STORED
    with pytest.raises(ValueError, match="direct-wave reference"):
        roi_crop(np.ones((4, 8)), None, spec=TWO)


def _write_classifier(run: Path, crop: dict, in_channels: int, meta_in_channels: int | None) -> None:
    stage = run / "classifier"
    stage.mkdir(parents=True, exist_ok=True)
    model = {"n_classes": 3, "dropout": 0.3, "hidden": 256}
    if meta_in_channels is not None:
        model["in_channels"] = meta_in_channels
    meta = {"classes": ["metal", "pvc", "concrete"], "crop_size": 64, "model": model, "crop": crop,
            "detector": dataclasses.asdict(RoiDetectorConfig())}
    (stage / "classifier.json").write_text(json.dumps(meta))
    torch.save(MaterialCNN(in_channels=in_channels).state_dict(), stage / "model.pt")


def test_classifier_json_round_trip_and_older_files(tmp_path):
    from pipelines.stages.train_classifier import load_classifier

    for spec in (CropSpec(), TWO, TWO_STORED, CropSpec(("amplitude",), "stored")):
        assert CropSpec.from_meta(json.loads(json.dumps(spec.meta()))) == spec
    assert CropSpec.from_meta({}) == CropSpec.from_meta(None) == CropSpec()  # older files: today's crops
    with pytest.raises(ValueError, match="amplitude_range_db"):
        CropSpec.from_meta({**TWO.meta(), "amplitude_range_db": 60})
    _write_classifier(tmp_path / "new", {"source": "detected", **TWO_STORED.meta()}, 2, 2)
    model, meta = load_classifier(tmp_path / "new")
    assert meta["crop_spec"] == TWO_STORED and model.in_channels == 2
    _write_classifier(tmp_path / "old", {"source": "detected"}, 1, None)  # written before the fields
    model, meta = load_classifier(tmp_path / "old")
    assert meta["crop_spec"] == CropSpec() and model.in_channels == 1
    _write_classifier(tmp_path / "bad", {"source": "detected", **TWO.meta()}, 1, 1)
    with pytest.raises(ArtefactError, match="1 input planes but the crop entry names 2"):
        load_classifier(tmp_path / "bad")
    _write_classifier(tmp_path / "bad2", {"source": "detected", "channels": ["colour"]}, 1, 1)
    with pytest.raises(ArtefactError, match="bad crop entry.*colour"):
        load_classifier(tmp_path / "bad2")


ONE_POINT_ROI = ("--set", "roi.alphas=1", "--set", "roi.smooth_samples=31", "--set", "roi.smooth_traces=9",
                 "--set", "roi.gains=power:2", "--set", "roi.refine=none")
TWO_PLANES = ("--set", "classifier.channels=shape,amplitude", "--set", "classifier.crop_rows=stored")


def test_smoke_train_classifier_with_two_planes_and_stored_rows_loads_its_perception(tmp_path):
    from pipelines.generate.dataset import Dataset
    from pipelines.stages.build_roi import load_roi_detector
    from pipelines.stages.upstream import load_perception, make_survey_env

    data = copy_smoke_run(tmp_path)
    common = ("--preset", "smoke", "--run", "s", "--data-dir", str(data), "--no-progress")
    r = run_cli("build-roi", *common, *ONE_POINT_ROI)
    assert r.returncode == 0, r.stderr
    bad = run_cli("train-classifier", *common, "--set", "classifier.channels=shape,colour")
    assert bad.returncode == 2 and "classifier.channels" in bad.stderr and "Traceback" not in bad.stderr
    r = run_cli("train-classifier", *common, "--set", "classifier.epochs=2", "--set", "classifier.learning_curve=[]",
                "--set", "classifier.survey_sites=2", "--set", "classifier.survey_lines=2", *TWO_PLANES)
    assert r.returncode == 0, r.stderr
    stage = data / "s" / "classifier"
    meta = json.loads((stage / "classifier.json").read_text())
    assert meta["crop"]["channels"] == ["shape", "amplitude"] and meta["crop"]["crop_rows"] == "stored"
    assert meta["model"]["input"] == [2, 64, 64] and meta["model"]["in_channels"] == 2
    assert json.loads((stage / "manifest.json").read_text())["config"]["channels"] == ["shape", "amplitude"]
    m = json.loads((stage / "metrics.json").read_text())
    assert m["n"] == 9 and 0.0 <= m["accuracy"] <= 1.0 and m["survey_windows"]["train"]["n"] >= 0

    perception = load_perception(data / "s")
    assert perception.crop_spec == TWO_STORED and perception.classifier.in_channels == 2
    # the perceptor classifies exactly the crop the stage trained on for that B-scan
    ds = Dataset(data / "s")
    det, _, _ = load_roi_detector(data / "s")
    train = build_crops(ds, det, "detected", splits=("train",), spec=TWO_STORED)["train"]
    assert train.crops.shape == (27, 2, 64, 64)
    rec = next(iter(ds.records(split="train")))
    box = tuple(int(train.meta[k][0]) for k in ("box_trace0", "box_sample0", "box_trace1", "box_sample1"))
    crop, _, _ = classifier_input(rec.bscan, rec.dt, perception.crop_detector, box, spec=perception.crop_spec)
    np.testing.assert_array_equal(crop, train.crops[0])
    p = perception.classify(rec.bscan, rec.dt, box)
    assert p.shape == (3,) and np.isclose(p.sum(), 1.0)
    from pipelines.survey.perception import Perception

    with pytest.raises(ValueError, match="1 input plane"):  # a one-plane network with two-plane crops
        Perception(det, classifier=MaterialCNN(), crop_spec=TWO_STORED)
    # the survey observation shows the same two planes, declared up front
    env = make_survey_env(data / "s", "train", n_sites=1)
    assert env.observation_space["bscan"].shape == (2, 64, 64) and env.image_planes == ("shape", "amplitude")
    for action in range(0, env.declare_action, env.n_frequencies):  # headings until a line crosses the pipe
        obs, _ = env.reset(seed=0)
        for _ in range(6):
            obs, *_ = env.step(action)
        assert env.observation_space.contains(obs)
        if np.abs(obs["bscan"][0] - 0.5).max() > 0.05:
            break
    img = obs["bscan"]
    assert np.abs(img[0] - 0.5).max() > 0.05 and np.abs(img[1] - 0.5).max() > 0.05  # the echo shows in both
    assert not np.allclose(img[0], img[1])
    from gymnasium.utils.env_checker import check_env

    from pipelines.agents.networks import make_q_network, obs_to_tensor

    check_env(env, skip_render_check=True)
    q = make_q_network(env.observation_space, env.action_space.n, "light")
    assert q(obs_to_tensor(env.observation_space, obs, batched=False)).shape == (1, env.action_space.n)
