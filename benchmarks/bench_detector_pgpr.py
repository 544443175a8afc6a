"""P-GPR's detection metrics for a learned detector model on one split, beside P-GPR's own
published baselines (its README: test split, COCO-pretrained detectors).

    python benchmarks/bench_detector_pgpr.py                      # the shipped model on val
    python benchmarks/bench_detector_pgpr.py --split train --model data/pgpr/detector/model.npz
    python benchmarks/bench_detector_pgpr.py --json               # one JSON object
    python benchmarks/bench_detector_pgpr.py --resample 0.25 0.5 1 2 4             # val resampled along the line
    python benchmarks/bench_detector_pgpr.py --resample 0.25 4 --tta-scales 0.5 1 2  # with multi-scale inference
    python benchmarks/bench_detector_pgpr.py --resample 0.25 0.5 1 2 4 --column-scale auto  # the scale search
    python benchmarks/bench_detector_pgpr.py --misses --box-errors   # why labels are missed; each side's error

Prints precision and recall at the model's score threshold and IoU 0.5, mAP@0.5 and
mAP@[0.5:0.95] (all-points, and by COCO's definition beside them), per class, the one-to-one match at IoU 0.3 with steel-vs-pipe accuracy on
the matched boxes, and the inference time per image. The root is $ACGPR_PGPR_ROOT or
shared/datasets/p-gpr beside the checkout (``--root`` names another). Do not choose
anything on the test split: the shipped model's checkpoint and threshold were chosen on val.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import sys
import time
from pathlib import Path

from pipelines.artefacts import ArtefactError
from pipelines.detector.infer import detect_image
from pipelines.detector.metrics import BOX_SIDES, box_side_errors, detection_report, miss_breakdown
from pipelines.detector.model_file import load_detector
from pipelines.vocabulary import DETECTOR_CLASSES
from pipelines.detector.pgpr import load_split
from pipelines.readers.pgpr import default_pgpr_root

#: P-GPR's README, test split, both classes: (precision, recall, mAP@0.5); COCO-pretrained.
PGPR_PUBLISHED = {"YOLOv8n": (0.880, 0.875, 0.919), "Faster R-CNN": (0.752, 0.968, 0.917),
                  "RetinaNet": (0.745, 0.947, 0.889)}


def resampled(images, factor: float):
    """``images`` (PgprImage) resampled along the line by ``factor`` (columns x factor), boxes following:
    the same lines as a radar with another trace spacing would record them."""
    import cv2

    from pipelines.detector.pgpr import PgprImage

    out = []
    for im in images:
        cols = max(8, int(round(im.image.shape[1] * factor)))
        img = cv2.resize(im.image, (cols, im.image.shape[0]),
                         interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR)
        b = np.asarray(im.boxes, dtype=np.float64).copy()
        b[:, [0, 2]] *= cols / im.image.shape[1]
        out.append(PgprImage(img, b, im.classes, im.name, im.device))
    return out


def score_split(model, images, column_scales=None, column_scale="1") -> dict:
    """detection_report of ``model`` on ``images`` (PgprImage list), with seconds per image."""
    t0 = time.perf_counter()
    preds = []
    for im in images:
        d = detect_image(model, im.image, 0.01, column_scales=column_scales,
                         column_scale=column_scale if column_scale == "auto" else float(column_scale))
        preds.append((d.boxes, d.classes, d.scores))
    seconds = time.perf_counter() - t0
    truths = [(im.boxes, im.classes) for im in images]
    rep = detection_report(preds, truths, DETECTOR_CLASSES, model.score_threshold)
    rep["seconds_per_image"] = seconds / max(1, len(images))
    rep["misses"] = miss_breakdown(preds, truths, model.score_threshold)
    for m in rep["misses"]["misses"]:
        m["image"] = images[m["image"]].name
    sides = box_side_errors(preds, truths, model.score_threshold)
    rep["box_side_errors"] = {k: v for k, v in sides.items() if k != "errors"}
    return rep


def _scales(values) -> tuple[float, ...] | None:
    return None if values is None else tuple(values)


def _fmt(v) -> str:
    return "  n/a" if v is None else f"{v:.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="val", help="P-GPR split (train, val, test)")
    ap.add_argument("--model", type=Path, default=None, help="detector model file (default: the shipped one)")
    ap.add_argument("--root", type=Path, default=None, help="P-GPR root")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--resample", type=float, nargs="+", default=None,
                    help="score the split resampled along the line by each factor (e.g. 0.25 0.5 1 2 4)")
    ap.add_argument("--tta-scales", type=float, nargs="+", default=None,
                    help="the detector's column scales, fused (detect_image's column_scales; default: the model's)")
    ap.add_argument("--misses", action="store_true", help="also print why each missed label is missed")
    ap.add_argument("--box-errors", action="store_true",
                    help="also print each side's error of the matched boxes (metrics.box_side_errors)")
    ap.add_argument("--column-scale", default="1",
                    help="resample each image along the line by this factor first, or 'auto' (the detector's "
                         "own choice, detect_image's column_scale)")
    args = ap.parse_args(argv)
    try:
        model = load_detector(args.model)
        images = load_split(args.root or default_pgpr_root(), args.split)
    except ArtefactError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.resample:
        rows = {}
        print(f"P-GPR {args.split} resampled along the line; model {model.path}; detector scales {args.tta_scales}; "
              f"column scale {args.column_scale}")
        print(f"{'factor':>7} {'mAP@0.5':>8} {'mAP@.5:.95':>10} {'precision':>9} {'recall':>7} {'s / image':>9}")
        for f in args.resample:
            r = score_split(model, resampled(images, f), _scales(args.tta_scales), args.column_scale)
            rows[f] = {k: r[k] for k in ("map50", "map50_95", "precision", "recall", "seconds_per_image")}
            print(f"{f:>7g} {_fmt(r['map50']):>8} {_fmt(r['map50_95']):>10} {_fmt(r['precision']):>9} "
                  f"{_fmt(r['recall']):>7} {r['seconds_per_image']:>9.3f}")
        if args.json:
            print(json.dumps({"split": args.split, "model": str(model.path), "tta_scales": args.tta_scales,
                              "resampled": rows}, indent=1))
        return 0
    rep = score_split(model, images, _scales(args.tta_scales), args.column_scale)
    if args.json:
        print(json.dumps({"split": args.split, "model": str(model.path), **rep}, indent=1))
        return 0
    o = rep["one_to_one_iou30"]
    print(f"P-GPR {args.split}: {rep['images']} images, model {model.path}, score threshold "
          f"{model.score_threshold:.3f}, {rep['seconds_per_image'] * 1000:.0f} ms per image")
    print(f"{'detector':<26} {'precision':>9} {'recall':>7} {'mAP@0.5':>8} {'mAP@.5:.95':>10}")
    print(f"{'acgpr (this model)':<26} {_fmt(rep['precision']):>9} {_fmt(rep['recall']):>7} "
          f"{_fmt(rep['map50']):>8} {_fmt(rep['map50_95']):>10}")
    print(f"{'acgpr, COCO definition':<26} {'':>9} {'':>7} {_fmt(rep['map50_coco']):>8} "
          f"{_fmt(rep['map50_95_coco']):>10}   (pycocotools' 101-point AP, maxDets 100)")
    for name, (p, r, m) in PGPR_PUBLISHED.items():
        print(f"{name + ' (P-GPR test)':<26} {p:>9.3f} {r:>7.3f} {m:>8.3f} {'':>10}")
    for name, c in rep["per_class"].items():
        print(f"  {name:<8} precision {_fmt(c['precision'])} recall {_fmt(c['recall'])} AP@0.5 {_fmt(c['ap50'])} "
              f"AP@[.5:.95] {_fmt(c['ap50_95'])} ({c['truths']} labels)")
    print(f"one-to-one at IoU 0.3: recall {_fmt(o['recall'])}, precision {_fmt(o['precision'])}, steel vs pipe on "
          f"matched boxes {_fmt(o['class_accuracy'])}")
    if args.misses:
        _print_misses(rep["misses"], model.score_threshold)
    if args.box_errors:
        _print_box_errors(rep["box_side_errors"])
    return 0


def _print_box_errors(e: dict) -> None:
    """Each side's signed error of the matched boxes, as a fraction of the label's width or height."""
    print(f"matched boxes at IoU 0.5: {e['pairs']} pairs, mean IoU {_fmt(e['iou_mean'])}; each side's error "
          f"(predicted - labelled) / the label's width (left, right) or height (top, bottom):")
    for side in BOX_SIDES:
        v = e[side]
        if v is not None:
            print(f"  {side:<7} mean {v['mean']:+.3f}  median {v['median']:+.3f}  sd {v['sd']:.3f}  "
                  f"mean |error| {v['mean_abs']:.3f}")


def _print_misses(m: dict, threshold: float) -> None:
    """The missed labels by reason (metrics.miss_breakdown), then one line each."""
    print(f"missed at IoU 0.5: {m['truths'] - m['found']} of {m['truths']} labels: {m['under_threshold']} with a box "
          f"of the right place scored under {threshold:.3f}, {m['taken']} whose box another label took, {m['loose']} "
          f"with a box at IoU 0.3-0.5, {m['none']} with nothing near")
    for x in sorted(m["misses"], key=lambda x: (x["reason"], x["image"])):
        print(f"  {x['image']:<12} {DETECTOR_CLASSES[x['class']]:<6} {x['reason']:<16} IoU {x['iou']:.2f} score "
              f"{x['score']:.2f}  box {x['width']:.0f} x {x['height']:.0f} px")


if __name__ == "__main__":
    raise SystemExit(main())
