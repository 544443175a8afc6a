"""``acgpr detect FILE...``: hyperbolas in B-scan files, with the learned detector (default, the
model the package ships) or the paper's entropy RoI detector of a run (``--detector entropy``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import List, Optional

import typer

from .errors import config_error, user_error_types, user_errors


def _num(v):
    return v if v is None or math.isfinite(v) else None


@user_errors
def detect(
    files: List[Path] = typer.Argument(..., help="B-scan files or directories: pictures (PNG, JPEG, BMP, TIFF; "
                                                 "rows = time, columns = positions; gray, or exports/screenshots "
                                                 "whose radargram is cropped out of axes and status bars), field "
                                                 "files (DZT, DT1 + HD, rd3/rd7 + rad, SEG-Y), acgpr npz, dataset "
                                                 "shards, gprMax outputs."),
    detector: str = typer.Option("learned", help="learned (the CenterNet, --model) or entropy (the paper's "
                                                 "Renyi-entropy RoI detector and material CNN of --run)."),
    model: Optional[Path] = typer.Option(None, "--model", help="Detector model file (default: the shipped "
                                                               "P-GPR model)."),
    score_threshold: Optional[float] = typer.Option(None, "--score-threshold",
                                                    help="Smallest score reported (default: the model's)."),
    channel: int = typer.Option(0, "--channel", help="Channel of a multi-channel field file (0-based)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Overlay PNG for one input, a directory for "
                                                                 "several (default: STEM-detect.png here)."),
    overlay: bool = typer.Option(True, "--overlay/--no-overlay", help="Draw the overlay PNG."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (for scripts) instead of text."),
    run: str = typer.Option("quick", help="--detector entropy: the run whose calibrated detector and "
                                          "classifier are used."),
    data_dir: Path = typer.Option(Path("data"), help="--detector entropy: the artefact root."),
    index: Optional[int] = typer.Option(None, "--index", "-i", help="Scene index, for a generated dataset."),
    freq: Optional[int] = typer.Option(None, "--freq", "-f", help="Frequency index, for a generated dataset."),
    max_rois: int = typer.Option(5, "--max-rois", help="--detector entropy: most RoIs per B-scan."),
    column_scale: Optional[str] = typer.Option(None, "--column-scale",
                                               help="Resample along the line by this factor before detecting, or "
                                                    "'auto' (the factor whose detections score highest, 1/4 to 4; "
                                                    "9 detections' cost: for a picture of unknown trace spacing). "
                                                    "Default 1: pictures as they are, files resampled from their "
                                                    "header."),
    tta_scales: Optional[str] = typer.Option(None, "--tta-scales",
                                             help="Test-time augmentation: detect at each of these column "
                                                  "factors and fuse the boxes (one detection's cost per factor; "
                                                  "default: the model's, the shipped one 0.8,1,1.25; 1 = one "
                                                  "detection; P-GPR val: docs/results.md section 5)."),
) -> None:
    """Find hyperbolas (steel rebar or pipe) in each file; print boxes, classes and scores (or
    JSON) and draw an overlay. A file that cannot be read gets one error line; the others still
    get their results (exit code 2 when any failed)."""
    from pipelines.artefacts import ArtefactError

    scales = _checked_options(detector, score_threshold, channel, max_rois, column_scale, tta_scales)
    from pipelines.detector.inputs import expand_inputs

    paths = expand_inputs(list(files))
    many = len(paths) > 1
    if many and out is not None and out.suffix.lower() == ".png":
        raise config_error(f"--out {out}: several inputs need a directory for their overlays, not one PNG")
    if detector == "entropy":
        results, errors = _entropy(paths, run, data_dir, index, freq, max_rois, out, overlay, many)
    else:
        from pipelines.detector.model_file import load_detector

        mdl = load_detector(model)
        results, errors = [], []
        for p in paths:
            try:
                results.append(_learned_one(mdl, p, channel, index, freq, score_threshold, out, overlay, many,
                                            column_scale, scales))
            except user_error_types() as exc:  # evaluated only when an exception comes
                errors.append({"file": str(p), "error": str(exc)})
        if not results and errors and len(paths) == 1:
            raise ArtefactError(errors[0]["error"])
    if as_json:
        typer.echo(json.dumps({"detector": detector, "results": results, "errors": errors,
                               "box_convention": "x0, y0, x1, y1 in pixels of the image the detector saw (x = column, "
                                                 "y = row); trace0, sample0, trace1, sample1 in the file's own traces "
                                                 "and samples (for a picture: its columns and rows; radargram: the "
                                                 "picture's x0, y0, x1, y1 the detector saw)"}, indent=2))
    else:
        _print_text(results, errors)
    if errors:
        raise typer.Exit(2)


def _checked_options(detector: str, score_threshold, channel: int, max_rois: int, column_scale, tta_scales):
    """ConfigError naming the first bad option of ``acgpr detect``; else the test-time scales."""
    if detector not in ("learned", "entropy"):
        raise config_error(f"--detector must be learned or entropy (got '{detector}')")
    if score_threshold is not None and not 0 <= score_threshold <= 1:
        raise config_error(f"--score-threshold must lie in [0, 1] (got {score_threshold})")
    if channel < 0:
        raise config_error(f"--channel must be >= 0 (got {channel})")
    if max_rois < 1:
        raise config_error(f"--max-rois must be at least 1 (got {max_rois})")
    _check_column_scale(column_scale)
    return _parse_tta_scales(tta_scales)


def _check_column_scale(column_scale: Optional[str]) -> None:
    """ConfigError unless ``column_scale`` is None, 'auto' or a factor in [0.05, 20]."""
    if column_scale is None or column_scale == "auto":
        return
    try:
        factor = float(column_scale)
    except ValueError:
        factor = float("nan")
    if not 0.05 <= factor <= 20:
        raise config_error(f"--column-scale must be 'auto' or a factor in [0.05, 20] (got '{column_scale}')")


def _parse_tta_scales(text: Optional[str]) -> Optional[tuple[float, ...]]:
    """``--tta-scales`` "0.8,1,1.25" -> (0.8, 1.0, 1.25); None (the model's) when not given; ConfigError
    naming the option unless every item is a factor in [0.05, 20]."""
    if text is None:
        return None
    try:
        scales = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        scales = ()
    if not scales or not all(0.05 <= f <= 20 for f in scales):
        raise config_error(f"--tta-scales must be comma-separated factors in [0.05, 20] (got '{text}')")
    return scales


def _print_text(results: list, errors: list) -> None:
    """The text report of ``acgpr detect``: each file's boxes (in the file's traces and samples),
    its radargram crop and overlay, then the errors on stderr."""
    for r in results:
        scale = r.get("column_scale", 1.0)
        typer.echo(f"{r['file']} ({r['kind']}, {r['shape'][0]} traces x {r['shape'][1]} samples): "
                   f"{len(r['boxes'])} box(es)" + ("" if scale == 1.0 else f" (detected at {scale:g} x the columns)"))
        rg = r.get("radargram")
        if rg is not None and rg != [0, 0, r["shape"][0], r["shape"][1]]:
            typer.echo(f"  radargram: columns {rg[0]}-{rg[2]}, rows {rg[1]}-{rg[3]} of the picture (axes, labels "
                       f"and margins cropped; boxes in the picture's pixels)")
        for i, b in enumerate(r["boxes"], 1):
            typer.echo(f"  #{i} {b['class']} {b['score']:.2f}: traces {b['trace0']:.0f}-{b['trace1']:.0f}, "
                       f"samples {b['sample0']:.0f}-{b['sample1']:.0f}")
        if r.get("overlay"):
            typer.echo(f"  overlay -> {r['overlay']}")
    for e in errors:
        typer.echo(f"error: {e['error']}", err=True)


def _target(p: Path, out: Optional[Path], many: bool) -> Path:
    name = f"{p.stem or p.name}-detect.png"
    if out is None:
        return Path(name)
    if many or out.is_dir():
        out.mkdir(parents=True, exist_ok=True)
        return out / name
    return out


def _learned_one(mdl, p: Path, channel: int, index, freq, thr, out, overlay: bool, many: bool,
                 column_scale: Optional[str] = None, tta_scales: Optional[tuple[float, ...]] = None) -> dict:
    from pipelines.detector.infer import choose_column_scale, detect_image, model_scales
    from pipelines.detector.inputs import read_for_detector

    inp = read_for_detector(p, channel=channel, index=index, freq=freq)
    scale = column_scale if column_scale is not None else "1"
    factor = choose_column_scale(mdl, inp.image) if scale == "auto" else float(scale)
    det = detect_image(mdl, inp.image, thr, column_scales=tta_scales, column_scale=factor)
    in_file = inp.mapping.to_file(det.boxes)
    boxes = []
    for d, f in zip(det.as_list(), in_file):
        boxes.append({**d, "trace0": float(f[0]), "sample0": float(f[1]), "trace1": float(f[2]),
                      "sample1": float(f[3])})
    res = {"file": str(p), "kind": inp.kind, "shape": list(inp.shape), "image_shape": list(inp.image.shape),
           "dt": inp.dt, "trace_spacing": inp.spacing, "frequency": inp.frequency, "boxes": boxes,
           "score_threshold": mdl.score_threshold if thr is None else thr, "column_scale": factor,
           "tta_scales": list(model_scales(mdl, tta_scales)), "warnings": list(inp.warnings)}
    if inp.radargram is not None:
        res["radargram"] = list(inp.radargram)
    for w in inp.warnings:
        typer.echo(f"warning: {w}", err=True)
    if overlay:
        from pipelines.detector.overlay import draw_overlay

        res["overlay"] = str(draw_overlay(inp.image, det, _target(p, out, many)))
    return res


def _entropy(paths, run, data_dir, index, freq, max_rois, out, overlay, many):
    """The paper's detector and the run's classifier on each file (the former ``acgpr detect``)."""
    from pipelines.stages.train_classifier import load_classifier
    from pipelines.classifier.entropy_inference import detect_and_classify, nominal_dt, plot_detection
    from pipelines.readers.bscan import load_bscan
    from pipelines.stages.build_roi import load_roi_detector

    run_dir = data_dir / run
    config, a, b = load_roi_detector(run_dir)
    clf, meta = load_classifier(run_dir)
    results, errors = [], []
    for p in paths:
        try:
            bscan, dt, kind = load_bscan(p, index=index, freq=freq)
            found = detect_and_classify(bscan, nominal_dt(dt, bscan.shape[1], config), config, a, b, clf, meta,
                                        max_rois=max_rois)
            boxes = []
            for r in found.rois:
                s = r.summary()
                tr0, s0, tr1, s1 = r.box
                boxes.append({"class": r.material, "score": _num(s["confidence"]), "r_i": _num(s["r_i"]),
                              "probabilities": r.probabilities, "trace0": tr0, "sample0": s0, "trace1": tr1,
                              "sample1": s1, "x0": tr0, "y0": s0, "x1": tr1, "y1": s1})
            res = {"file": str(p), "kind": kind, "shape": list(bscan.shape), "dt": dt, "run": str(run_dir),
                   "boxes": boxes}
            if overlay:
                target = _target(p, out, many)
                plot_detection(found, target, title=f"{p.name} ({kind})", dt_known=dt is not None)
                res["overlay"] = str(target)
            results.append(res)
        except user_error_types() as exc:  # evaluated only when an exception comes
            errors.append({"file": str(p), "error": str(exc)})
    return results, errors
