"""The shipped detector on other instruments' files and on exported pictures (issue #31 item 3;
docs/results.md section 5, "Other instruments").

    python benchmarks/detector_instruments.py --lines 2            # simulated rebar rows, 5 instruments
    python benchmarks/detector_instruments.py --exports            # P-GPR val as RGBA exports
    python benchmarks/detector_instruments.py --lines 2 --column-scale auto

Rebar rows: for each profile of :data:`pipelines.detector.instruments.INSTRUMENTS` (1-2.6 GHz),
``--lines`` lab slabs with one row of 14 bars (:func:`~pipelines.detector.instruments.rebar_row_spec`)
are simulated at the instrument's frequency, recorded as it would (window, samples, spacing,
pre-trigger, ringing, gain, noise, int16: :func:`~pipelines.detector.instruments.record_line`),
written as SEG-Y files with the spacing, frequency and time zero in the header, and read back
the way ``acgpr detect`` reads a field file (:func:`pipelines.detector.inputs.read_for_detector`:
resampled to the model's geometry from the header). Scored at the model's default threshold: the
fraction of the hyperbolas whose apex lies in a box, the fraction of boxes that hold an apex
(:func:`pipelines.detector.metrics.apex_coverage`), bars found per row, and one-to-one IoU >= 0.3
recall / precision against the label boxes (P-GPR's labelling rule, :func:`pipelines.scenes.walls.wall_truth`).

Exports: every P-GPR val image drawn into a random vendor-like frame (title, axes, status bar,
light or dark paper; :func:`pipelines.detector.exports.render_export`), saved as an RGBA PNG, read
back as ``acgpr detect`` reads a picture (gray, radargram cropped), its boxes shifted back to the
image; mAP@0.5, P and R against the labels, beside the same images read directly.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from pipelines.detector.exports import random_layout, render_export
from pipelines.detector.infer import detect_image
from pipelines.detector.inputs import read_for_detector
from pipelines.detector.instruments import INSTRUMENTS, recorded_row
from pipelines.detector.metrics import apex_coverage, detection_report, one_to_one
from pipelines.detector.model_file import load_detector
from pipelines.formats.segy import write_segy
from pipelines.generate.walls import simulate_wall
from pipelines.scenes.walls import wall_truth
from pipelines.vocabulary import DETECTOR_CLASSES


def rebar_rows(model, lines: int, seed: int, column_scale, workdir: Path, only=None, keep: bool = False) -> list[dict]:
    """One row of results per instrument (module doc); ``only``: indices into INSTRUMENTS."""
    out = []
    for i, ins in enumerate(INSTRUMENTS):
        if only and i not in only:
            continue
        rows = []
        for k in range(lines):
            cached = workdir / f"row_s{seed}_{i}_{k}-sim.npz"

            def simulate(spec, cfg, cached=cached):
                if keep and cached.exists():  # a kept simulation of the same draw
                    z = np.load(cached)
                    return {"traces": z["traces"], "truth": wall_truth(spec, cfg), "cell_updates": int(z["cell_updates"])}
                sim = simulate_wall(spec, cfg)
                if keep:
                    np.savez(cached, traces=sim["traces"], cell_updates=sim["cell_updates"])
                return sim

            t = time.perf_counter()
            rec, spec, sim = recorded_row(ins, np.random.default_rng([seed, i, k]), scene_id=k, simulate=simulate)
            sim_s = time.perf_counter() - t
            path = workdir / f"row_s{seed}_{i}_{k}.sgy"
            write_segy(path, rec.traces, rec.dt, trace_spacing=rec.trace_spacing, frequency=rec.frequency,
                       time_zero=rec.time_zero, sample_format=3)
            inp = read_for_detector(path)
            det = detect_image(model, inp.image, column_scale=column_scale)
            boxes = inp.mapping.to_file(det.boxes)
            if keep:
                from pipelines.detector.overlay import draw_overlay

                draw_overlay(inp.image, det, workdir / f"row_s{seed}_{i}_{k}-detect.png", scale=1)
            cov = apex_coverage(boxes, rec.apexes)
            o2o = one_to_one([(boxes, det.classes, det.scores)], [(rec.boxes, rec.classes)], -np.inf, 0.3)
            rows.append({"bars": int(len(rec.apexes)), "found": int(cov["found"].sum()), "boxes": int(len(boxes)),
                         "on": int(cov["on"].sum()), "steel": int((det.classes == 0).sum()),
                         "recall_iou30": o2o["recall"], "precision_iou30": o2o["precision"],
                         "image_shape": list(inp.image.shape), "traces": list(rec.traces.shape),
                         "sim_seconds": round(sim_s, 1), "cell_updates": sim["cell_updates"],
                         "eps": round(spec.wall_eps, 2), "pitch": round(spec.objects[1].x - spec.objects[0].x, 3),
                         "cover": round(spec.objects[0].depth, 3), "draws": rec.draws})
            print(f"  {ins.name} line {k}: {rows[-1]['found']}/{rows[-1]['bars']} bars in a box, "
                  f"{rows[-1]['on']}/{rows[-1]['boxes']} boxes on a bar (sim {sim_s:.0f} s)", flush=True)
        out.append({"instrument": ins.name, "lines": rows})
    return out


def exports(model, root, seed: int, workdir: Path) -> dict:
    """P-GPR val read directly and as exports (module doc)."""
    from pipelines.detector.pgpr import load_split

    val = load_split(root, "val")
    rng = np.random.default_rng(seed)
    direct, framed, truths, misplaced = [], [], [], 0
    for im in val:
        d = detect_image(model, im.image, score_threshold=0.0)
        direct.append((d.boxes, d.classes, d.scores))
        rgba, (x0, y0, x1, y1) = render_export(im.image, random_layout(rng))
        path = workdir / f"{im.name}-export.png"
        cv2.imwrite(str(path), rgba)
        inp = read_for_detector(path)
        misplaced += int(np.abs(np.subtract(inp.radargram, (x0, y0, x1, y1))).max() > 2)
        e = detect_image(model, inp.image, score_threshold=0.0)
        b = inp.mapping.to_file(e.boxes) - np.array([x0, y0, x0, y0], dtype=np.float64)
        framed.append((b, e.classes, e.scores))
        truths.append((im.boxes, im.classes))
    thr = model.score_threshold
    rep = {name: detection_report(p, truths, DETECTOR_CLASSES, thr) for name, p in (("direct", direct),
                                                                                   ("export", framed))}
    return {"images": len(val), "radargram_off_by_more_than_2px": misplaced, "threshold": thr,
            **{k: {m: v[m] for m in ("map50", "precision", "recall", "map50_95")} for k, v in rep.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lines", type=int, default=0, help="simulated rebar rows per instrument (0: none)")
    ap.add_argument("--only", type=int, nargs="+", default=None, help="indices of INSTRUMENTS to run")
    ap.add_argument("--exports", action="store_true", help="P-GPR val as RGBA exports")
    ap.add_argument("--column-scale", default="1", help="1 (the default path), a factor, or auto")
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--root", type=Path, default=None, help="P-GPR root")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", type=Path, default=None, help="keep the SEG-Y files and overlays in this directory")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args()
    model = load_detector(args.model)
    scale = args.column_scale if args.column_scale == "auto" else float(args.column_scale)
    results: dict = {"model": str(args.model or "shipped"), "column_scale": args.column_scale}
    with tempfile.TemporaryDirectory() as tmp:
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            tmp = str(args.keep)
        if args.lines:
            rows = rebar_rows(model, args.lines, args.seed, scale, Path(tmp), args.only, args.keep is not None)
            results["rebar_rows"] = rows
            print(f"\nAt the default threshold {model.score_threshold:.3f} (column scale {args.column_scale}):\n")
            print("| instrument | lines | bars in a box | boxes on a bar | bars found per row (min) | "
                  "IoU 0.3 recall / precision |")
            print("|---|---|---|---|---|---|")
            for r in rows:
                L = r["lines"]
                found, bars = sum(x["found"] for x in L), sum(x["bars"] for x in L)
                on, boxes = sum(x["on"] for x in L), sum(x["boxes"] for x in L)
                rec = np.mean([x["recall_iou30"] or 0 for x in L])
                pre = np.mean([x["precision_iou30"] or 0 for x in L])
                print(f"| {r['instrument']} | {len(L)} | {found / bars:.0%} ({found}/{bars}) | "
                      f"{(on / boxes if boxes else 0):.0%} ({on}/{boxes}) | "
                      f"{min(x['found'] for x in L)} of {L[0]['bars']} | {rec:.2f} / {pre:.2f} |")
        if args.exports:
            from pipelines.readers.pgpr import default_pgpr_root

            ex = exports(model, args.root or default_pgpr_root(), args.seed, Path(tmp))
            results["exports"] = ex
            print(f"\nP-GPR val ({ex['images']} images), threshold {ex['threshold']:.3f}; radargram off by > 2 px in "
                  f"{ex['radargram_off_by_more_than_2px']}:\n")
            print("| read | mAP@0.5 | P | R | mAP@[.5:.95] |\n|---|---|---|---|---|")
            for k in ("direct", "export"):
                v = ex[k]
                print(f"| {k} | {v['map50']:.3f} | {v['precision']:.3f} | {v['recall']:.3f} | {v['map50_95']:.3f} |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
