"""The detector's ablation arms (issue #31 item 2): each arm a set of ``[detector]`` overrides,
trained on P-GPR train from random weights (real data only) for a short fixed schedule, its
checkpoint and score threshold chosen on a held-out block of train, scored there and, once, on
P-GPR val.

    python benchmarks/detector_arms.py --arm base --arm dense=box_head=dense \\
        --arm "ema=ema_decay=0.999;mosaic_prob=0.3" --steps 1500 --seeds 0 --folds 4 --fold 0 --out arms.json

Folds are blocks of file index within each device (train images sorted by name, each device's
images, named by their prefix ``AIR_`` / ``IECAS_``, cut into ``--folds`` contiguous blocks; fold
j holds out block j of every device): neighbouring lines of a survey look alike, so a random
split would leak, and whole-name blocks would hold out one device at a time (names sort by
device). ``--fold`` picks which folds are held out (each one a separate training, with every
``--seeds``); ``--pair F:S`` instead runs fold F with seed S (repeatable: ``--pair 0:0 --pair
1:1 --pair 2:2`` gives three trainings that differ in both). The arm's fold figure is the
mean over its runs. An arm with ``instrument_lines=N`` mixes N simulated lines of other instruments
(seed 1000, apart from ``benchmarks/detector_instruments.py``'s seeds 0-2; kept under ``--cache``)
into the real draws at ``instrument_fraction``; ``--save-models DIR`` writes each training's
model file (for ``detector_instruments.py --model``). ``--threads`` sets torch's threads (two arms side by side on the 2 cores
at one thread each are faster in all than one at a time on both: torch's two threads lose
much of their gain on small convolutions). ``--val`` also scores every training on P-GPR val. Printed: one
row per arm (mean +- sd over seeds and folds of mAP@0.5 and mAP@[.5:.95] on the held-out block;
val mAP@0.5 when asked) and the seconds of each training; ``--merge A.json B.json`` prints the
table of earlier runs kept in several ``--out`` files. An arm ``name=k=v,k=v`` sets
``detector.k = v`` (the ``--set`` syntax, items separated by semicolons).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipelines.config import preset
from pipelines.config.overrides import apply_overrides
from pipelines.detector.metrics import detection_report
from pipelines.detector.pgpr import load_split
from pipelines.detector.train import DetectorRun, ImageSource, train_detector
from pipelines.readers.pgpr import default_pgpr_root
from pipelines.stages.train_detector import _predict_all, choose_threshold
from pipelines.vocabulary import DETECTOR_CLASSES


def parse_arm(text: str) -> tuple[str, dict[str, str]]:
    """``name`` or ``name=key=value;key=value`` -> (name, {"detector.key": value})."""
    name, _, rest = text.partition("=")
    sets = {}
    for item in filter(None, rest.split(";")):
        k, _, v = item.partition("=")
        if not v:
            raise SystemExit(f"arm {text!r}: '{item}' is not key=value")
        sets[f"detector.{k.strip()}"] = v.strip()
    return name, sets


def blocks(images: list, folds: int) -> list[np.ndarray]:
    """Indices of ``images`` (:class:`~pipelines.detector.pgpr.PgprImage`, sorted by name) in
    ``folds`` folds: fold j is block j of every device's contiguous run of indices (module doc)."""
    order = np.argsort([im.name for im in images], kind="stable")
    out = [[] for _ in range(folds)]
    for d in sorted({im.device for im in images}):
        idx = np.array([i for i in order if images[i].device == d])
        for j, b in enumerate(np.array_split(idx, folds)):
            out[j].extend(b.tolist())
    return [np.array(sorted(b), dtype=np.int64) for b in out]


def score(model, images) -> dict:
    """P-GPR report at the best-F1 threshold (no mirror averaging)."""
    preds = _predict_all(model, images)
    truths = [(im.boxes, im.classes) for im in images]
    thr = choose_threshold(preds, truths)
    rep = detection_report(preds, truths, DETECTOR_CLASSES, thr)
    return {"map50": rep["map50"], "map50_95": rep["map50_95"], "precision": rep["precision"],
            "recall": rep["recall"], "threshold": thr}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arm", action="append", default=[])
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--folds", type=int, default=4)
    ap.add_argument("--fold", type=int, nargs="+", default=[0])
    ap.add_argument("--pair", action="append", default=[], help="F:S, fold F with seed S (repeatable)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--val", action="store_true")
    ap.add_argument("--cache", default="data/arms", help="where an arm's simulated instrument lines are kept")
    ap.add_argument("--save-models", default="", help="write each training's model file here")
    ap.add_argument("--reference", default="base", help="the arm the paired differences are taken to")
    ap.add_argument("--root", default="")
    ap.add_argument("--out", default="")
    ap.add_argument("--merge", nargs="+", default=[], help="print the table of these --out files' runs together "
                                                           "(arms by name; no training)")
    args = ap.parse_args()
    if args.merge:
        print_merged(args.merge, args.steps, args.reference)
        return
    if not args.arm:
        raise SystemExit("give at least one --arm (or --merge FILES)")

    root = Path(args.root) if args.root else default_pgpr_root()
    train, val = load_split(root, "train"), load_split(root, "val")
    cut = blocks(train, args.folds)
    pairs = [tuple(int(v) for v in p.split(":")) for p in args.pair] or \
        [(f, s) for f in args.fold for s in args.seeds]
    if args.threads:
        import torch
        torch.set_num_threads(args.threads)
    results = {}
    if args.out and Path(args.out).exists():
        results = json.loads(Path(args.out).read_text())
    for text in args.arm:
        name, sets = parse_arm(text)
        cfg = apply_overrides(preset("pgpr"), sets).detector
        runs = results.setdefault(name, {"sets": sets, "runs": []})["runs"]
        for fold, seed in pairs:
            held = set(cut[fold].tolist())
            fit = [im for i, im in enumerate(train) if i not in held]
            hold = [im for i, im in enumerate(train) if i in held]
            if any(r["fold"] == fold and r["seed"] == seed and r["steps"] == args.steps for r in runs):
                continue
            run = DetectorRun(replace(cfg, eval_every=max(100, args.steps // 6)), steps=args.steps,
                              learning_rate=args.lr, seed=seed)
            t = time.perf_counter()
            source = ImageSource(fit)
            if cfg.instrument_lines:  # simulated lines of other instruments beside the real images
                from pipelines.detector.train import MixedSource
                from pipelines.stages.train_detector import instrument_lines

                sim = instrument_lines(replace(cfg, seed=1000), Path(args.cache), print)
                source = MixedSource([source, ImageSource(sim)], [1 - cfg.instrument_fraction, cfg.instrument_fraction])
            model, hist = train_detector(source, run, hold)
            sec = time.perf_counter() - t
            rec = {"fold": fold, "seed": seed, "steps": args.steps, "seconds": round(sec, 1),
                   "fold_score": score(model, hold), "history": hist}
            if args.val:
                rec["val"] = score(model, val)
            runs.append(rec)
            if args.save_models:  # the arm's model as a model file (threshold from the held-out block)
                from pipelines.detector.model_file import save_detector
                from pipelines.detector.numpy_net import export_weights
                from pipelines.stages.train_detector import _input_meta

                Path(args.save_models).mkdir(parents=True, exist_ok=True)
                save_detector(Path(args.save_models) / f"{name}-f{fold}-s{seed}.npz", export_weights(model.state_dict()),
                              {"classes": list(DETECTOR_CLASSES), "score_threshold": rec["fold_score"]["threshold"],
                               "flip_average": False, **_input_meta(model)})
            print(f"{name} fold {fold} seed {seed}: held-out mAP@0.5 {rec['fold_score']['map50']:.3f} "
                  f"[.5:.95] {rec['fold_score']['map50_95']:.3f}"
                  + (f"  val {rec['val']['map50']:.3f} / {rec['val']['map50_95']:.3f}" if args.val else "")
                  + f"  ({sec:.0f} s)", flush=True)
            if args.out:
                Path(args.out).write_text(json.dumps(results, indent=1))
    print_table(results, args.steps)


def print_merged(files: list[str], steps: int, reference: str) -> None:
    """``--merge``: the table of these ``--out`` files' runs together (one error naming a missing file)."""
    missing = [f for f in files if not Path(f).is_file()]
    if missing:
        raise SystemExit(f"--merge: no such file: {', '.join(missing)}")
    print_table(merge_results([json.loads(Path(f).read_text()) for f in files]), steps, reference)


def merge_results(parts: list[dict]) -> dict:
    """Several ``--out`` files' results (arm -> {"sets", "runs"}) as one: each arm's runs
    together, a (fold, seed, steps) run kept once (the first file's)."""
    out: dict = {}
    for part in parts:
        for name, r in part.items():
            arm = out.setdefault(name, {"sets": r.get("sets", {}), "runs": []})
            seen = {(x["fold"], x["seed"], x["steps"]) for x in arm["runs"]}
            arm["runs"] += [x for x in r["runs"] if (x["fold"], x["seed"], x["steps"]) not in seen]
    return out


def _ms(a: np.ndarray) -> str:
    return "-" if not a.size else f"{a.mean():.3f} +- {a.std(ddof=1) if a.size > 1 else 0:.3f}"


def _paired(runs: list, ref: dict, split: str, metric: str) -> np.ndarray:
    """``metric`` on ``split`` ("fold_score" or "val") of each run minus the reference run of the
    same (fold, seed)."""
    return np.array([x[split][metric] - ref[(x["fold"], x["seed"])][split][metric] for x in runs
                     if (x["fold"], x["seed"]) in ref and split in x and split in ref[(x["fold"], x["seed"])]])


def print_table(results: dict, steps: int, reference: str = "base") -> None:
    """One row per arm: mean +- sd over its runs of ``steps`` steps, and (with a ``reference``
    arm, the base by default) the mean +- sd of its paired differences to the reference on the
    same (fold, seed): folds differ in difficulty far more than seeds do, so the pairs are what
    compare arms."""
    print(f"\n| arm | runs | held-out mAP@0.5 | held-out mAP@[.5:.95] | val mAP@0.5 | val mAP@[.5:.95] | s / run "
          f"| held-out mAP@0.5 - {reference} (pairs) | held-out mAP@[.5:.95] - {reference} "
          f"| val mAP@0.5 - {reference} | val mAP@[.5:.95] - {reference} |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    ref = {(x["fold"], x["seed"]): x for x in results.get(reference, {}).get("runs", []) if x["steps"] == steps}
    for name, r in results.items():
        rr = [x for x in r["runs"] if x["steps"] == steps]
        if not rr:
            continue
        cols = [np.array([x[split][m] for x in rr if split in x]) for split in ("fold_score", "val")
                for m in ("map50", "map50_95")]
        diffs = [_paired(rr, ref, split, m) for split in ("fold_score", "val") for m in ("map50", "map50_95")]
        shown = ["-" if name == reference else (f"{_ms(d)} ({d.size})" if i == 0 and d.size else _ms(d))
                 for i, d in enumerate(diffs)]
        print(f"| {name} | {len(rr)} | {' | '.join(_ms(c) for c in cols)} | "
              f"{np.mean([x['seconds'] for x in rr]):.0f} | {' | '.join(shown)} |")


if __name__ == "__main__":
    main()
