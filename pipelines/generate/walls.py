"""The ``wall`` family of the generate stage (``--preset pgpr``): wall scenes simulated in
chunks, stored padded to fixed shapes so that shards stack like the soil family's.

Per scene, shard arrays (n scenes in a shard, T = ``max_traces``, O = ``max_objects``):

- ``traces`` (n, T, n_samples) float16/32: Ez resampled to the stored axis (``n_samples`` over
  ``time_window``), the line's first ``n_traces`` rows valid, the rest zero;
- ``n_traces`` (n,), ``trace_spacing`` (n,) m, ``line_length`` (n,) m;
- the :class:`~pipelines.scenes.walls.WallSpec` scalars under their own names (``wall`` as text);
- ``object_kind`` (n, O) text, ``object_x``, ``object_depth``, ``object_diameter``,
  ``object_eps`` (n, O), ``n_objects`` (n,);
- the label boxes: ``box_label`` (n, O) int (-1 = none), ``box_x0``, ``box_x1`` (m along the
  line), ``box_t0``, ``box_t1`` (s), ``apex_x``, ``apex_time``, ``n_boxes`` (n,);
- ``dx_native``, ``cells_native``, ``iterations_native``, ``cell_updates`` (n,).

:func:`wall_records` reads them back as the detector's simulation records.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..scenes.walls import SCALAR_FIELDS, WallSpec, wall_models, wall_truth
from .resample import resample_traces

__all__ = ["simulate_wall", "wall_shard_arrays", "wall_records", "SCALAR_FIELDS", "MAX_OBJECTS"]

MAX_OBJECTS = 64


def max_traces(cfg) -> int:
    """Rows of the padded trace array: the longest line at the finest spacing it may get."""
    from ..scenes.walls import nyquist_wall_spacing

    eps_max = max(cfg.concrete_eps[1], cfg.brick_eps[1], cfg.plaster_eps[1], cfg.tile_eps[1], cfg.mortar_eps[1])
    spacing = cfg.trace_spacing if cfg.trace_spacing > 0 else nyquist_wall_spacing(cfg, eps_max)
    return int(np.ceil(cfg.line_length[1] / spacing)) + 2


def simulate_wall(spec: WallSpec, cfg, device: str = "cpu", max_memory: int | None = None) -> dict[str, Any]:
    """Simulate every chunk of one wall scene and join the line: traces (n_traces, n_samples)
    float32 on the stored axis, truth boxes, cost."""
    from ..physics.simulate import simulate_many

    plan, chunks, models = wall_models(spec, cfg)
    results = simulate_many(models, plan.chunk_traces, device=device, check_resolution=False,
                            max_memory=max_memory)
    line = np.zeros((spec.n_traces, cfg.n_samples), np.float32)
    for (first, last), r in zip(chunks, results):
        line[first:last] = resample_traces(r.traces, r.dt, cfg.n_samples, cfg.time_window)
    return {"traces": line, "truth": wall_truth(spec, cfg), "plan": plan,
            "seconds": float(sum(r.seconds for r in results)),
            "cell_updates": int(sum(r.traces.size * r.cells for r in results))}


def wall_shard_arrays(specs: list[WallSpec], per_scene: list[dict], cfg) -> dict[str, np.ndarray]:
    """The padded shard arrays of the module doc for ``specs`` and their :func:`simulate_wall` results."""
    n, T, O = len(specs), max_traces(cfg), MAX_OBJECTS
    out: dict[str, np.ndarray] = {"traces": np.zeros((n, T, cfg.n_samples), np.float32)}
    for name in SCALAR_FIELDS:
        vals = [getattr(s, name) for s in specs]
        out[name] = np.array(vals) if not isinstance(vals[0], str) else np.array(vals, dtype=f"<U{max(map(len, vals))}")
    out["n_traces"] = np.array([s.n_traces for s in specs], np.int64)
    obj = {k: np.zeros((n, O)) for k in ("object_x", "object_depth", "object_diameter", "object_eps")}
    kinds = np.full((n, O), "", dtype="<U8")
    box = {k: np.zeros((n, O)) for k in ("box_x0", "box_x1", "box_t0", "box_t1", "apex_x", "apex_time")}
    labels = np.full((n, O), -1, np.int64)
    n_obj, n_box = np.zeros(n, np.int64), np.zeros(n, np.int64)
    for i, (s, r) in enumerate(zip(specs, per_scene)):
        if s.n_traces > T:
            raise ValueError(f"wall scene {s.scene_id}: {s.n_traces} traces exceed the padded {T}")
        out["traces"][i, :s.n_traces] = r["traces"]
        objs = s.objects[:O]
        n_obj[i] = len(objs)
        for j, o in enumerate(objs):
            kinds[i, j] = o.kind
            obj["object_x"][i, j], obj["object_depth"][i, j] = o.x, o.depth
            obj["object_diameter"][i, j], obj["object_eps"][i, j] = o.diameter, o.eps_r
        truths = r["truth"][:O]
        n_box[i] = len(truths)
        for j, t in enumerate(truths):
            labels[i, j] = t.label
            for k, v in (("box_x0", t.x0), ("box_x1", t.x1), ("box_t0", t.t0), ("box_t1", t.t1),
                         ("apex_x", t.x), ("apex_time", t.apex_time)):
                box[k][i, j] = v
    out.update(obj)
    out.update(box)
    out.update({"object_kind": kinds, "box_label": labels, "n_objects": n_obj, "n_boxes": n_box,
                "dx_native": np.array([r["plan"].dx for r in per_scene]),
                "cells_native": np.array([r["plan"].cells for r in per_scene], np.int64),
                "iterations_native": np.array([r["plan"].iterations for r in per_scene], np.int64),
                "cell_updates": np.array([r["cell_updates"] for r in per_scene], np.int64),
                "dt": np.float64(cfg.time_window / cfg.n_samples), "time_window": np.float64(cfg.time_window),
                "frequency": np.float64(cfg.frequency)})
    return out


def wall_records(scenes_dir: str | Path, split: str | None = None) -> list[dict]:
    """The simulated lines of a wall dataset as the detector's records (:class:`pipelines.detector.train.SimSource`):
    traces (n_traces, n_samples) float32, spacing (m), dt (s), boxes_m (N, 4) = (x0, t0, x1, t1),
    classes (N,), scene_id, split. ``split`` None: all."""
    from .shards import load_shard, shard_names_on_disk

    out = []
    for name in shard_names_on_disk(Path(scenes_dir)):
        d = load_shard(Path(scenes_dir) / name)
        for i in range(len(d["scene_id"])):
            if split is not None and str(d["split"][i]) != split:
                continue
            k = int(d["n_boxes"][i])
            out.append({"traces": d["traces"][i, :int(d["n_traces"][i])].astype(np.float32),
                        "spacing": float(d["trace_spacing"][i]), "dt": float(d["dt"]),
                        "boxes_m": np.column_stack([d["box_x0"][i, :k], d["box_t0"][i, :k], d["box_x1"][i, :k],
                                                    d["box_t1"][i, :k]]),
                        "classes": d["box_label"][i, :k].copy(), "scene_id": int(d["scene_id"][i]),
                        "split": str(d["split"][i])})
    return out


# --- card, table and examples of a wall dataset ----------------------------------------------

def write_walls_csv(path: str | Path, specs: list[WallSpec]) -> Path:
    """One row per scene: its scalars, object counts per kind (atomic write)."""
    import csv
    import io

    from .card import _atomic_text

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(SCALAR_FIELDS) + ["n_rebar", "n_ppr", "n_pvc"])
    for s in specs:
        kinds = [o.kind for o in s.objects]
        w.writerow([getattr(s, f) for f in SCALAR_FIELDS] + [kinds.count("rebar"), kinds.count("ppr"),
                                                             kinds.count("pvc")])
    return _atomic_text(Path(path), buf.getvalue())


def wall_counts(specs: list[WallSpec], cfg) -> dict[str, Any]:
    """Counts per wall type and split, objects per kind, ranges of the line and wall."""
    from collections import Counter

    kinds = Counter(o.kind for s in specs for o in s.objects)
    return {"per_wall": dict(Counter(s.wall for s in specs)), "per_split": dict(Counter(s.split for s in specs)),
            "objects": dict(kinds), "lines_without_pipes": sum(all(o.kind == "rebar" for o in s.objects) for s in specs),
            "line_length": {"min": min(s.line_length for s in specs), "max": max(s.line_length for s in specs),
                            "mean": float(np.mean([s.line_length for s in specs]))},
            "trace_spacing": {"min": min(s.trace_spacing for s in specs), "max": max(s.trace_spacing for s in specs)},
            "frequency": cfg.frequency}


def write_wall_card(path: str | Path, cfg, specs: list[WallSpec], manifest: dict) -> Path:
    """The dataset card of a wall dataset (markdown)."""
    from .card import _atomic_text

    c = manifest["counts"]
    w = cfg.walls
    cost = manifest["cost"]
    lines = [f"# Dataset card: acgpr wall scenes ({cfg.preset} preset)", "",
             f"{c['scenes']} walls ({', '.join(f'{k} {v}' for k, v in c['per_wall'].items())}), one B-scan each at "
             f"{w.frequency / 1e9:g} GHz: {c['line_length']['min']:.2f}-{c['line_length']['max']:.2f} m lines, "
             f"traces every {c['trace_spacing']['min'] * 100:.2f}-{c['trace_spacing']['max'] * 100:.2f} cm (a quarter "
             f"wavelength in the wall), {w.n_samples} samples over {w.time_window * 1e9:g} ns.", "",
             f"Objects: {', '.join(f'{k} {v}' for k, v in c['objects'].items())}; {c['lines_without_pipes']} lines "
             "without pipes. Splits: " + ", ".join(f"{k} {v}" for k, v in c["per_split"].items()) + ".", "",
             "Label boxes as P-GPR's (apex and both visible legs of each hyperbola; class 0 steel, 1 pipe), in "
             "line metres and seconds (`box_x0`, `box_x1`, `box_t0`, `box_t1`); the detector renders images and boxes "
             "in pixels with randomised column spacing, gain and gray mapping (pipelines.detector.render).", "",
             f"Engine time per scene: mean {cost['mean_seconds']:.3g} s; {cost['mean_cell_updates']:.3g} cell updates.",
             "", f"Config hash `{manifest['config_hash'][:16]}`.", ""]
    return _atomic_text(Path(path), "\n".join(lines))
