"""``acgpr detect FILE``: RoI box(es), material and confidence for one B-scan file, with a
Fig. 5-style PNG overlay (DESIGN sections 2, 5, 6)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import typer

from pipelines.artefacts import ArtefactError
from pipelines.config import ConfigError

from .errors import user_errors


def _num(v):
    return v if v is None or math.isfinite(v) else None


@user_errors
def detect(
    file: Path = typer.Argument(..., help="A B-scan: acgpr simulate .npz, a dataset shard .npz or scenes "
                                          "directory (with --index/--freq), a gprMax .out/.h5 file, or a "
                                          "grayscale image (PNG/JPG; rows = time, columns = traces)."),
    run: str = typer.Option("quick", help="Run whose calibrated detector (DATA_DIR/RUN/roi/roi.json) and "
                                          "classifier (DATA_DIR/RUN/classifier/model.pt) are used."),
    data_dir: Path = typer.Option(Path("data"), help="Artefact root."),
    index: Optional[int] = typer.Option(None, "--index", "-i", help="Scene index, for a generated dataset."),
    freq: Optional[int] = typer.Option(None, "--freq", "-f", help="Frequency index, for a generated dataset "
                                                                  "(default: the middle one)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Overlay PNG (default: FILE-STEM-detect.png)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (for scripts) instead of text."),
    max_rois: int = typer.Option(5, "--max-rois", help="Most RoIs to report (several hyperbolas)."),
    time_window: Optional[float] = typer.Option(None, "--time-window", help="Record length in ns of an image's "
                                                "time axis (images carry none; only some gains need it)."),
) -> None:
    """Find the RoIs of one B-scan with the run's calibrated detector and classify each with its
    trained material CNN; print boxes, materials, probabilities, r_m and r_i; draw the overlay."""
    from pipelines.classifier.stage import load_classifier
    from pipelines.roi.inputs import load_bscan
    from pipelines.evaluate.realdata import detect_and_classify, nominal_dt, plot_detection
    from pipelines.roi.stage import load_roi_detector

    if max_rois < 1:
        raise ConfigError(f"--max-rois must be at least 1 (got {max_rois})")
    if time_window is not None and not time_window > 0:
        raise ConfigError(f"--time-window must be a positive number of ns (got {time_window})")
    bscan, dt, kind = load_bscan(file, index=index, freq=freq)
    n_traces, n_samples = bscan.shape
    if n_traces < 2:
        raise ArtefactError(f"{file}: holds {n_traces} trace (an A-scan); RoI detection needs a B-scan of at "
                            f"least 2 traces")
    if dt is None and time_window is not None:
        dt = time_window * 1e-9 / n_samples
    run_dir = data_dir / run
    config, a, b = load_roi_detector(run_dir)
    model, meta = load_classifier(run_dir)
    if meta.get("detector_config") not in (None, config):
        typer.echo(f"warning: {run_dir / 'classifier'} was trained on crops of another detector than "
                   f"{run_dir / 'roi' / 'roi.json'}; crops are cut as in its training", err=True)
    dt_used = nominal_dt(dt, n_samples, config)
    found = detect_and_classify(bscan, dt_used, config, a, b, model, meta, max_rois=max_rois)
    stem = file.stem if file.suffix else file.name
    if kind == "shard":
        stem += f"-scene{index if index is not None else 'first'}" + (f"-f{freq}" if freq is not None else "")
    target = out or Path(f"{stem}-detect.png")
    title = f"{file.name} ({kind})"
    plot_detection(found, target, title=title, dt_known=dt is not None)

    if as_json:
        rois = []
        for r in found.rois:
            s = r.summary()
            s["confidence"], s["r_i"] = _num(s["confidence"]), _num(s["r_i"])
            rois.append(s)
        obj = {"file": str(file), "kind": kind, "index": index, "freq": freq,
               "shape": {"n_traces": n_traces, "n_samples": n_samples}, "dt": dt,
               "run": str(run_dir), "classes": list(found.classes),
               "box_convention": "x = trace (column), y = sample (row); x1, y1 exclusive",
               "n_rois": len(rois), "rois": rois, "overlay": str(target)}
        typer.echo(json.dumps(obj, indent=2))
        return
    what = f"{n_traces} traces x {n_samples} samples" + (f", dt {dt * 1e12:.4g} ps" if dt else "")
    typer.echo(f"{file} ({kind}, {what}): {len(found.rois)} RoI(s)")
    for i, r in enumerate(found.rois, 1):
        tr0, s0, tr1, s1 = r.box
        probs = ", ".join(f"{c} {p:.2f}" for c, p in (r.probabilities or {}).items())
        typer.echo(f"  #{i} traces {tr0}-{tr1}, samples {s0}-{s1}: {r.material} ({probs}), "
                   f"r_m {r.confidence:.3f}, r_i {r.r_i:.3f}")
    typer.echo(f"overlay -> {target}")
