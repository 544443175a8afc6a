"""Run a run's simulation-trained RoI detector and classifier on the real P-GPR B-scans.

    python scripts/eval_pgpr.py [data/quick] [--root ../shared/datasets/p-gpr] [--out data/quick/pgpr]

Nothing is fitted to P-GPR: both of its splits are test data here. Writes pgpr_<split>.json and
an overlay figure per split, and prints hit rates (with a chance level: the same boxes at random
positions), precision and the pipe-vs-steel (metal vs non-metal) accuracy.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pipelines.stages.train_classifier import load_classifier
from pipelines.evaluate.pgpr_entropy import evaluate_pgpr, plot_pgpr_examples
from pipelines.stages.build_roi import load_roi_detector

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", nargs="?", default="data/quick")
    ap.add_argument("--root", default=str(ROOT.parent / "shared" / "datasets" / "p-gpr"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    run = Path(args.run)
    out = Path(args.out) if args.out else run / "pgpr"
    out.mkdir(parents=True, exist_ok=True)
    cfg, a, b = load_roi_detector(run)
    model, meta = load_classifier(run)
    for split in ("val", "train"):
        t = time.perf_counter()
        res = evaluate_pgpr(args.root, cfg, model, meta, split=split, a=a, b=b)
        (out / f"pgpr_{split}.json").write_text(json.dumps(res, indent=1, default=str))
        plot_pgpr_examples(res, out / f"pgpr_{split}_examples.png", n=4)
        d, c = res["detection"], res["classification"]
        print(f"== {split}: {res['n_images']} images, labels {res['n_labels']}, {time.perf_counter() - t:.1f} s")
        for k in ("hit_rate_centre", "hit_rate_iou"):
            chance = d["chance"].get(k, {})
            print(f"  {k:16s}", {kk: round(v, 3) for kk, v in d[k].items()},
                  " chance:", {kk: round(v, 3) for kk, v in chance.items()})
        print("  precision_centre", {kk: round(v, 3) for kk, v in d["precision_centre"].items()})
        print("  pipe-vs-steel accuracy", round(c["accuracy"], 3), "majority baseline",
              round(c["majority_baseline"], 3), "balanced", round(c["balanced_accuracy"], 3))
        print("  confusion (rows true steel/pipe, cols predicted steel/pipe):", c["confusion"]["matrix"])


if __name__ == "__main__":
    main()
