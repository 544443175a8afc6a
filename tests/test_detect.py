"""`acgpr detect` and its library: B-scan inputs (npz, shard, gprMax HDF5, images), the
detector + classifier on one file, the Fig. 5 overlay, and the P-GPR evaluation."""

from __future__ import annotations

import json
import math
import shutil
import sys
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from cli import run_cli

from pipelines.artefacts import ArtefactError, save_npz
from pipelines.classifier import MaterialCNN
from pipelines.config import ConfigError
from pipelines.roi import RoiDetectorConfig, synthetic_hyperbola
from pipelines.readers.bscan import image_to_bscan, load_bscan
from pipelines.classifier.entropy_inference import detect_and_classify, plot_detection
from pipelines.evaluate.pgpr_entropy import evaluate_pgpr, plot_pgpr_examples, read_yolo_labels, yolo_box

PGPR = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "p-gpr"
if not PGPR.is_dir():
    PGPR = Path("/work/shared/datasets/p-gpr")
CLASSES = ["metal", "pvc", "concrete"]
DT = 1e-10
APEX = (30.0, 80.0)  # trace, sample


def _hyperbola_npz(path: Path) -> Path:
    b, _ = synthetic_hyperbola(64, 256, APEX[0], APEX[1], 0.02, noise=0.1, seed=1)
    return save_npz(path, traces=b.astype(np.float32), dt=np.float64(DT))


def _fake_run(root: Path, name: str = "fake") -> Path:
    """A run directory with a roi.json and a model.pt + classifier.json in the formats of the
    build-roi and train-classifier stages (default detector, random classifier)."""
    from pipelines.layout import RunLayout
    from pipelines.roi.calibrate import detector_config_to_dict
    from pipelines.stages import build_roi as rs

    run = root / name
    lay = RunLayout(run)
    lay.roi.mkdir(parents=True)
    lay.classifier.mkdir(parents=True)
    det = RoiDetectorConfig()
    lay.roi_json.write_text(json.dumps(
        {"format": rs.FORMAT, "format_version": rs.FORMAT_VERSION, "detector": detector_config_to_dict(det),
         "a": det.a, "b": det.b}))
    torch.manual_seed(0)
    torch.save(MaterialCNN().state_dict(), lay.classifier_model)
    lay.classifier_meta.write_text(json.dumps(
        {"classes": CLASSES, "crop_size": 64, "model": {"n_classes": 3, "dropout": 0.3, "hidden": 256},
         "detector": asdict(det)}))
    return run


# ----------------------------------------------------------------------------- inputs


def test_load_simulate_npz(tmp_path):
    traces = np.random.default_rng(0).standard_normal((5, 40)).astype(np.float32)
    save_npz(tmp_path / "s.npz", traces=traces, dt=np.float64(2e-11), title=np.str_("t"))
    b, dt, kind = load_bscan(tmp_path / "s.npz")
    assert kind == "simulate" and dt == pytest.approx(2e-11)
    assert b.dtype == np.float32 and b.shape == (5, 40)
    np.testing.assert_array_equal(b, traces)


def test_load_shard_scene_and_frequency(tmp_path):
    from dataclasses import fields

    from pipelines.generate.shards import SHARD_KEYS
    from pipelines.scenes.spec import SceneSpec

    n, f, nt, ns = 2, 3, 6, 20
    traces = np.arange(n * f * nt * ns, dtype=np.float32).reshape(n, f, nt, ns).astype(np.float16)
    arrays = {k: np.zeros(n) for k in (fd.name for fd in fields(SceneSpec))}
    arrays.update(traces=traces, frequencies=np.array([1e8, 2e8, 3e8]), dt=np.float64(5e-11),
                  time_window=np.float64(1e-9), scene_range=np.array([4, 6]), shard_index=np.int64(0),
                  config_hash=np.str_("x"), format_version=np.int64(1), dt_native=np.zeros((n, f)),
                  cell_updates=np.zeros((n, f), dtype=np.int64), scene_id=np.array([4, 5]))
    assert set(SHARD_KEYS) <= set(arrays)
    save_npz(tmp_path / "shard-00000.npz", **arrays)
    b, dt, kind = load_bscan(tmp_path / "shard-00000.npz", index=5, freq=2)
    assert kind == "shard" and dt == pytest.approx(5e-11) and b.shape == (nt, ns)
    np.testing.assert_array_equal(b, traces[1, 2].astype(np.float32))
    b0, _, _ = load_bscan(tmp_path / "shard-00000.npz")  # first scene, middle frequency
    np.testing.assert_array_equal(b0, traces[0, 1].astype(np.float32))
    with pytest.raises(ConfigError, match="--freq 3"):
        load_bscan(tmp_path / "shard-00000.npz", index=5, freq=3)
    with pytest.raises(ConfigError, match="--index 9"):
        load_bscan(tmp_path / "shard-00000.npz", index=9)


def test_load_image_orientation_and_scaling(tmp_path):
    img = np.full((30, 50), 120, dtype=np.uint8)  # rows = time, columns = traces
    img[10, 7] = 250
    img[20, 40] = 0
    cv2.imwrite(str(tmp_path / "b.png"), img)
    b, dt, kind = load_bscan(tmp_path / "b.png")
    assert kind == "image" and dt is None and b.shape == (50, 30) and b.dtype == np.float32
    assert b[7, 10] == pytest.approx(1.0) and b[40, 20] == pytest.approx(-120 / 130)
    assert np.median(b) == 0.0 and np.abs(b).max() <= 1.0
    cv2.imwrite(str(tmp_path / "c.jpg"), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))  # colour -> gray
    c, _, _ = load_bscan(tmp_path / "c.jpg")
    assert c.shape == (50, 30) and np.argmax(c) == np.argmax(b)
    # the per-row option removes flat bands (a direct wave); the default keeps them
    band = np.full((30, 50), 128, dtype=np.uint8)
    band[3] = 250
    band[15, 25] = 60
    assert np.abs(image_to_bscan(band, "row")[:, 3]).max() == 0.0
    assert image_to_bscan(band, "global")[:, 3].min() == pytest.approx(1.0)


def _gprmax_file(path: Path, ez: np.ndarray, dt: float = 2.5e-12) -> Path:
    import h5py

    with h5py.File(path, "w") as f:
        f.attrs["gprMax"] = "4.0.1"
        f.attrs["Title"] = "test"
        f.attrs["Iterations"] = ez.shape[0]
        f.attrs["dt"] = dt
        f.attrs["nrx"] = 1
        rx = f.create_group("rxs").create_group("rx1")
        rx.attrs["Name"] = "Rx(1)"
        for name in ("Ez", "Hx", "Hy"):
            rx[name] = ez if name == "Ez" else np.zeros_like(ez)
    return path


def test_load_gprmax_ascan_and_merged_bscan(tmp_path):
    pytest.importorskip("h5py")
    a = np.sin(np.arange(100)).astype(np.float32)
    b, dt, kind = load_bscan(_gprmax_file(tmp_path / "a.out", a))
    assert kind == "gprmax" and dt == pytest.approx(2.5e-12) and b.shape == (1, 100)
    merged = np.random.default_rng(1).standard_normal((100, 7)).astype(np.float32)  # (iterations, n_traces)
    b, _, _ = load_bscan(_gprmax_file(tmp_path / "m_merged.h5", merged))
    assert b.shape == (7, 100)
    np.testing.assert_array_equal(b, merged.T)


def test_gprmax_without_h5py_names_the_extra(tmp_path, monkeypatch):
    (tmp_path / "x.out").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    monkeypatch.setitem(sys.modules, "h5py", None)  # import h5py -> ImportError
    with pytest.raises(ArtefactError, match=r'pip install "acgpr\[gprmax\]"') as err:
        load_bscan(tmp_path / "x.out")
    assert "x.out" in str(err.value)


@pytest.mark.parametrize("name,content,needle", [
    ("bad.png", b"not an image at all", "not a readable image"),
    ("empty.jpg", b"", "not a readable image"),
    ("trunc.npz", b"PK\x03\x04garbage", "not a readable .npz"),
    ("bad.h5", b"\x89HDF\r\n\x1a\nbroken", "gprMax"),
    ("b.xyz", b"1 2 3", "unsupported file type"),
])
def test_bad_files_raise_one_artefact_error(tmp_path, name, content, needle):
    if name.endswith(".h5"):
        pytest.importorskip("h5py")
    (tmp_path / name).write_bytes(content)
    with pytest.raises(ArtefactError, match=needle) as err:
        load_bscan(tmp_path / name)
    assert name in str(err.value)
    with pytest.raises(ArtefactError, match="no such file"):
        load_bscan(tmp_path / "missing.png")


def test_scene_options_on_a_plain_file_are_refused(tmp_path):
    _hyperbola_npz(tmp_path / "h.npz")
    with pytest.raises(ConfigError, match="--index"):
        load_bscan(tmp_path / "h.npz", index=1)


# ----------------------------------------------------------------------------- detect


def test_detect_and_classify_finds_the_apex_and_draws(tmp_path):
    b, _ = synthetic_hyperbola(64, 256, APEX[0], APEX[1], 0.02, noise=0.1, seed=1)
    torch.manual_seed(0)
    found = detect_and_classify(b, DT, RoiDetectorConfig(), classifier=MaterialCNN().eval(),
                                meta={"classes": CLASSES})
    assert found.rois
    top = found.rois[0]
    tr0, s0, tr1, s1 = top.box
    assert tr0 <= APEX[0] < tr1 and s0 <= APEX[1] < s1
    assert set(top.probabilities) == set(CLASSES) and sum(top.probabilities.values()) == pytest.approx(1.0)
    assert 0.0 <= top.confidence <= math.log(3) and top.r_i > 0 and top.material in CLASSES
    out = plot_detection(found, tmp_path / "f.png", title="t")
    assert cv2.imread(str(out)) is not None
    empty = detect_and_classify(np.zeros((16, 64)), DT, RoiDetectorConfig(), classifier=MaterialCNN().eval(),
                                meta={"classes": CLASSES})
    assert empty.rois == [] and empty.overview.reason == "no energy"
    assert cv2.imread(str(plot_detection(empty, tmp_path / "e.png", dt_known=False))) is not None


def test_cli_detect_json_and_overlay(tmp_path):
    _fake_run(tmp_path / "data")
    _hyperbola_npz(tmp_path / "h.npz")
    p = run_cli("detect", "h.npz", "--detector", "entropy", "--run", "fake", "--data-dir", "data", "--json",
                "--out", "o.png", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    obj = json.loads(p.stdout)
    (res,) = obj["results"]
    assert obj["detector"] == "entropy" and obj["errors"] == []
    assert res["kind"] == "simulate" and res["shape"] == [64, 256]
    assert len(res["boxes"]) >= 1 and res["overlay"] == "o.png"
    assert any(bx["trace0"] <= APEX[0] < bx["trace1"] and bx["sample0"] <= APEX[1] < bx["sample1"]
               for bx in res["boxes"])
    r = res["boxes"][0]
    assert set(r["probabilities"]) == set(CLASSES) and r["class"] in CLASSES
    assert np.isfinite(r["score"]) and np.isfinite(r["r_i"])
    img = cv2.imread(str(tmp_path / "o.png"))
    assert img is not None and img.shape[0] > 200


def test_cli_detect_errors_are_one_line(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    _fake_run(tmp_path / "data")
    cases = [(["bad.png", "--run", "fake"], ["bad.png", "not a readable image"]),
             (["nope.png", "--run", "fake"], ["nope.png", "no such file"])]
    _hyperbola_npz(tmp_path / "h.npz")
    (tmp_path / "data" / "noroi" / "classifier").mkdir(parents=True)
    cases.append((["h.npz", "--run", "noroi"], ["acgpr build-roi"]))
    shutil.copytree(tmp_path / "data" / "fake" / "roi", tmp_path / "data" / "nocls" / "roi")
    cases.append((["h.npz", "--run", "nocls"], ["acgpr train-classifier"]))
    for args, needles in cases:
        p = run_cli("detect", *args, "--detector", "entropy", "--data-dir", "data", cwd=tmp_path)
        assert p.returncode == 2, (args, p.stderr)
        assert "Traceback" not in p.stderr
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
        for needle in needles:
            assert needle in lines[0], (needle, lines[0])


# ----------------------------------------------------------------------------- P-GPR


def test_yolo_box_conversion(tmp_path):
    # image 200 wide (traces) x 100 high (samples): centre (0.5, 0.25), size (0.1, 0.2)
    assert yolo_box(0.5, 0.25, 0.1, 0.2, 200, 100) == (90, 15, 110, 35)
    assert yolo_box(0.01, 0.99, 0.1, 0.1, 200, 100) == (0, 94, 12, 100)  # clipped
    (tmp_path / "l.txt").write_text("1 0.5 0.25 0.1 0.2\n\n0 0.2 0.5 0.05 0.1\n")
    labels = read_yolo_labels(tmp_path / "l.txt", 200, 100)
    assert [c for c, _, _ in labels] == [1, 0] and labels[0][2] == pytest.approx((100.0, 25.0))
    (tmp_path / "bad.txt").write_text("1 0.5 0.25\n")
    with pytest.raises(ArtefactError, match="bad.txt:1"):
        read_yolo_labels(tmp_path / "bad.txt", 200, 100)


@pytest.mark.skipif(not (PGPR / "val" / "images").is_dir(), reason="P-GPR is not in shared/datasets")
def test_evaluate_pgpr_on_three_real_images(tmp_path):
    torch.manual_seed(0)
    res = evaluate_pgpr(PGPR, RoiDetectorConfig(), MaterialCNN().eval(), {"classes": CLASSES}, split="val",
                        limit=3, chance_draws=2)
    assert res["n_images"] == 3 and res["n_labels"]["all"] > 0
    det, cls = res["detection"], res["classification"]
    for key in ("hit_rate_centre", "hit_rate_iou"):
        assert 0.0 <= det[key]["all"] <= 1.0 and 0.0 <= det["chance"][key]["all"] <= 1.0
    assert det["precision_centre"]["all"] is None or 0.0 <= det["precision_centre"]["all"] <= 1.0
    assert cls["n"] == res["n_labels"]["all"] and 0.0 <= cls["accuracy"] <= 1.0
    assert np.asarray(cls["confusion"]["matrix"]).sum() == cls["n"]
    assert all(np.isfinite(v) for v in (cls["accuracy"], cls["balanced_accuracy"], cls["mean_confidence_r_m"]))
    json.dumps(res)  # JSON-ready
    out = plot_pgpr_examples(res, tmp_path / "ex.png", n=2)
    assert cv2.imread(str(out)) is not None
