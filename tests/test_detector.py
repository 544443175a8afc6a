"""The learned B-scan detector: boxes, metrics, targets, the numpy forward pass, the wall
label renderer, a tiny training run, the model file and ``acgpr detect`` through its entry point."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cli import run_cli

from pipelines.detector.boxes import from_yolo, iou_matrix, to_yolo
from pipelines.detector.metrics import average_precision, detection_report, one_to_one, precision_recall
from pipelines.detector.targets import decode, encode_targets

DATA = Path(__file__).parent / "data"
PGPR_IMAGE = DATA / "pgpr" / "IECAS_0090.png"  # P-GPR (CC BY 4.0), see tests/data/pgpr/README.md


def _logit(p):
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return np.log(p / (1 - p))


def test_yolo_round_trip_and_iou():
    rows = np.array([[0, 0.5, 0.25, 0.2, 0.1], [1, 0.1, 0.5, 0.05, 0.2]])
    boxes, classes = from_yolo(rows, 800, 256)
    np.testing.assert_allclose(boxes[0], [320, 51.2, 480, 76.8])
    np.testing.assert_allclose(to_yolo(boxes, classes, 800, 256), rows)
    iou = iou_matrix(boxes, np.array([[320, 51.2, 480, 76.8], [400, 51.2, 560, 76.8], [0, 0, 1, 1]]))
    np.testing.assert_allclose(iou[0], [1.0, 1 / 3, 0.0])


def test_metrics_perfect_detector_scores_one_and_whole_image_box_zero():
    truths = [(np.array([[10, 10, 50, 40], [100, 20, 180, 50]]), np.array([0, 1])),
              (np.array([[30, 30, 90, 60]]), np.array([0]))]
    perfect = [(b, c, np.ones(len(c))) for b, c in truths]
    rep = detection_report(perfect, truths, ("steel", "pipe"), 0.5)
    assert rep["map50"] == 1.0 and rep["map50_95"] == 1.0 and rep["precision"] == 1.0 and rep["recall"] == 1.0
    assert rep["one_to_one_iou30"]["class_accuracy"] == 1.0
    whole = [(np.array([[0, 0, 800, 256]]), np.array([c]), np.array([0.9])) for c in (0, 1)]
    assert average_precision(whole, truths, 2, 0.5)["mean"] == 0.0
    assert one_to_one(whole, truths, 0.5, 0.3)["recall"] == 0.0


def test_metrics_known_partial_case():
    truths = [(np.array([[0, 0, 10, 10], [20, 0, 30, 10]]), np.array([0, 0]))]
    # one hit (score 0.9), one false positive (0.8), the second truth missed
    preds = [(np.array([[0, 0, 10, 10], [50, 50, 60, 60]]), np.array([0, 0]), np.array([0.9, 0.8]))]
    ap = average_precision(preds, truths, 2, 0.5)
    assert ap["per_class"][0] == pytest.approx(0.5) and ap["per_class"][1] is None and ap["mean"] == pytest.approx(0.5)
    pr = precision_recall(preds, truths, 2, 0.85)
    assert pr["precision"] == 1.0 and pr["recall"] == 0.5
    # a box of the wrong class matched class-agnostically at IoU >= 0.3
    o = one_to_one([(np.array([[0, 0, 10, 12]]), np.array([1]), np.array([0.7]))], truths, 0.5, 0.3)
    assert o["recall"] == 0.5 and o["precision"] == 1.0 and o["class_accuracy"] == 0.0


def test_miss_breakdown_names_why_each_label_is_missed():
    """Five steel labels on one image: one found, one whose good box scores under the threshold,
    one whose best box is loose (IoU 0.4), one whose box another label took, one with nothing near;
    a pipe label with a steel box on it is missed ('none' for its class)."""
    from pipelines.detector.metrics import miss_breakdown

    truths = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10], [60, 0, 70, 10], [61, 0, 71, 10],
                       [100, 0, 110, 10], [120, 0, 130, 10]], float)
    tcls = np.array([0, 0, 0, 0, 0, 0, 1])
    boxes = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 45, 8], [60.5, 0, 70.5, 10], [120, 0, 130, 10]], float)
    scores = np.array([0.9, 0.3, 0.8, 0.7, 0.9])
    classes = np.array([0, 0, 0, 0, 0])
    m = miss_breakdown([(boxes, classes, scores)], [(truths, tcls)], score_threshold=0.5)
    assert (m["truths"], m["found"]) == (7, 2)  # label 0 and one of the pair at 60-71
    assert (m["under_threshold"], m["taken"], m["loose"], m["none"]) == (1, 1, 1, 2)
    reasons = {(x["class"], x["reason"]) for x in m["misses"]}
    assert reasons == {(0, "under_threshold"), (0, "taken"), (0, "loose"), (0, "none"), (1, "none")}
    pr = precision_recall([(boxes, classes, scores)], [(truths, tcls)], 2, score_threshold=0.5)
    assert m["found"] == round(pr["recall"] * m["truths"])


def test_box_side_errors_measures_each_side_of_the_matched_pairs():
    """Two labels 20 x 10 px: one box whose right side is 4 px (0.2 of the width) too far out, one
    whose bottom is 2 px (0.2 of the height) short; a third box under the threshold and a fourth
    of the wrong class are not pairs."""
    from pipelines.detector.metrics import box_side_errors

    truths = np.array([[0, 0, 20, 10], [40, 0, 60, 10]], float)
    tcls = np.array([0, 0])
    boxes = np.array([[0, 0, 24, 10], [40, 0, 60, 8], [0, 0, 20, 10], [40, 0, 60, 10]], float)
    scores = np.array([0.9, 0.8, 0.2, 0.95])
    classes = np.array([0, 0, 0, 1])
    e = box_side_errors([(boxes, classes, scores)], [(truths, tcls)], score_threshold=0.5)
    assert e["pairs"] == 2
    np.testing.assert_allclose(e["errors"], [[0, 0, 0.2, 0], [0, 0, 0, -0.2]], atol=1e-12)
    assert e["right"]["mean"] == pytest.approx(0.1) and e["bottom"]["mean"] == pytest.approx(-0.1)
    assert e["left"]["sd"] == 0 and e["right"]["mean_abs"] == pytest.approx(0.1)
    assert e["iou_mean"] == pytest.approx((200 / 240 + 160 / 200) / 2)
    none = box_side_errors([(boxes, classes, scores)], [(truths, tcls)], score_threshold=0.99)
    assert none["pairs"] == 0 and none["left"] is None and none["iou_mean"] is None


def test_targets_encode_decode_round_trip():
    boxes = np.array([[40.0, 20.0, 120.0, 52.0], [200.0, 60.0, 240.0, 84.0]])
    classes = np.array([0, 1])
    t = encode_targets(boxes, classes, 2, 64, 80)
    assert t["heatmap"].max() == 1.0 and t["mask"].sum() == 2
    got, cls, scores = decode(_logit(t["heatmap"]), t["size"], t["offset"], 0.5, image_shape=(256, 320))
    order = np.argsort(got[:, 0])
    np.testing.assert_allclose(got[order], boxes, atol=1e-6)
    assert list(cls[order]) == [0, 1] and np.all(scores > 0.99)


def test_numpy_forward_equals_torch():
    torch = pytest.importorskip("torch")
    from pipelines.detector.network import CenterNet
    from pipelines.detector.numpy_net import export_weights, forward

    torch.manual_seed(0)
    net = CenterNet()
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
    net.eval()
    x = np.random.default_rng(0).normal(size=(256, 96)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.from_numpy(x)[None, None])
    out = forward(export_weights(net.state_dict()), x)
    for k in ("heatmap", "size", "offset"):
        assert np.abs(out[k] - ref[k][0].numpy()).max() < 1e-4 * max(1.0, float(ref[k].abs().max()))


def test_wall_label_box_matches_a_hyperbola_of_known_extent():
    """One pipe in a homogeneous wall: the box ends where the echo is box_delay_periods late."""
    import math

    from pipelines.config import WallConfig
    from pipelines.physics.constants import C0
    from pipelines.scenes.walls import WallObject, WallSpec, wall_truth

    cfg = WallConfig()
    eps = 6.25  # v = c / 2.5
    spec = WallSpec(scene_id=0, seed=1, split="train", wall="concrete", thickness=0.2, wall_eps=eps,
                    wall_sigma=0.01, plaster_thickness=0.0, plaster_eps=eps, tile_thickness=0.0, tile_eps=eps,
                    mortar_spacing=0.0, mortar_eps=eps, antenna_gap=0.0, line_length=1.0, trace_spacing=0.01,
                    objects=(WallObject("pvc", 0.5, 0.05, 0.02, 3.0),))
    (t,) = wall_truth(spec, cfg)
    v, f, r = C0 / 2.5, cfg.frequency, 0.01
    apex = math.sqrt(2) / f + 2 * 0.05 / v
    assert t.label == 1 and t.apex_time == pytest.approx(apex, rel=1e-9)
    u = t.x1 - 0.5
    edge = math.sqrt(2) / f + 2 * (math.sqrt(0.06 ** 2 + u ** 2) - r) / v
    assert edge - apex == pytest.approx(cfg.box_delay_periods / f, rel=1e-6)
    assert t.x0 == pytest.approx(0.5 - u) and t.t0 == pytest.approx(apex - cfg.box_above_periods / f)
    assert t.t1 == pytest.approx(edge + cfg.box_below_periods / f)
    # rendered: the box in pixels is the box in metres / column spacing and seconds / dt
    from pipelines.detector.render import RenderRanges, render_record

    n = 101
    traces = np.zeros((n, 272), np.float32)
    traces[:, 60] = 1.0
    dt = cfg.time_window / cfg.n_samples
    fixed = RenderRanges(column_spacing=(0.002, 0.002))
    img, px, cls = render_record(traces, 0.01, dt, np.array([[t.x0, t.t0, t.x1, t.t1]]), np.array([1]),
                                 np.random.default_rng(0), fixed)
    assert img.dtype == np.uint8 and img.shape == (256, 501) and list(cls) == [1]
    assert px[0, 0] == pytest.approx(t.x0 / 0.002) and px[0, 2] == pytest.approx(t.x1 / 0.002)
    assert px[0, 3] - px[0, 1] == pytest.approx((t.t1 - t.t0) / dt)


def _synthetic_record(rng, n_traces=80, spacing=0.01):
    """A hand-made line: a few Ricker hyperbolas of known boxes (no FDTD)."""
    dt = 8.5e-9 / 272
    t = np.arange(272) * dt
    x = np.arange(n_traces) * spacing
    traces = np.zeros((n_traces, 272))
    boxes, classes = [], []
    f = 1.6e9
    traces += np.exp(-((t - 1.0e-9) * f * 2) ** 2)[None, :] * 3  # direct wave
    for k in range(3):
        x0 = rng.uniform(0.1, x[-1] - 0.1)
        t0 = rng.uniform(2e-9, 5e-9)
        tt = np.sqrt(t0 ** 2 + (2 * (x - x0) / 1.2e8) ** 2)
        arg = (np.pi * f * (t[None, :] - tt[:, None])) ** 2
        traces += (1 - 2 * arg) * np.exp(-arg)
        u = 0.06
        boxes.append([x0 - u, t0 - 0.3e-9, x0 + u, np.sqrt(t0 ** 2 + (2 * u / 1.2e8) ** 2) + 0.3e-9])
        classes.append(k % 2)
    return {"traces": traces.astype(np.float32), "spacing": spacing, "dt": dt, "boxes_m": np.array(boxes),
            "classes": np.array(classes), "scene_id": 0, "split": "train"}


def test_tiny_training_run_learns_and_exports(tmp_path):
    pytest.importorskip("torch")
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector, save_detector
    from pipelines.detector.numpy_net import export_weights
    from pipelines.config import DetectorConfig
    from pipelines.detector.train import DetectorRun, SimSource, train_detector

    rng = np.random.default_rng(0)
    source = SimSource([_synthetic_record(rng) for _ in range(4)])
    cfg = DetectorRun(DetectorConfig(batch_size=4, crop_width=128, eval_every=30, threads=1), steps=30,
                      learning_rate=3e-3, seed=0)
    model, history = train_detector(source, cfg)
    assert len(history) == 1 and history[0]["step"] == 30 and np.isfinite(history[0]["heatmap"])
    path = save_detector(tmp_path / "m.npz", export_weights(model.state_dict()),
                         {"classes": ["steel", "pipe"], "score_threshold": 0.01, "width": 48})
    m = load_detector(path)
    img = source.draw(np.random.default_rng(5))[0]
    det = detect_image(m, img)
    assert det.boxes.shape[1] == 4 and np.all(det.scores >= 0.01)
    assert np.all(det.boxes[:, 2] <= img.shape[1]) and np.all(det.boxes[:, 3] <= 256)


def test_model_file_of_the_wrong_kind_is_refused(tmp_path):
    from pipelines.artefacts import ArtefactError
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector

    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(ArtefactError, match="not an acgpr detector model"):
        load_detector(other)
    pt = tmp_path / "model.pt"
    pt.write_bytes(b"\x80\x02not a model")
    with pytest.raises(ArtefactError, match="not an acgpr detector model"):
        load_detector(pt)
    with pytest.raises(ArtefactError, match="no such detector model"):
        load_detector(tmp_path / "missing.npz")


def _cli(*args, cwd=None):
    return run_cli(*args, cwd=cwd)


needs_shipped = pytest.mark.skipif(
    not (Path(__file__).resolve().parents[1] / "pipelines" / "detector" / "models" / "pgpr_centernet.npz").exists(),
    reason="no shipped detector model in this checkout")


@needs_shipped
def test_detect_cli_on_a_pgpr_image_with_the_shipped_model(tmp_path):
    from pipelines.detector.pgpr import read_labels

    r = _cli("detect", str(PGPR_IMAGE), "--json", "-o", str(tmp_path / "o.png"))
    assert r.returncode == 0, r.stderr
    obj = json.loads(r.stdout)
    (res,) = obj["results"]
    assert (tmp_path / "o.png").exists() and res["shape"] == [395, 256]
    boxes = np.array([[b["x0"], b["y0"], b["x1"], b["y1"]] for b in res["boxes"]])
    assert all(b["class"] in ("steel", "pipe") and 0 <= b["score"] <= 1 for b in res["boxes"])
    truth, _ = read_labels(PGPR_IMAGE.with_suffix(".txt"), 395, 256)
    found = (iou_matrix(truth, boxes) >= 0.3).any(axis=1) if len(boxes) else np.zeros(len(truth), bool)
    assert found.mean() >= 0.5  # at least half of the labelled hyperbolas found


@needs_shipped
def test_detect_cli_bad_inputs(tmp_path):
    import cv2

    good = tmp_path / "dir" / "a_good.png"
    good.parent.mkdir()
    cv2.imwrite(str(good), cv2.imread(str(PGPR_IMAGE), cv2.IMREAD_GRAYSCALE))
    colour = tmp_path / "colour.png"
    cv2.imwrite(str(colour), np.dstack([np.zeros((64, 64), np.uint8), np.full((64, 64), 255, np.uint8),
                                        np.zeros((64, 64), np.uint8)]))
    deep = tmp_path / "deep.png"
    cv2.imwrite(str(deep), np.zeros((64, 64), np.uint16))
    tiny = tmp_path / "tiny.png"
    cv2.imwrite(str(tiny), np.zeros((4, 4), np.uint8))
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    text = tmp_path / "notes.png"
    text.write_text("not an image at all\n")
    for path, what in ((deep, "uint16"), (tiny, "too small"), (empty, "not a readable image"),
                       (text, "not a readable image")):
        r = _cli("detect", str(path), "--no-overlay")
        assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr, (what, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1
    r = _cli("detect", str(colour), "--no-overlay")          # colour is read as its luminance, with a warning
    assert r.returncode == 0 and "warning:" in r.stderr and "luminance" in r.stderr, r.stderr
    (good.parent / "b_broken.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    r = _cli("detect", str(good.parent), "--json", "--no-overlay")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    obj = json.loads(r.stdout)
    assert [Path(x["file"]).name for x in obj["results"]] == ["a_good.png"]
    assert [Path(x["file"]).name for x in obj["errors"]] == ["b_broken.png"]
    bad_model = tmp_path / "wrong.npz"
    np.savez(bad_model, x=np.zeros(2))
    r = _cli("detect", str(good), "--model", str(bad_model))
    assert r.returncode == 2 and "not an acgpr detector model" in r.stderr


def test_bscan_image_resamples_to_the_trained_geometry_and_maps_back():
    from pipelines.detector.geometry import bscan_image

    # a 400 MHz record: 8 ns x sqrt(1.6 GHz / 400 MHz) = 16 ns of it fill the 256 rows, and
    # 1.4 mm x 2 = 2.8 mm of line one column
    dt, spacing, f = 0.1e-9, 0.02, 400e6
    b = np.random.default_rng(0).normal(size=(500, 512)).astype(np.float32)
    img, m = bscan_image(b, dt, spacing, f)
    assert img.dtype == np.uint8 and img.shape == (256, round(500 * 0.02 / 0.0028))
    assert m.samples_per_row == pytest.approx(16e-9 / dt / 256)
    assert m.traces_per_column == pytest.approx(500 / img.shape[1])
    back = m.to_file(np.array([[10.0, 20.0, 30.0, 40.0]]))
    np.testing.assert_allclose(back[0], [10 * m.traces_per_column, 20 * m.samples_per_row,
                                         30 * m.traces_per_column, 40 * m.samples_per_row])
    short, m2 = bscan_image(b[:, :100], dt, spacing, f)  # a record shorter than the window
    assert short.shape[0] == 256 and np.all(short[int(256 * 100 / 160) + 2:] == 128)


FIELD = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "field"


@needs_shipped
@pytest.mark.skipif(not (FIELD / "gssi" / "FILE____032.DZT").exists(), reason="no ../shared field files")
def test_detect_cli_on_a_real_dzt_reports_boxes_in_the_files_indices(tmp_path):
    r = _cli("detect", str(FIELD / "gssi" / "FILE____032.DZT"), "--json", "-o", str(tmp_path / "d.png"))
    assert r.returncode == 0, r.stderr
    (res,) = json.loads(r.stdout)["results"]
    assert res["kind"] == "field:dzt" and res["shape"] == [1040, 512] and res["frequency"] == 4e8
    for b in res["boxes"]:
        assert 0 <= b["trace0"] < b["trace1"] <= 1040 and 0 <= b["sample0"] < b["sample1"] <= 512
    assert (tmp_path / "d.png").exists()


def test_flip_merge_of_an_image_and_its_mirror_gives_the_same_boxes():
    from pipelines.detector.targets import merge_flipped

    W = 320
    # centres off the cell boundaries (a real network's heads are smooth around a centre; exact
    # targets are not, and a centre on a boundary lands one cell over in the mirror)
    boxes = np.array([[41.0, 20.0, 121.0, 52.0], [201.0, 60.0, 243.0, 84.0]])
    mirrored = np.column_stack([W - boxes[:, 2], boxes[:, 1], W - boxes[:, 0], boxes[:, 3]])

    def heads(b):
        t = encode_targets(b, np.array([0, 1]), 2, 64, W // 4)
        return {"heatmap": _logit(t["heatmap"]), "size": t["size"], "offset": t["offset"]}

    merged = merge_flipped(heads(boxes), heads(mirrored))
    got, cls, _ = decode(merged["heatmap"], merged["size"], merged["offset"], 0.5, image_shape=(256, W))
    order = np.argsort(got[:, 0])
    np.testing.assert_allclose(got[order], boxes, atol=1e-6)
    assert list(cls[order]) == [0, 1]


@needs_shipped
def test_pgpr_benchmark_script_scores_a_split(tmp_path):
    import shutil
    import sys

    for sub in ("images", "labels"):
        (tmp_path / "val" / sub).mkdir(parents=True)
    shutil.copy(PGPR_IMAGE, tmp_path / "val" / "images" / PGPR_IMAGE.name)
    shutil.copy(PGPR_IMAGE.with_suffix(".txt"), tmp_path / "val" / "labels" / PGPR_IMAGE.with_suffix(".txt").name)
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_detector_pgpr.py"
    r = subprocess.run([sys.executable, str(script), "--root", str(tmp_path), "--json"], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["images"] == 1 and rep["split"] == "val"
    assert rep["one_to_one_iou30"]["recall"] >= 0.5 and 0 <= rep["map50"] <= 1
    sides = rep["box_side_errors"]
    assert sides["pairs"] >= 1 and 0.5 <= sides["iou_mean"] <= 1 and abs(sides["bottom"]["mean"]) < 1
    r = subprocess.run([sys.executable, str(script), "--root", str(tmp_path), "--box-errors"], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and f"{sides['pairs']} pairs" in r.stdout and "  bottom  mean" in r.stdout, r.stderr
    r = subprocess.run([sys.executable, str(script), "--root", str(tmp_path), "--split", "test"], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr


def _one_image_pgpr_root(root: Path) -> Path:
    """A P-GPR root whose train and val splits each hold the one labelled fixture image."""
    import shutil

    fixture = Path(__file__).parent / "data" / "pgpr"
    for split in ("train", "val"):
        for sub, suffix in (("images", ".png"), ("labels", ".txt")):
            (root / split / sub).mkdir(parents=True)
            shutil.copy(fixture / f"IECAS_0090{suffix}", root / split / sub)
    return root


def test_train_detector_is_a_stage_like_the_others(tmp_path):
    """``acgpr train-detector`` through its real entry point on a miniature: two simulated wall
    lines and a P-GPR root of one labelled fixture image in train and val. The stage writes a
    model the shipped loader reads and runs, its metrics name every experiment, and a second
    call is current; the soil family is refused naming the wall family."""
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector
    from pipelines.stages import STAGES, RUN_STAGES

    _one_image_pgpr_root(tmp_path / "pgpr")
    data = tmp_path / "data"
    base = ("--preset", "pgpr", "--run", "p", "--data-dir", str(data), "--no-progress")
    r = run_cli("generate", *base, "--set", "walls.n_scenes=2", "--set", "walls.line_length=(0.5,0.6)")
    assert r.returncode == 0, r.stderr[-2000:]
    train = (*base, "--set", "walls.n_scenes=2", "--set", "walls.line_length=(0.5,0.6)",
             "--set", "detector.pretrain_steps=3", "--set", "detector.finetune_steps=3",
             "--set", "detector.eval_every=3", "--set", "detector.batch_size=2",
             "--set", "detector.experiments=false", "--set", f"detector.pgpr_root={tmp_path / 'pgpr'}")
    r = run_cli("train-detector", *train)
    assert r.returncode == 0, r.stderr[-2000:]
    out = data / "p" / "detector"
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"sim_only", "sim_then_real"} <= set(metrics["experiments"])
    for e in metrics["experiments"].values():
        assert 0.0 <= e["val"]["map50"] <= 1.0 and 0.0 <= e["val"]["recall"] <= 1.0
    model = load_detector(out / "model.npz")
    image = np.full((256, 320), 128, dtype=np.uint8)
    det = detect_image(model, image, score_threshold=0.0, max_boxes=5)
    assert 1 <= len(det.boxes) <= 5 and np.all((det.scores >= 0) & (det.scores <= 1))
    assert model.meta["box_nms_iou"] == 0.7 and _no_overlap(det, 0.7)
    assert "skipped (current)" in run_cli("train-detector", *train).stdout
    r = run_cli("train-detector", "--preset", "smoke", "--run", "p", "--data-dir", str(data), "--no-progress")
    assert r.returncode == 2 and "wall" in r.stderr and "Traceback" not in r.stderr
    names = [s.name for s in STAGES]
    assert "train-detector" in names and "train-detector" not in [s.name for s in RUN_STAGES]


def test_the_long_preset_trains_on_real_labels_alone_without_a_wall_dataset(tmp_path):
    """``acgpr train-detector --preset pgpr-long`` (a miniature of it): no ``generate`` first, the
    dense head with every augmentation, the model file says its head and its card names the
    schedule; real-only fractions when experiments are on."""
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector

    _one_image_pgpr_root(tmp_path / "pgpr")
    data = tmp_path / "data"
    r = run_cli("train-detector", "--preset", "pgpr-long", "--run", "long", "--data-dir", str(data), "--no-progress",
                "--set", "detector.finetune_steps=4", "--set", "detector.eval_every=2", "--set",
                "detector.batch_size=2", "--set", "detector.experiments=true", "--set", "detector.real_fractions=[0.5]",
                "--set", "detector.instrument_lines=1",
                "--set", f"detector.pgpr_root={tmp_path / 'pgpr'}")
    assert r.returncode == 0, r.stderr[-2000:]
    out = data / "long" / "detector"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["shipped"] == "real_only" and set(metrics["experiments"]) == {"real_only", "real_only_0.5", "entropy"}
    model = load_detector(out / "model.npz")
    assert model.meta["box_head"] == "dense" and "ltrb.w" in model.weights and "size.w" not in model.weights
    det = detect_image(model, np.full((256, 320), 128, dtype=np.uint8), score_threshold=0.0, max_boxes=3)
    assert 1 <= len(det.boxes) <= 3 and _no_overlap(det, model.meta["box_nms_iou"])
    card = (out / "model_card.md").read_text()
    assert "No simulation" in card and "4 steps" in card and "EMA 0.999" in card
    assert "1 simulated lab-slab rebar rows" in card and model.meta["training"]["instrument_lines"] == 1
    assert (out / "instrument_lines_1_seed0.npz").exists()  # kept for the next training in this directory
    assert not (data / "long" / "scenes").exists()
    # --rescore: scored again without training; the model keeps its weights and the stage stays current
    args = ("train-detector", "--preset", "pgpr-long", "--run", "long", "--data-dir", str(data), "--no-progress",
            "--set", "detector.finetune_steps=4", "--set", "detector.eval_every=2", "--set",
            "detector.batch_size=2", "--set", "detector.experiments=true", "--set", "detector.real_fractions=[0.5]",
            "--set", "detector.instrument_lines=1", "--set", f"detector.pgpr_root={tmp_path / 'pgpr'}")
    r = run_cli(*args, "--rescore")
    assert r.returncode == 0 and "re-scored: threshold" in r.stdout, r.stderr[-2000:]
    again = load_detector(out / "model.npz")
    assert all(np.array_equal(again.weights[k], model.weights[k]) for k in model.weights)
    after = json.loads((out / "metrics.json").read_text())
    assert after["rescored"]["box_nms_iou"] == 0.7 and after["score_threshold"] == again.meta["score_threshold"]
    assert "Re-scored without retraining" in (out / "model_card.md").read_text()
    assert "skipped (current)" in run_cli(*args).stdout
    r = run_cli("train-detector", "--preset", "pgpr-long", "--run", "none", "--data-dir", str(data), "--rescore")
    assert r.returncode == 2 and "no trained detector stage to re-score" in r.stderr and "Traceback" not in r.stderr


def _no_overlap(det, iou: float) -> bool:
    """No two boxes of one class overlap by IoU >= ``iou`` (what the box suppression leaves)."""
    o = iou_matrix(det.boxes, det.boxes)
    same = det.classes[:, None] == det.classes[None, :]
    return not np.any((o >= iou) & same & ~np.eye(len(det.boxes), dtype=bool))


def test_per_class_box_suppression_drops_overlapping_boxes_of_a_class_only():
    from pipelines.detector.boxes import nms_per_class

    boxes = np.array([[0, 0, 10, 10], [0.5, 0, 10.5, 10], [0, 0, 10, 10], [30, 0, 40, 10], [3, 0, 13, 10]], float)
    classes = np.array([0, 0, 1, 0, 0])
    scores = np.array([0.6, 0.9, 0.5, 0.4, 0.8])
    keep = nms_per_class(boxes, classes, scores, 0.7)
    # box 1 (0.9) suppresses box 0 (IoU 0.905) but not box 4 (IoU 0.60); the pipe box and the far box stay
    assert list(keep) == [1, 4, 2, 3]
    assert list(nms_per_class(boxes, classes, scores, 0.5)) == [1, 2, 3]
    assert nms_per_class(np.zeros((0, 4)), np.zeros(0, int), np.zeros(0), 0.7).size == 0


def test_the_arms_table_merges_runs_and_pairs_each_arm_with_the_base(capsys):
    """benchmarks/detector_arms.py --merge: runs of several files joined by arm (a run kept once),
    and each arm's difference to the base taken on the same fold and seed."""
    from cli import load_benchmark

    arms = load_benchmark("detector_arms")

    def run(fold, seed, held, val):
        return {"fold": fold, "seed": seed, "steps": 10, "seconds": 1.0,
                "fold_score": {"map50": held, "map50_95": held / 2}, "val": {"map50": val, "map50_95": val / 2}}

    a = {"base": {"sets": {}, "runs": [run(0, 0, 0.5, 0.7)]}, "x": {"sets": {"k": "1"}, "runs": [run(0, 0, 0.6, 0.8)]}}
    b = {"base": {"sets": {}, "runs": [run(1, 1, 0.9, 0.7), run(0, 0, 0.0, 0.0)]},
         "x": {"sets": {"k": "1"}, "runs": [run(1, 1, 0.8, 0.9)]}}
    merged = arms.merge_results([a, b])
    assert [r["fold_score"]["map50"] for r in merged["base"]["runs"]] == [0.5, 0.9]  # the duplicate (0, 0) dropped
    arms.print_table(merged, 10)
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| x |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "2" and cells[7] == "0.000 +- 0.141 (2)" and cells[8] == "0.000 +- 0.071"
    assert cells[9] == "0.150 +- 0.071" and cells[10] == "0.075 +- 0.035"
    arms.print_table(merged, 10, reference="x")  # differences to another arm: base - x on the same pairs
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| base |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[7] == "0.000 +- 0.141 (2)" and cells[9] == "-0.150 +- 0.071"


def test_the_score_threshold_is_the_middle_of_a_tied_run_of_best_f1():
    """One hyperbola found at score 0.49 and one stray box at 0.21: every threshold from 0.225
    to 0.475 gives F1 = 1 (the stray box dropped, the hit kept); the choice is that run's middle,
    0.35, not its lower edge. A unique best stays where it is."""
    from pipelines.stages.train_detector import choose_threshold

    truth = [(np.array([[10.0, 10.0, 50.0, 40.0]]), np.array([0]))]
    preds = [(np.array([[10.0, 10.0, 50.0, 40.0], [100.0, 10.0, 140.0, 40.0]]), np.array([0, 0]),
              np.array([0.49, 0.21]))]
    assert choose_threshold(preds, truth) == pytest.approx(0.35)
    grid = np.array([0.1, 0.3, 0.5, 0.7])
    assert choose_threshold(preds, truth, grid) == pytest.approx(0.3)
    miss = [(np.array([[100.0, 10.0, 140.0, 40.0]]), np.array([0]), np.array([0.6]))]
    assert choose_threshold(miss, truth) == pytest.approx(0.05)  # nothing right anywhere: the lowest
