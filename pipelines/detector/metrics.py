"""Detection metrics as P-GPR reports them, COCO's mAP beside them, and a one-to-one matching
at a looser IoU.

All functions take per-image lists: ``preds`` of (boxes (N, 4), classes (N,), scores (N,))
and ``truths`` of (boxes (M, 4), classes (M,)), boxes in pixels (:mod:`.boxes`).

* :func:`average_precision`: per class, predictions over all images sorted by score, each
  matched greedily to the unmatched truth of its class and image with the highest IoU >= t;
  the mean over the classes that have truths. Two definitions of AP from the same matches
  (``interpolation``):

  - ``"all_points"`` (the project's figure, ``map50`` / ``map50_95``): the area under the
    precision-recall curve after making precision monotone (precision at recall r = the best
    precision at any recall >= r), summed over every recall step: PASCAL VOC 2010+'s all-points
    AP. Every detection counts.
  - ``"coco"`` (``map50_coco`` / ``map50_95_coco``): pycocotools' ``COCOeval`` bbox AP with
    area range "all" and maxDets 100, the figures of its ``stats[1]`` and ``stats[0]``: the
    same monotone precision read at the 101 recalls 0, 0.01, ..., 1 (at each, the precision of
    the first point whose recall reaches it; 0 past the largest recall) and averaged; only the
    100 best-scoring detections of each class in each image count; among equally good truths
    the last is matched; the IoU thresholds are numpy's ``linspace(0.5, 0.95, 10)`` as COCO's.
    Area ranges do not enter: "all" admits every box.

  The two differ by the interpolation alone on images with at most 100 detections per class:
  101-point sampling of a step curve is not its area (e.g. one class, two truths, detections
  hit, miss, hit: all-points 0.5 x 1 + 0.5 x 2/3 = 0.8333, COCO (51 x 1 + 50 x 2/3) / 101 =
  0.8350). tests/test_metrics_coco.py checks "coco" against pycocotools to 1e-9.
  mAP@0.5 averages AP over classes at t = 0.5; mAP@[0.5:0.95] also over t = 0.50, 0.55, ..., 0.95.
* :func:`precision_recall`: at a score threshold and IoU t, per class and pooled.
* :func:`one_to_one`: class-agnostic matching at IoU >= t (default 0.3): recall, precision,
  and the class accuracy (steel vs pipe) on the matched pairs.
"""

from __future__ import annotations

import numpy as np

from typing import Literal

from .boxes import iou_matrix

__all__ = ["average_precision", "coco_map", "precision_recall", "one_to_one", "apex_coverage", "miss_breakdown",
           "box_side_errors", "detection_report"]

IOU_THRESHOLDS = tuple(np.round(np.arange(0.5, 0.951, 0.05), 2))
#: COCOeval's IoU thresholds, recall sampling points and detections per image and class.
COCO_IOU_THRESHOLDS = tuple(float(t) for t in np.linspace(0.5, 0.95, 10))
COCO_RECALLS = np.linspace(0.0, 1.0, 101)
COCO_MAX_DETS = 100

Interpolation = Literal["all_points", "coco"]


def _greedy_match(iou: np.ndarray, iou_t: float, coco: bool = False) -> np.ndarray:
    """The one matching every figure here rests on, for one image and class: the predictions (the
    rows of ``iou`` (D, M), in falling score) each take the unmatched truth of highest IoU >=
    ``iou_t`` (``coco``: the last of equally good ones). Returns (D,) the truth each prediction
    took, -1 for none."""
    match = np.full(iou.shape[0], -1, dtype=np.int64)
    used = np.zeros(iou.shape[1], dtype=bool)
    for k in range(iou.shape[0] if iou.shape[1] else 0):
        cand = np.where(~used, iou[k], -1.0)
        j = len(cand) - 1 - int(np.argmax(cand[::-1])) if coco else int(np.argmax(cand))
        if cand[j] >= iou_t:
            used[j], match[k] = True, j
    return match


def _match_class(preds, truths, cls: int, iou_t: float, min_score: float = -np.inf, coco: bool = False):
    """Score-sorted (scores, true-positive flags) of class ``cls`` and the number of truths.
    ``coco``: COCOeval's rules (the module doc): the 100 best detections per image, the last of
    equally good truths."""
    scores, tps, n_true = [], [], 0
    for (pb, pc, ps), (tb, tc) in zip(preds, truths):
        tsel = np.asarray(tc) == cls
        tbox = np.asarray(tb, dtype=np.float64).reshape(-1, 4)[tsel]
        n_true += int(tsel.sum())
        psel = (np.asarray(pc) == cls) & (np.asarray(ps) >= min_score)
        pbox = np.asarray(pb, dtype=np.float64).reshape(-1, 4)[psel]
        psc = np.asarray(ps, dtype=np.float64)[psel]
        order = np.argsort(-psc, kind="stable")
        if coco:
            order = order[:COCO_MAX_DETS]
        iou = iou_matrix(pbox[order], tbox) if len(tbox) else np.zeros((len(order), 0))
        scores.extend(psc[order])
        tps.extend(_greedy_match(iou, iou_t, coco) >= 0)
    scores = np.asarray(scores, dtype=np.float64)
    tps = np.asarray(tps, dtype=bool)
    order = np.argsort(-scores, kind="stable")
    return scores[order], tps[order], n_true


def _ap(tps: np.ndarray, n_true: int, interpolation: Interpolation = "all_points") -> float | None:
    """AP of score-sorted true-positive flags ``tps`` (D,) against ``n_true`` truths (module
    doc for the two interpolations); None without truths."""
    if n_true == 0:
        return None
    if tps.size == 0:
        return 0.0
    tp = np.cumsum(tps)
    fp = np.cumsum(~tps)
    recall = tp / n_true
    precision = tp / np.maximum(tp + fp, 1)
    if interpolation == "coco":
        q = np.maximum.accumulate(precision[::-1])[::-1]
        idx = np.searchsorted(recall, COCO_RECALLS, side="left")
        return float(np.where(idx < len(q), q[np.minimum(idx, len(q) - 1)], 0.0).mean())
    if interpolation != "all_points":
        raise ValueError(f"interpolation must be 'all_points' or 'coco', got {interpolation!r}")
    r = np.concatenate([[0.0], recall, [recall[-1]]])
    p = np.concatenate([[1.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    return float(np.sum((r[1:] - r[:-1]) * p[1:]))


def average_precision(preds, truths, n_classes: int, iou_t: float = 0.5,
                      interpolation: Interpolation = "all_points") -> dict:
    """AP per class at IoU ``iou_t`` and their mean over the classes that have truths;
    ``interpolation`` "all_points" (the project's) or "coco" (pycocotools', module doc)."""
    per = {}
    for c in range(n_classes):
        _, tps, n = _match_class(preds, truths, c, iou_t, coco=interpolation == "coco")
        per[c] = _ap(tps, n, interpolation)
    vals = [v for v in per.values() if v is not None]
    return {"per_class": per, "mean": float(np.mean(vals)) if vals else None}


def precision_recall(preds, truths, n_classes: int, score_threshold: float, iou_t: float = 0.5) -> dict:
    """Precision and recall of the detections scoring >= ``score_threshold`` at IoU ``iou_t``,
    per class and pooled over classes (P-GPR's "precision" and "recall" columns)."""
    per, tp_all, det_all, true_all = {}, 0, 0, 0
    for c in range(n_classes):
        _, tps, n = _match_class(preds, truths, c, iou_t, min_score=score_threshold)
        tp, det = int(tps.sum()), int(tps.size)
        per[c] = {"precision": tp / det if det else None, "recall": tp / n if n else None,
                  "detections": det, "truths": n}
        tp_all, det_all, true_all = tp_all + tp, det_all + det, true_all + n
    return {"per_class": per, "precision": tp_all / det_all if det_all else None,
            "recall": tp_all / true_all if true_all else None}


def one_to_one(preds, truths, score_threshold: float, iou_t: float = 0.3) -> dict:
    """Class-agnostic one-to-one matching (greedy by score, IoU >= ``iou_t``) of the detections
    scoring >= ``score_threshold``: recall, precision, and how often a matched detection names
    the right class (steel vs pipe accuracy on the matched boxes)."""
    matched = right = n_det = n_true = 0
    for (pb, pc, ps), (tb, tc) in zip(preds, truths):
        keep = np.asarray(ps, dtype=np.float64) >= score_threshold
        pbox = np.asarray(pb, dtype=np.float64).reshape(-1, 4)[keep]
        pcls = np.asarray(pc)[keep]
        psc = np.asarray(ps, dtype=np.float64)[keep]
        tbox = np.asarray(tb, dtype=np.float64).reshape(-1, 4)
        tcls = np.asarray(tc)
        n_det += len(pbox)
        n_true += len(tbox)
        if not len(pbox) or not len(tbox):
            continue
        order = np.argsort(-psc, kind="stable")
        iou = iou_matrix(pbox[order], tbox)
        used = np.zeros(len(tbox), dtype=bool)
        for k, i in enumerate(order):
            cand = np.where(~used, iou[k], -1.0)
            j = int(np.argmax(cand))
            if cand[j] >= iou_t:
                used[j] = True
                matched += 1
                right += int(pcls[i] == tcls[j])
    return {"iou": iou_t, "recall": matched / n_true if n_true else None,
            "precision": matched / n_det if n_det else None,
            "class_accuracy": right / matched if matched else None, "matched": matched,
            "detections": n_det, "truths": n_true}


def _greedy_matches(pb, pc, ps, tb, tc, score_threshold: float, iou_t: float):
    """Per class of one image's truths: (class, truth indices ti, prediction indices pi, IoU
    (len(pi), len(ti)), owner {k: j}: prediction pi[k] matched to truth ti[j]), by the precision
    and recall's greedy matching (falling score, from ``score_threshold``, best unmatched IoU >=
    ``iou_t``, :func:`_greedy_match`)."""
    for cls in np.unique(tc):
        ti, pi = np.flatnonzero(tc == cls), np.flatnonzero(pc == cls)
        iou = iou_matrix(pb[pi], tb[ti]) if len(pi) else np.zeros((0, len(ti)))
        order = np.argsort(-ps[pi], kind="stable")
        order = order[ps[pi[order]] >= score_threshold]
        owner = {int(k): int(j) for k, j in zip(order, _greedy_match(iou[order], iou_t)) if j >= 0}
        yield int(cls), ti, pi, iou, owner


def _image_arrays(pred, truth):
    """One image's (boxes, classes, scores) and (boxes, classes) as float64 / flat arrays."""
    (pb, pc, ps), (tb, tc) = pred, truth
    return (np.asarray(pb, dtype=np.float64).reshape(-1, 4), np.asarray(pc).reshape(-1),
            np.asarray(ps, dtype=np.float64).reshape(-1), np.asarray(tb, dtype=np.float64).reshape(-1, 4),
            np.asarray(tc).reshape(-1))


def miss_breakdown(preds, truths, score_threshold: float, iou_t: float = 0.5, loose_iou: float = 0.3) -> dict:
    """Why each labelled box the detections scoring >= ``score_threshold`` miss at ``iou_t`` (the
    same per-class greedy matching as the precision and recall) is missed, from every detection
    (any score) of its class: ``under_threshold`` (a box at IoU >= ``iou_t`` scored below the
    threshold), ``taken`` (such a box above it, matched to another label), ``loose`` (the best box
    at ``loose_iou`` <= IoU < ``iou_t``), ``none``. Returns {"truths", "found", counts of each,
    "misses": [{"image", "class", "reason", "iou", "score", "width", "height"}]}."""
    out = {"truths": 0, "found": 0, "under_threshold": 0, "taken": 0, "loose": 0, "none": 0, "misses": []}
    for n, (pred, truth) in enumerate(zip(preds, truths)):
        pb, pc, ps, tb, tc = _image_arrays(pred, truth)
        out["truths"] += len(tb)
        for cls, ti, pi, iou, owner in _greedy_matches(pb, pc, ps, tb, tc, score_threshold, iou_t):
            out["found"] += len(owner)
            for j in sorted(set(range(len(ti))) - set(owner.values())):
                k = int(np.argmax(iou[:, j])) if len(pi) else -1
                best, score = (float(iou[k, j]), float(ps[pi[k]])) if k >= 0 else (0.0, 0.0)
                reason = ("none" if best < loose_iou else "loose" if best < iou_t
                          else "under_threshold" if score < score_threshold else "taken")
                out[reason] += 1
                b = tb[ti[j]]
                out["misses"].append({"image": n, "class": cls, "reason": reason, "iou": best, "score": score,
                                      "width": float(b[2] - b[0]), "height": float(b[3] - b[1])})
    return out


#: The sides of a box in the order of its coordinates (x0, y0, x1, y1).
BOX_SIDES = ("left", "top", "right", "bottom")


def box_side_errors(preds, truths, score_threshold: float, iou_t: float = 0.5) -> dict:
    """Where matched boxes miss their labels' extents: for every pair of the precision and recall's
    matching (score >= ``score_threshold``, IoU >= ``iou_t``, same class), each side's signed error
    (predicted minus labelled, in pixels) as a fraction of the label's width (left, right) or height
    (top, bottom). A systematic bias shows as a mean away from 0, disagreement about extents as
    spread. Returns {"pairs", "iou_mean", "errors": (pairs, 4) array, and per side of
    :data:`BOX_SIDES` {"mean", "sd", "median", "mean_abs"}} (None for no pair)."""
    errs, ious = [], []
    for pred, truth in zip(preds, truths):
        pb, pc, ps, tb, tc = _image_arrays(pred, truth)
        for _cls, ti, pi, iou, owner in _greedy_matches(pb, pc, ps, tb, tc, score_threshold, iou_t):
            for k, j in owner.items():
                t, p = tb[ti[j]], pb[pi[k]]
                scale = np.array([t[2] - t[0], t[3] - t[1]] * 2)
                errs.append((p - t) / scale)
                ious.append(iou[k, j])
    e = np.array(errs, dtype=np.float64).reshape(-1, 4)
    out = {"pairs": len(e), "iou_mean": float(np.mean(ious)) if ious else None, "errors": e}
    for i, side in enumerate(BOX_SIDES):
        col = e[:, i]
        out[side] = ({"mean": float(col.mean()), "sd": float(col.std()), "median": float(np.median(col)),
                      "mean_abs": float(np.abs(col).mean())} if len(col) else None)
    return out


def apex_coverage(pred_boxes, apexes, slack: float = 0.0) -> dict:
    """Class-agnostic cover of hyperbolas by boxes, for lines whose apexes are known: a
    hyperbola is *found* when some box holds its apex (x, y), a box is *on a hyperbola* when it
    holds some apex (``slack`` pixels either way on each side). ``pred_boxes`` (N, 4) (x0, y0,
    x1, y1), ``apexes`` (M, 2). Returns {"found": (M,) bool, "on": (N,) bool, "found_fraction",
    "on_fraction"} (fractions None for no apex / no box)."""
    b = np.asarray(pred_boxes, dtype=np.float64).reshape(-1, 4)
    a = np.asarray(apexes, dtype=np.float64).reshape(-1, 2)
    inside = ((b[:, None, 0] - slack <= a[None, :, 0]) & (a[None, :, 0] <= b[:, None, 2] + slack)
              & (b[:, None, 1] - slack <= a[None, :, 1]) & (a[None, :, 1] <= b[:, None, 3] + slack))  # (N, M)
    found, on = inside.any(axis=0), inside.any(axis=1)
    return {"found": found, "on": on, "found_fraction": float(found.mean()) if len(a) else None,
            "on_fraction": float(on.mean()) if len(b) else None}


def coco_map(preds, truths, n_classes: int) -> tuple[float | None, float | None]:
    """(mAP@0.5, mAP@[0.5:0.95]) by COCO's definition (``interpolation="coco"`` at COCO's ten IoU
    thresholds): what pycocotools' COCOeval reports as stats[1] and stats[0] (module doc)."""
    aps = [average_precision(preds, truths, n_classes, t, "coco")["mean"] for t in COCO_IOU_THRESHOLDS]
    valid = [a for a in aps if a is not None]
    return aps[0], (float(np.mean(valid)) if valid else None)


def detection_report(preds, truths, class_names: tuple[str, ...], score_threshold: float) -> dict:
    """Every metric of the module doc, with class names as keys; ``map50`` / ``map50_95`` are
    the project's all-points figures, ``map50_coco`` / ``map50_95_coco`` COCO's."""
    k = len(class_names)
    ap50 = average_precision(preds, truths, k, 0.5)
    aps = [average_precision(preds, truths, k, t) for t in IOU_THRESHOLDS]
    per_class_5095 = {}
    for c in range(k):
        vals = [a["per_class"][c] for a in aps if a["per_class"][c] is not None]
        per_class_5095[c] = float(np.mean(vals)) if vals else None
    pr = precision_recall(preds, truths, k, score_threshold, 0.5)
    return {
        "score_threshold": score_threshold,
        "precision": pr["precision"], "recall": pr["recall"],
        "map50": ap50["mean"],
        "map50_95": float(np.mean([a["mean"] for a in aps if a["mean"] is not None])) if aps else None,
        **dict(zip(("map50_coco", "map50_95_coco"), coco_map(preds, truths, k))),
        "per_class": {class_names[c]: {"precision": pr["per_class"][c]["precision"],
                                       "recall": pr["per_class"][c]["recall"],
                                       "ap50": ap50["per_class"][c], "ap50_95": per_class_5095[c],
                                       "truths": pr["per_class"][c]["truths"]} for c in range(k)},
        "one_to_one_iou30": one_to_one(preds, truths, score_threshold, 0.3),
        "images": len(truths),
    }
