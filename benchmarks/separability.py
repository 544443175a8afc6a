"""The separability table of a run: the Table II CNN beside the pipe-physics probe's ceiling.

    python benchmarks/separability.py data/quick                  # the report's section, as markdown
    python benchmarks/separability.py data/quick --train-truth    # + a CNN trained on truth-box crops
    python benchmarks/separability.py data/quick --json out.json  # the section's dict too

Per task (three classes, metal vs non-metal, PVC vs concrete), antenna frequency, pipe fill and
contrast band |eps_soil - eps_wall|, the accuracy [95 % Wilson] of the run's classifier on the
evaluated split's detected RoI crops and on their truth-box crops, beside the probe's ceiling
for the cell (docs/experiments.md, "2026-12-22: the pipe-physics probe"; shipped as
``pipelines/probe/ceiling.py``) and the difference; "no ceiling" where the probe measured none
(:mod:`pipelines.evaluate.separability`). It reads ``classifier/predictions.csv`` (written by
``train-classifier``) and ``scenes/scenes.csv``; nothing is written to the run directory.

``--train-truth`` trains a second CNN from random weights on the training split's truth-box
crops (the run's classifier config: its network, learning rate, batch and augmentation, the
epoch chosen on val's truth-box crops; B-scan crops only, no survey windows; ``--epochs``
caps it) and puts its predictions on the evaluated split's truth-box crops in the truth
column, in place of the run's detected-crop model on them. It cuts every crop of the dataset
again, so it costs about one train-classifier stage without the learning curve.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipelines.evaluate.report import render_markdown  # noqa: E402
from pipelines.evaluate.separability import read_predictions, run_separability, separability_blocks  # noqa: E402


def truth_model_probs(run_dir: Path, epochs: int | None, say=print) -> tuple[np.ndarray, str]:
    """(probabilities (N, classes) on the evaluated split's truth-box crops, in predictions.csv's
    order, of a CNN trained on truth-box crops; what it is, in words)."""
    from pipelines.classifier.data import build_crops
    from pipelines.classifier.train import evaluate, train_classifier
    from pipelines.config import ClassifierConfig
    from pipelines.generate.dataset import Dataset
    from pipelines.layout import CLASSIFIER_DIR, CLASSIFIER_META, CLASSIFIER_PREDICTIONS
    from pipelines.stages.train_classifier import load_detector
    from pipelines.vocabulary import CLASSES

    dataset = Dataset(run_dir)
    detector, _, _, _ = load_detector(run_dir, dataset.manifest_sha256)
    recorded = json.loads((run_dir / CLASSIFIER_DIR / CLASSIFIER_META).read_text()).get("training", {})
    known = {f.name for f in fields(ClassifierConfig)}
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in recorded.items() if k in known}
    kw.update(crop_source="truth", survey_sites=0, learning_curve=())
    if epochs is not None:
        kw["epochs"] = epochs
    ccfg = ClassifierConfig(**kw)
    pred = read_predictions(run_dir / CLASSIFIER_DIR / CLASSIFIER_PREDICTIONS)
    split = pred["split"]
    say(f"cutting truth-box crops of {run_dir / 'scenes'} ...")
    sets = build_crops(dataset, detector, "truth", splits=tuple(dict.fromkeys(("train", "val", split))))
    ev = sets[split]
    if not (np.array_equal(ev.meta["scene_id"], pred["scene_id"])
            and np.allclose(ev.meta["frequency"], pred["frequency"])):
        raise SystemExit(f"{run_dir}: the {split} split's crops are not those of predictions.csv (another dataset?)")
    val = sets["val"]
    say(f"training a CNN on {len(sets['train'])} truth-box crops (at most {ccfg.epochs} epochs) ...")
    model, history = train_classifier(sets["train"].crops, sets["train"].labels, val.crops, val.labels, ccfg,
                                      n_classes=len(CLASSES))
    _, acc, probs = evaluate(model, ev.crops, ev.labels)
    say(f"truth-crop CNN: {len(history)} epochs, {split} accuracy {acc:.3f}")
    what = (f"a CNN trained here on the training split's truth-box crops ({len(history)} epochs run of at most "
            f"{ccfg.epochs}, the epoch chosen on val's truth-box crops), on the truth-box crops")
    return probs, what


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", type=Path, help="a run directory (data/<run>) with scenes/ and classifier/")
    ap.add_argument("--train-truth", action="store_true", help="train a CNN on truth-box crops for the truth column")
    ap.add_argument("--epochs", type=int, default=None, help="--train-truth: at most this many epochs")
    ap.add_argument("--json", type=Path, default=None, help="also write the section's dict here")
    args = ap.parse_args(argv)
    truth, what = (truth_model_probs(args.run_dir, args.epochs, say=lambda m: print(m, file=sys.stderr))
                   if args.train_truth else (None, None))
    section = run_separability(args.run_dir, truth_probs=truth, truth_what=what)
    print(render_markdown(separability_blocks(section, heading="h1")))
    if args.json:
        args.json.write_text(json.dumps(section, indent=1))


if __name__ == "__main__":
    main()
