"""The detector's mAP cross-checked against pycocotools (the ``test`` extra) on the same
predictions: a synthetic set with known boxes and scored predictions (several images, two
classes, misses, duplicates, false positives, tied scores, an image with more than 100
detections), a hand-computed case that shows the one difference between the project's
all-points AP and COCO's 101-point AP, and the shipped model on a few P-GPR val images
(skipped when ../shared/datasets/p-gpr is absent)."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest

from pipelines.detector.metrics import average_precision, coco_map, detection_report

pytest.importorskip("pycocotools")

PGPR = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "p-gpr"
SHIPPED = Path(__file__).resolve().parents[1] / "pipelines" / "detector" / "models" / "pgpr_centernet.npz"


def pycocotools_map(preds, truths, n_classes: int) -> tuple[float, float]:
    """(mAP@0.5, mAP@[0.5:0.95]) of pycocotools' COCOeval (bbox, area "all", maxDets 100):
    its stats[1] and stats[0]. Boxes (x0, y0, x1, y1) become COCO's (x, y, w, h); image i is
    id i + 1, class c category c + 1."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    images, anns, dets = [], [], []
    for i, ((pb, pc, ps), (tb, tc)) in enumerate(zip(preds, truths), 1):
        images.append({"id": i, "width": 2000, "height": 2000})
        for b, c in zip(np.asarray(tb, dtype=float).reshape(-1, 4), tc):
            w, h = b[2] - b[0], b[3] - b[1]
            anns.append({"id": len(anns) + 1, "image_id": i, "category_id": int(c) + 1,
                         "bbox": [b[0], b[1], w, h], "area": w * h, "iscrowd": 0})
        for b, c, s in zip(np.asarray(pb, dtype=float).reshape(-1, 4), pc, ps):
            dets.append({"image_id": i, "category_id": int(c) + 1, "score": float(s),
                         "bbox": [b[0], b[1], b[2] - b[0], b[3] - b[1]]})
    gt = COCO()
    gt.dataset = {"images": images, "annotations": anns,
                  "categories": [{"id": k + 1, "name": f"c{k}"} for k in range(n_classes)]}
    with contextlib.redirect_stdout(io.StringIO()):
        gt.createIndex()
        ev = COCOeval(gt, gt.loadRes(dets), "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return float(ev.stats[1]), float(ev.stats[0])


def synthetic_set(seed: int = 3, n_images: int = 7):
    """Known boxes and scored predictions: per truth a jittered detection (80 %), sometimes a
    lower-scored duplicate or one of the wrong class, misses (20 %), random false positives;
    scores rounded to 0.05 so that ties occur; image 0 also gets 130 weak false positives of
    class 0 and 5 weak hits (COCO keeps only the 100 best of a class in an image)."""
    rng = np.random.default_rng(seed)
    preds, truths = [], []
    for i in range(n_images):
        n = int(rng.integers(1, 6))
        xy = rng.uniform(0, 1500, (n, 2))
        wh = rng.uniform(30, 200, (n, 2))
        tb, tc = np.hstack([xy, xy + wh]), rng.integers(0, 2, n)
        pb, pc, ps = [], [], []
        for b, c in zip(tb, tc):
            if rng.random() < 0.8:
                jitter = rng.normal(0, 0.12, 4) * np.r_[b[2] - b[0], b[3] - b[1], b[2] - b[0], b[3] - b[1]]
                pb.append(b + jitter), pc.append(c), ps.append(rng.uniform(0.3, 1.0))
                if rng.random() < 0.3:                                   # a duplicate, scored lower
                    pb.append(b + jitter / 2), pc.append(c), ps.append(ps[-1] * 0.7)
                if rng.random() < 0.15:                                  # the wrong class
                    pb.append(b), pc.append(1 - c), ps.append(rng.uniform(0.1, 0.6))
        for _ in range(int(rng.integers(0, 4))):                         # false positives
            x, y = rng.uniform(0, 1700, 2)
            pb.append([x, y, x + 80, y + 60]), pc.append(int(rng.integers(0, 2))), ps.append(rng.uniform(0, 0.9))
        if i == 0:
            for k in range(130):
                pb.append([1800 + k, 1800, 1850 + k, 1850]), pc.append(0), ps.append(0.2)
            for b in tb[:5]:
                pb.append(b), pc.append(0), ps.append(0.05)
        preds.append((np.array(pb, dtype=float).reshape(-1, 4), np.array(pc, dtype=int),
                      np.round(np.array(ps, dtype=float) * 20) / 20))
        truths.append((tb, tc))
    return preds, truths


def test_coco_interpolation_equals_pycocotools_on_a_synthetic_set():
    preds, truths = synthetic_set()
    assert sum(len(p[0]) for p in preds) > 150 and {0, 1} <= set(np.concatenate([t[1] for t in truths]))
    theirs = pycocotools_map(preds, truths, 2)
    ours = coco_map(preds, truths, 2)
    np.testing.assert_allclose(ours, theirs, atol=1e-9)
    rep = detection_report(preds, truths, ("steel", "pipe"), 0.5)
    assert (rep["map50_coco"], rep["map50_95_coco"]) == pytest.approx(theirs, abs=1e-9)
    for seed in (5, 11, 17):                                             # more draws, to three decimals
        p, t = synthetic_set(seed)
        assert np.allclose(coco_map(p, t, 2), pycocotools_map(p, t, 2), atol=5e-4)


def test_all_points_and_coco_differ_by_the_interpolation_only():
    """One class, two truths, detections hit (0.9), miss (0.8), hit (0.7): the precision-recall
    steps are (0.5, 1) and (1, 2/3). All-points AP is their area, 0.5 x 1 + 0.5 x 2/3; COCO reads
    the monotone precision at the 101 recalls 0, 0.01, ..., 1: 51 of them at 1, 50 at 2/3."""
    truths = [(np.array([[0, 0, 10, 10], [20, 0, 30, 10]]), np.array([0, 0]))]
    preds = [(np.array([[0, 0, 10, 10], [50, 50, 60, 60], [20, 0, 30, 10]]), np.array([0, 0, 0]),
              np.array([0.9, 0.8, 0.7]))]
    all_points = average_precision(preds, truths, 1, 0.5)["mean"]
    coco = average_precision(preds, truths, 1, 0.5, "coco")["mean"]
    assert all_points == pytest.approx(0.5 + 0.5 * 2 / 3) and coco == pytest.approx((51 + 50 * 2 / 3) / 101)
    assert pycocotools_map(preds, truths, 1)[0] == pytest.approx(coco, abs=1e-12)
    # with at most 100 detections per class and image, swapping the interpolation is the whole gap
    preds2, truths2 = synthetic_set(seed=8)
    preds2 = [(b[:100], c[:100], s[:100]) for b, c, s in preds2]
    assert len(preds2[0][0]) == 100
    assert coco_map(preds2, truths2, 2)[0] == pytest.approx(pycocotools_map(preds2, truths2, 2)[0], abs=1e-9)
    with pytest.raises(ValueError, match="interpolation"):
        average_precision(preds, truths, 1, 0.5, "eleven_point")


@pytest.mark.skipif(not (PGPR / "val" / "images").is_dir() or not SHIPPED.exists(),
                    reason="P-GPR is not in shared/datasets (a user's clone) or no shipped model")
def test_shipped_model_on_pgpr_val_images_against_pycocotools():
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector
    from pipelines.detector.pgpr import PgprImage, read_labels
    from pipelines.readers.pgpr import read_gray_image

    model = load_detector(None)
    paths = sorted((PGPR / "val" / "images").glob("*.png"))[::7][:8]     # 8 images spread over both devices
    images = []
    for p in paths:
        img = read_gray_image(p)
        boxes, classes = read_labels(PGPR / "val" / "labels" / f"{p.stem}.txt", img.shape[1], img.shape[0])
        images.append(PgprImage(img, boxes, classes, p.stem, p.stem.split("_")[0]))
    preds = []
    for im in images:
        d = detect_image(model, im.image, 0.01)
        preds.append((d.boxes, d.classes, d.scores))
    truths = [(im.boxes, im.classes) for im in images]
    theirs = pycocotools_map(preds, truths, 2)
    rep = detection_report(preds, truths, ("steel", "pipe"), model.score_threshold)
    assert abs(rep["map50_coco"] - theirs[0]) < 1e-3 and abs(rep["map50_95_coco"] - theirs[1]) < 1e-3
    assert abs(rep["map50"] - theirs[0]) < 0.05                        # all-points: close, not equal
