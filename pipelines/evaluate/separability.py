"""Separability: the Table II CNN beside the pipe-physics probe's ceiling, cell by cell.

A cell is (task, antenna frequency, fill, contrast band). The tasks are the probe's
(:data:`pipelines.probe.ceiling.TASKS`): three classes; metal vs non-metal (right when the
prediction is right about metal); PVC vs concrete (among the PVC and concrete crops, the more
probable of the two classes, as :func:`pipelines.classifier.metrics.classification_metrics`).
The contrast band is that of |eps_soil - eps_wall| (:data:`pipelines.probe.ceiling.BANDS`, and
"2+" for 2-4 and 4+ together) and applies to PVC vs concrete only (steel has no wall), as in
the probe. The cells: every task per frequency overall and per fill; PVC vs concrete also per
band (every fill), and per fill and over every fill in band "2+" (the probe's by-fill subset).

Each cell's accuracy has its count and a 95 % Wilson interval (and the balanced accuracy, the
mean per-class recall, since the bands are unbalanced by construction), on each crop source:
``"detected"`` (the crops train-classifier evaluates by default: the calibrated detector's box,
the truth box where it found none) and ``"truth"`` (the truth-box crops of the same B-scans).
Beside it, the probe's ceiling (:func:`pipelines.probe.ceiling.lookup`) at the world's noise
floor and the difference CNN - ceiling; "no ceiling measured" where the probe has none (a
frequency it did not measure gets its nearest measured frequency's figure, marked so, and no
difference).

Scene facts per crop (:func:`crop_facts`): the frequency, fill and material of the crop; the
soil's eps_r at that frequency, the Peplinski soil of the scene's sand, clay and water fraction
(the midpoint of [mv_lo, mv_hi]: the homogeneous soil of dry and wet sand and under a pavement,
the middle of a fractal soil's window) seen at the centre frequency, exactly as the probe
computes its soils (:func:`pipelines.probe.scene.soil_at`); the wall's eps_r: the scene's
``eps_wall`` in the utilities world, PVC 4.0 and concrete 4.94 in the paper world
(:data:`pipelines.scenes.pipes.PIPE_MATERIALS`), NaN for metal.

:func:`cell_rows` and :func:`separability_section` are pure (arrays in, plain dicts out);
:func:`run_separability` reads a run directory (the classifier's ``predictions.csv`` and the
dataset's ``scenes.csv``).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from pipelines.probe import ceiling as probe_ceiling
from pipelines.stats import wilson_interval
from pipelines.vocabulary import CLASSES

__all__ = ["CROP_SOURCES", "cell_rows", "contrast_bands", "crop_facts", "read_predictions", "run_separability",
           "separability_section", "wilson"]

CROP_SOURCES: tuple[str, ...] = ("detected", "truth")
PROB_COLUMNS: tuple[str, ...] = tuple(f"p_{c}" for c in CLASSES)
TRUTH_PROB_COLUMNS: tuple[str, ...] = tuple(f"truth_p_{c}" for c in CLASSES)
TWO_PLUS = "2+"


wilson = wilson_interval  # the 95 % Wilson interval of a cell's accuracy (None for no crops)


def contrast_bands(eps_soil: np.ndarray, eps_wall: np.ndarray) -> np.ndarray:
    """The band name (:data:`pipelines.probe.ceiling.BANDS`) of |eps_soil - eps_wall| per crop,
    "" where either is NaN (metal)."""
    contrast = np.abs(np.asarray(eps_soil, dtype=np.float64) - np.asarray(eps_wall, dtype=np.float64))
    return np.array([probe_ceiling.band_of(float(c)) or "" for c in contrast], dtype=object)


def _hits(task: str, probs: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(member of the task, right, the task's own label) per crop."""
    pred = probs.argmax(1)
    metal, pvc, concrete = (CLASSES.index(c) for c in ("metal", "pvc", "concrete"))
    if task == "three-class":
        return np.ones(len(labels), bool), pred == labels, labels
    if task == "metal vs non-metal":
        return np.ones(len(labels), bool), (pred == metal) == (labels == metal), (labels == metal).astype(int)
    member = (labels == pvc) | (labels == concrete)
    pick = np.where(probs[:, concrete] > probs[:, pvc], concrete, pvc)
    return member, pick == labels, labels


def _cells(task: str, frequencies, fills, bands_present) -> list[tuple[float, str, str]]:
    """(frequency, fill, band) of every cell of ``task`` (module doc)."""
    out = []
    for f in frequencies:
        out.append((f, "all", "all"))
        out += [(f, fill, "all") for fill in fills]
        if task == "pvc vs concrete":
            out += [(f, "all", b) for b in probe_ceiling.BANDS if b in bands_present]
            if {"2-4", "4+"} & bands_present:
                out.append((f, "all", TWO_PLUS))
                out += [(f, fill, TWO_PLUS) for fill in fills]
    return out


def _in_band(bands: np.ndarray, band: str) -> np.ndarray:
    if band == "all":
        return np.ones(len(bands), bool)
    if band == TWO_PLUS:
        return (bands == "2-4") | (bands == "4+")
    return bands == band


def _score(right: np.ndarray, y: np.ndarray) -> dict:
    n = int(len(right))  # > 0: cell_rows keeps non-empty cells only
    k = int(right.sum())
    recalls = [float(right[y == c].mean()) for c in np.unique(y)]
    return {"n": n, "correct": k, "accuracy": k / n, "ci95": list(wilson(k, n)),
            "balanced": float(np.mean(recalls))}


def cell_rows(probs: np.ndarray, labels: np.ndarray, facts: dict[str, np.ndarray]) -> list[dict]:
    """One row per non-empty cell (module doc): task, frequency_mhz, fill, band, n, correct,
    accuracy, ci95 [lo, hi], balanced. ``probs`` (N, len(CLASSES)) the classifier's
    probabilities (any monotone scores), ``labels`` (N,) indices into CLASSES, ``facts``: (N,)
    arrays ``frequency`` (Hz), ``fill``, ``eps_soil``, ``eps_wall`` (NaN for metal)."""
    probs = np.asarray(probs, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.int64)
    freq = np.asarray(facts["frequency"], dtype=np.float64)
    fill = np.asarray(facts["fill"]).astype(str)
    bands = contrast_bands(facts["eps_soil"], facts["eps_wall"])
    fills = sorted(set(fill.tolist()))
    rows = []
    for task in probe_ceiling.TASKS:
        member, right, y = _hits(task, probs, labels)
        present = set(bands[member].tolist()) - {""}
        for f, fl, band in _cells(task, sorted(set(freq.tolist())), fills, present):
            sel = member & (freq == f) & ((fill == fl) if fl != "all" else True) & _in_band(bands, band)
            if not sel.any():
                continue
            rows.append({"task": task, "frequency_mhz": f / 1e6, "fill": fl, "band": band, **_score(right[sel], y[sel])})
    return rows


#: Why a paper-world cell has no ceiling: the probe simulated the utilities world's pipes only.
PAPER_WORLD_NOTE = ("no ceiling for the paper world: the probe simulated the utilities world's pipes (PVC eps_r "
                    "2.8-3.3, concrete 6-10, real walls), not the paper's (4.0 and 4.94, walls a tenth of the "
                    "diameter); its figure for the cell is shown for reference only")


def _ceiling_entry(task: str, f_mhz: float, fill: str, band: str, noise_db: float, world: str = "utilities") -> dict:
    """The cell's ceiling: {"measured", "note"} and, where measured, the entry's fields
    (accuracy, model, echoes, ci95, n, ...); where only the nearest frequency was, "nearest".
    Outside the utilities world nothing is measured: the probe's figure is "nearest", for reference."""
    found = probe_ceiling.lookup(task, f_mhz * 1e6, fill, band, noise_db, nearest=True)
    if world != "utilities":
        out = {"measured": False, "note": PAPER_WORLD_NOTE}
        reference = found.ceiling or found.nearest
        if reference:
            out["nearest"] = reference.as_dict()
        return out
    out = {"measured": found.measured, "note": found.note}
    if found.ceiling:
        out.update({k: v for k, v in found.ceiling.as_dict().items() if k not in ("task", "fill", "band")})
    if found.nearest:
        out["nearest"] = found.nearest.as_dict()
    return out


def separability_section(probs: dict[str, np.ndarray], labels: np.ndarray, facts: dict[str, np.ndarray],
                         noise_db: float | None = None, world: str = "", split: str = "test",
                         sources: dict[str, str] | None = None) -> dict:
    """The report's (and ``metrics.json``'s) ``separability``: ``probs`` crop source
    (:data:`CROP_SOURCES`) -> (N, classes) probabilities of the same N crops (``labels``,
    ``facts`` as :func:`cell_rows`); ``noise_db``: the world's receiver floor (None: no noise
    added, compared at :data:`pipelines.probe.ceiling.NOISE_FREE_DB`); ``sources``: what each
    crop source is (which model on which crops), said in the output. One row per cell with
    ``cnn`` (source -> :func:`cell_rows`' figures), ``ceiling`` and ``difference`` (source ->
    CNN - ceiling, where measured)."""
    level = probe_ceiling.NOISE_FREE_DB if noise_db is None else float(noise_db)
    per_source = {s: {(r["task"], r["frequency_mhz"], r["fill"], r["band"]): r
                      for r in cell_rows(p, labels, facts)} for s, p in probs.items() if p is not None}
    keys: list[tuple] = []
    for table in per_source.values():
        keys += [k for k in table if k not in keys]
    rows = []
    for key in keys:
        task, f, fill, band = key
        ceil = _ceiling_entry(task, f, fill, band, level, world or "utilities")
        cnn = {s: {k: t[key][k] for k in ("n", "correct", "accuracy", "ci95", "balanced")}
               for s, t in per_source.items() if key in t}
        diff = {s: c["accuracy"] - ceil["accuracy"] for s, c in cnn.items() if ceil["measured"]}
        rows.append({"task": task, "frequency_mhz": f, "fill": fill, "band": band, "cnn": cnn, "ceiling": ceil,
                     "difference": diff})
    noise_note = (f"the world adds no receiver noise: its B-scans are compared with the probe's {level:g} dB "
                  "column, the quietest the docs tabulate" if noise_db is None else
                  f"the world's receiver floor, {level:g} dB of the direct wave")
    return {"world": world, "split": split, "n": int(len(labels)), "noise_db": level, "noise_note": noise_note,
            "sources": sources or {s: s for s in per_source}, "rows": rows,
            "ceiling_source": probe_ceiling.SOURCE, "ceiling_commands": list(probe_ceiling.COMMANDS),
            "frequencies_measured_mhz": list(probe_ceiling.FREQUENCIES_MHZ)}


# --- a run directory ---------------------------------------------------------------------------

def crop_facts(scene_ids: np.ndarray, frequency: np.ndarray, scenes: dict[int, dict], world: str) -> dict:
    """:func:`cell_rows`' facts of crops (``scene_ids``, ``frequency`` Hz) from their scenes'
    rows (scene_id -> scenes.csv row: material, fill, sand, clay, mv_lo, mv_hi and, in the
    utilities world, eps_wall); soil and wall eps_r as the module doc says."""
    from pipelines.probe.scene import soil_at
    from pipelines.scenes.pipes import PIPE_MATERIALS

    n = len(scene_ids)
    out = {"frequency": np.asarray(frequency, dtype=np.float64), "fill": np.empty(n, dtype=object),
           "material": np.empty(n, dtype=object), "eps_soil": np.full(n, np.nan), "eps_wall": np.full(n, np.nan)}
    cache: dict[tuple, float] = {}
    for i, (sid, f) in enumerate(zip(np.asarray(scene_ids).tolist(), out["frequency"].tolist())):
        row = scenes[int(sid)]
        material = str(row["material"])
        out["fill"][i], out["material"][i] = str(row["fill"]), material
        key = (int(sid), f)
        if key not in cache:
            mv = 0.5 * (float(row["mv_lo"]) + float(row["mv_hi"]))
            cache[key] = soil_at(float(row["sand"]), float(row["clay"]), mv, f).eps_r
        out["eps_soil"][i] = cache[key]
        if material != "metal":
            out["eps_wall"][i] = (float(row["eps_wall"]) if world == "utilities" and "eps_wall" in row
                                  else PIPE_MATERIALS[material].eps_r)
    return out


def read_predictions(path: Path) -> dict:
    """The columns of a classifier's ``predictions.csv`` (the stage's evaluated split):
    ``scene_id``, ``frequency``, ``label`` arrays, ``probs`` source -> (N, classes) (``truth``
    None when the file has no truth-crop columns), ``split`` and the crops' ``box_source``."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = rows[0].keys() if rows else ()

    def matrix(names):
        return np.array([[float(r[c]) for c in names] for r in rows], dtype=np.float64).reshape(len(rows), len(names))

    return {"scene_id": np.array([int(r["scene_id"]) for r in rows], dtype=np.int64),
            "frequency": np.array([float(r["frequency"]) for r in rows]),
            "label": np.array([CLASSES.index(r["material"]) for r in rows], dtype=np.int64),
            "split": rows[0]["split"] if rows else "",
            "box_source": np.array([r.get("box_source", "") for r in rows], dtype=object),
            "crop_source": rows[0].get("crop_source", "detected") if rows else "detected",
            "probs": {"main": matrix(PROB_COLUMNS),
                      "truth": matrix(TRUTH_PROB_COLUMNS) if all(c in cols for c in TRUTH_PROB_COLUMNS) else None}}


def read_scenes_csv(path: Path) -> dict[int, dict]:
    """scene_id -> the scenes.csv row (strings)."""
    with open(path, newline="") as fh:
        return {int(r["scene_id"]): r for r in csv.DictReader(fh)}


def run_separability(run_dir: str | Path, noise_db: float | None = None, truth_probs: np.ndarray | None = None,
                     truth_what: str | None = None) -> dict:
    """:func:`separability_section` of a run directory's classifier (its ``predictions.csv``)
    and dataset (``scenes.csv``, the manifest's world). ``truth_probs``: probabilities of a
    classifier trained on truth-box crops, on the same crops' truth boxes (replaces the stage
    model's truth-crop column; ``truth_what`` says what it is). A run without the files gives
    {"available": False, "reason": ...}."""
    import json

    from pipelines.layout import CLASSIFIER_DIR, CLASSIFIER_PREDICTIONS, MANIFEST, SCENES_CSV, SCENES_DIR

    run_dir = Path(run_dir)
    pred_path = run_dir / CLASSIFIER_DIR / CLASSIFIER_PREDICTIONS
    scenes_path = run_dir / SCENES_DIR / SCENES_CSV
    if not pred_path.exists():
        return {"available": False, "reason": f"{pred_path} is missing (a classifier stage older than its per-crop "
                                              f"predictions: `acgpr train-classifier --run {run_dir.name} --force`)"}
    if not scenes_path.exists():
        return {"available": False, "reason": f"{scenes_path} is missing"}
    config = json.loads((run_dir / SCENES_DIR / MANIFEST).read_text()).get("config", {}).get("generate", {})
    if config.get("family", "soil") != "soil":
        return {"available": False, "reason": "the probe's ceiling is of buried soil pipes, not of this run's walls"}
    scenes = config.get("scenes") or {}
    world = scenes.get("materials", "paper")
    if noise_db is None and world == "utilities" and scenes.get("receiver_noise", False):
        noise_db = float(scenes["noise_floor_db"])  # the world's own floor (datasets before it: noise-free)
    pred = read_predictions(pred_path)
    if not len(pred["label"]):
        return {"available": False, "reason": f"{pred_path} holds no crops"}
    facts = crop_facts(pred["scene_id"], pred["frequency"], read_scenes_csv(scenes_path), world)
    main = pred["crop_source"]
    fallbacks = int((pred["box_source"] == "truth").sum()) if main == "detected" else 0
    probs = {"detected": pred["probs"]["main"]} if main == "detected" else {"truth": pred["probs"]["main"]}
    what = {"detected": f"the stage's CNN (trained on detected crops) on the detected RoI crops ({fallbacks} of "
                        f"{len(pred['label'])} cut at the truth box where the detector found none)"}
    if main == "truth":
        what = {"truth": "the stage's CNN (trained on truth-box crops) on the truth-box crops"}
    if truth_probs is not None:
        probs["truth"] = np.asarray(truth_probs)
        what["truth"] = truth_what or "a CNN trained on truth-box crops, on the truth-box crops"
    elif main == "detected" and pred["probs"]["truth"] is not None:
        probs["truth"] = pred["probs"]["truth"]
        what["truth"] = "the same CNN (trained on detected crops) on the truth-box crops of the same B-scans"
    out = separability_section(probs, pred["label"], facts, noise_db, world, pred["split"], what)
    return {"available": True, **out}


# --- the report's blocks -----------------------------------------------------------------------

SECTION_TITLE = "Separability: the classifier against the pipe-physics probe's ceiling"


def _acc_text(c: dict | None) -> str:
    if not c:
        return "-"
    lo, hi = c["ci95"]
    return f"{c['accuracy']:.2f} [{lo:.2f}-{hi:.2f}] ({c['correct']}/{c['n']})"


def _ceiling_text(ceil: dict) -> str:
    if ceil["measured"]:
        ci = f" [{ceil['ci95'][0]:.2f}-{ceil['ci95'][1]:.2f}]" if ceil.get("ci95") else ""
        extra = ", visible echoes" if ceil.get("echoes") == "visible echoes" else ""
        extra += ", air + partial" if "measured over air and part-filled" in ceil["note"] else ""
        return f"{ceil['accuracy']:.2f}{ci} ({ceil['model']}{extra})"
    near = ceil.get("nearest")
    if near and ceil.get("note") == PAPER_WORLD_NOTE:
        return f"no ceiling (paper world; the utilities probe's {near['frequency_mhz']:g} MHz: {near['accuracy']:.2f})"
    if near:
        return f"no ceiling (nearest measured, {near['frequency_mhz']:g} MHz: {near['accuracy']:.2f})"
    return "no ceiling"


def separability_blocks(section: dict, heading: str = "h2", title: str = SECTION_TITLE) -> list[tuple]:
    """The report's blocks (:mod:`pipelines.evaluate.report`'s kinds) of a
    :func:`separability_section` / :func:`run_separability` dict: what is compared, the table
    per cell (CNN per crop source, the ceiling, the difference) and where the ceiling comes from."""
    b: list[tuple] = [(heading, title)]
    if not section.get("available", True):
        b.append(("p", f"Not computed: {section.get('reason')}."))
        return b
    sources = [s for s in CROP_SOURCES if s in section["sources"]]
    b.append(("p", f"The Table II CNN's accuracy per task, antenna frequency, pipe fill and contrast band "
                   f"|eps_soil - eps_wall| on the {section['split']} split's {section['n']} crops of this "
                   f"{section['world']} world run, beside the ceiling the pipe-physics probe measured for the same cell "
                   f"(its apex echoes: a homogeneous soil, no clutter, the soil's permittivity known, so the ceiling "
                   f"is optimistic). Noise floor: {section['noise_note']}. Crop sources: "
                   + "; ".join(f"{s}: {section['sources'][s]}" for s in sources) + "."))
    b.append(("p", "Cells: every task per frequency over every fill and per fill; PVC vs concrete also per contrast "
                   "band (steel has no wall) and in the band 2+ (2-4 and 4+ together) per fill. Accuracy [95 % Wilson "
                   "interval] (right/n); PVC vs concrete takes the more probable of the two classes. The probe "
                   "measured 250, 500 and 1000 MHz: another frequency has no ceiling (its nearest measured "
                   "frequency's figure is shown, not compared); its band cells are on the echoes standing 20 dB "
                   "over the noise ('visible echoes'); its metal vs non-metal is per fill group (air and partial "
                   "together; water). The difference is CNN - ceiling."))
    header = ["task", "MHz", "fill", "band", "n"] + [f"CNN, {s} crops" for s in sources] + ["probe ceiling"] \
        + [f"{s} - ceiling" for s in sources]
    rows = []
    for r in section["rows"]:
        n = max(c["n"] for c in r["cnn"].values())
        rows.append([r["task"], f"{r['frequency_mhz']:g}", r["fill"], r["band"], str(n)]
                    + [_acc_text(r["cnn"].get(s)) for s in sources] + [_ceiling_text(r["ceiling"])]
                    + [f"{r['difference'][s]:+.2f}" if s in r["difference"] else "-" for s in sources])
    b.append(("table", header, rows))
    b.append(("p", f"The ceiling's figures: {section['ceiling_source']} (pipelines/probe/ceiling.py), measured with "
                   + "; ".join(f"`{c}`" for c in section["ceiling_commands"]) + "."))
    return b
