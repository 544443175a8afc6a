"""Fine-tuning the shipped detector on one's own labels (issue #31 item 1; docs/results.md section 5,
"Fine-tuning on your own labels"): what a user of a radar unlike P-GPR's gets from the
``finetune`` preset, and what it costs.

    python benchmarks/detector_finetune.py --work /tmp/ft                   # simulate, fine-tune, score
    python benchmarks/detector_finetune.py --work /tmp/ft --variants replay  # with P-GPR replayed only

"Your radar" is an instrument profile the shipped model never saw (:data:`NEW_RADAR`: a 2 GHz
unit with strong ringing after the direct wave, a steep display gain and noise), recording
simulated lab-slab rebar rows (:func:`pipelines.detector.instruments.instrument_examples`, labels
from the simulation). Its lines are split before anything runs: ``--train`` lines and ``--val``
lines written as a labelled folder in P-GPR's layout (:func:`pipelines.detector.pgpr.save_split`,
what a user's labelling tool exports), ``--test`` lines kept apart (other seeds). Then the real
command runs, timed: ``acgpr train-detector --preset finetune --set detector.pgpr_root=FOLDER``.
Printed: the shipped model and the fine-tuned one on the test lines (mAP@0.5, precision and
recall at each model's own threshold, mAP@[.5:.95]) and on P-GPR val (what the fine-tuning
costs on the data the shipped model was trained for), and the command's wall time. Two variants
of the command: ``plain`` (the preset as it is) and ``replay`` (P-GPR's train images replayed in
half the draws, ``--set detector.replay_root=P-GPR``, for a user who has P-GPR and wants the
shipped model's skill on it kept).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import time
from pathlib import Path

from pipelines.detector.infer import detect_image
from pipelines.detector.instruments import Instrument, instrument_examples, load_examples, save_examples
from pipelines.detector.metrics import detection_report
from pipelines.detector.model_file import load_detector
from pipelines.detector.pgpr import load_split, save_split
from pipelines.readers.pgpr import default_pgpr_root
from pipelines.vocabulary import DETECTOR_CLASSES

#: a radar unlike the training profiles (1-2.6 GHz, ringing up to 0.25 of the direct wave's peak,
#: gain up to 24 dB): ringing 0.6-0.9 decaying over 4-8 periods, 24-40 dB of gain, noise 0.1-0.2
NEW_RADAR = Instrument("2.0 GHz, 3 mm, 6 ns / 512 samples, strong ringing", 2.0e9, 6e-9, 512, 0.003,
                       ringing=(0.6, 0.9), ringing_decay=(4.0, 8.0), gain_db=(24.0, 40.0), noise=(0.1, 0.2))
SEEDS = {"train": 300, "val": 301, "test": 302}


def simulated_lines(work: Path, split: str, n: int) -> list:
    """``n`` labelled lines of :data:`NEW_RADAR` for ``split`` (seed :data:`SEEDS`), kept in
    ``work/lines_<split>_<n>.npz`` and read from there on a second run."""
    path = work / f"lines_{split}_{n}.npz"
    if path.exists():
        return load_examples(path)
    lines = instrument_examples(n, SEEDS[split], (NEW_RADAR,))
    work.mkdir(parents=True, exist_ok=True)
    save_examples(path, lines)
    return lines


def score(model, images) -> dict:
    """mAP@0.5, P and R at the model's threshold (IoU 0.5), mAP@[.5:.95] of ``model`` on ``images``."""
    preds = [(d.boxes, d.classes, d.scores) for d in (detect_image(model, im.image, 0.01) for im in images)]
    rep = detection_report(preds, [(im.boxes, im.classes) for im in images], DETECTOR_CLASSES, model.score_threshold)
    return {k: rep[k] for k in ("map50", "precision", "recall", "map50_95")} | {"threshold": model.score_threshold}


def finetune(work: Path, folder: Path, variant: str, extra: list[str]) -> tuple[Path, float]:
    """Run the real command (run name = ``variant``); returns (the fine-tuned model file, wall seconds)."""
    cmd = [shutil.which("acgpr") or "acgpr", "train-detector", "--preset", "finetune", "--run", variant,
           "--data-dir", str(work / "data"), "--set", f"detector.pgpr_root={folder}", "--force", *extra]
    if variant == "replay":
        cmd += ["--set", f"detector.replay_root={default_pgpr_root()}"]
    print("acgpr " + " ".join(cmd[1:]), flush=True)
    t = time.perf_counter()
    subprocess.run(cmd, check=True)
    return work / "data" / variant / "detector" / "model.npz", time.perf_counter() - t


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", type=Path, required=True, help="folder for the labelled lines and the run")
    ap.add_argument("--train", type=int, default=24, help="labelled training lines")
    ap.add_argument("--val", type=int, default=8, help="labelled validation lines (checkpoint and threshold)")
    ap.add_argument("--test", type=int, default=16, help="test lines, never seen by the fine-tuning")
    ap.add_argument("--variants", nargs="+", default=["plain", "replay"], choices=["plain", "replay"])
    ap.add_argument("--set", dest="set_", action="append", default=[], help="extra --set for the command")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    folder = args.work / "labels"
    t = time.perf_counter()
    lines = {split: simulated_lines(args.work, split, n) for split, n in
             (("train", args.train), ("val", args.val), ("test", args.test))}
    for split in ("train", "val"):
        save_split(folder, split, lines[split])
    sim_s = time.perf_counter() - t
    print(f"simulated {sum(len(v) for v in lines.values())} lines of '{NEW_RADAR.name}' in {sim_s:.0f} s", flush=True)
    extra = [a for s in args.set_ for a in ("--set", s)]
    pgpr_val = load_split(default_pgpr_root(), "val")
    models, walls = {"shipped": load_detector()}, {}
    for variant in args.variants:
        path, walls[variant] = finetune(args.work, folder, variant, extra)
        models[f"fine-tuned ({variant})"] = load_detector(path)
    rows = {name: {"test": score(m, lines["test"]), "pgpr_val": score(m, pgpr_val)} for name, m in models.items()}
    print(f"\nfine-tuning command wall time: {', '.join(f'{v} {s:.0f} s' for v, s in walls.items())} "
          f"({args.train} train + {args.val} val lines)")
    print("| model | threshold | test mAP@0.5 | test P | test R | test mAP@[.5:.95] | P-GPR val mAP@0.5 | "
          "P-GPR val mAP@[.5:.95] |")
    print("|---|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        t_, v = r["test"], r["pgpr_val"]
        print(f"| {name} | {t_['threshold']:.3f} | {_fmt(t_['map50'])} | {_fmt(t_['precision'])} | "
              f"{_fmt(t_['recall'])} | {_fmt(t_['map50_95'])} | {_fmt(v['map50'])} | {_fmt(v['map50_95'])} |")
    if args.json:
        args.json.write_text(json.dumps({"radar": NEW_RADAR.name, "lines": {k: len(v) for k, v in lines.items()},
                                         "simulate_s": round(sim_s, 1), "finetune_wall_s": walls,
                                         "models": rows}, indent=2))


if __name__ == "__main__":
    main()
