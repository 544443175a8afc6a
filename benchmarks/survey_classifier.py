"""Does a classifier trained on survey windows lift the perceptor's cap? (docs/experiments.md,
"2026-12-18 (evening)")

    python benchmarks/survey_classifier.py data/quick [--train-sites 200] [--epochs 25] [--seed 0]

The run's classifier was trained on crops of whole B-scans (``train-classifier``); a survey
platform classifies 64-trace windows of lines at any heading. This script cuts the survey's
own windows (:func:`success_ceiling.site_windows`: four headings x every frequency per site)
from the first ``--train-sites`` train sites, trains the same network (the run's
``classifier.json`` architecture, the preset's learning rate, batch and augmentation) from
random weights on their RoI crops labelled with the site's material, keeps the epoch with the
best window accuracy on the val sites, and compares it with the run's classifier:

- window accuracy (three classes) on the val and test sites' windows;
- the success ceiling's oracle and the raster's rule (best r_i x confidence) per site;
- the sweep heuristic and the offline raster, 100 episodes each on the val and test sites
  (``evaluate_policy``, the headline's reset seeds), with either classifier in the perceptor.

Nothing is written to the run directory. ``--save-run DIR`` writes a new run directory: the
run's dataset, build-roi and train-classifier artefacts with the survey-trained weights in place
of the classifier's, for ``benchmarks/agent_variants.py DIR`` to train agents on that perceptor
(its classifier manifest no longer matches the weights, so ``acgpr run`` there would redo
train-classifier). The run's build-roi and train-classifier stages must be done.
"""

from __future__ import annotations

import argparse
import copy
import shutil
import time
from pathlib import Path

import numpy as np

from success_ceiling import site_windows


def crops_and_labels(windows: list[dict], classes) -> tuple[np.ndarray, np.ndarray]:
    """(crops float32 (N, n_planes, 64, 64), labels int64 (N,)) of the windows with an RoI."""
    kept = [w for w in windows if w["crop"] is not None]
    x = np.stack([w["crop"] for w in kept]).astype(np.float32)
    x = x[:, None] if x.ndim == 3 else x  # one-plane crops (N, 64, 64) get their plane axis
    return x, np.array([classes.index(w["material"]) for w in kept], np.int64)


def class_probabilities(model, crops: np.ndarray) -> np.ndarray:
    """Softmax (N, K) of ``model`` on crops (N, n_planes, 64, 64), in batches, eval mode."""
    import torch

    model.eval()
    with torch.inference_mode():
        return np.concatenate([torch.softmax(model(torch.from_numpy(crops[i:i + 256])), 1).numpy()
                               for i in range(0, len(crops), 256)])


def window_scores(sites: list[list[dict]], model, classes, threshold: float) -> dict:
    """Window accuracy and, per site, the oracle and the r_i x confidence rule with ``model``."""
    right, oracle, rule = [], [], []
    for ws in sites:
        kept = [w for w in ws if w["crop"] is not None]
        if not kept:
            oracle.append(False)
            rule.append(False)
            continue
        x, y = crops_and_labels(kept, classes)
        p = class_probabilities(model, x)
        ok = (p.argmax(1) == y)
        win = ok & (p.max(1) >= threshold) & np.array([w["apex_in"] for w in kept])
        right += list(ok)
        oracle.append(bool(win.any()))
        rule.append(bool(win[int(np.argmax([w["r_i"] * q for w, q in zip(kept, p.max(1))]))]))
    return {"accuracy": float(np.mean(right)), "oracle": float(np.mean(oracle)), "rule": float(np.mean(rule))}


def train_on_windows(x, y, val_sites, classes, meta: dict, ccfg, epochs: int, seed: int, threshold: float):
    """The run's architecture trained from random weights on (x, y); the best val epoch."""
    import torch

    from pipelines.classifier.model import MaterialCNN
    from pipelines.classifier.train import augment_batch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    spec = meta["model"]
    model = MaterialCNN(n_classes=len(classes), dropout=float(spec["dropout"]), hidden=int(spec["hidden"]),
                        in_channels=int(x.shape[1]))
    opt = torch.optim.Adam(model.parameters(), lr=ccfg.learning_rate)
    best, best_acc = None, -1.0
    for epoch in range(epochs):
        t = time.perf_counter()
        model.train()
        order = rng.permutation(len(x))
        for i in range(0, len(order), ccfg.batch_size):
            j = order[i:i + ccfg.batch_size]
            xb = augment_batch(x[j], rng, ccfg.shift_pixels) if ccfg.augment else x[j]
            loss = torch.nn.functional.cross_entropy(model(torch.from_numpy(np.ascontiguousarray(xb))),
                                                     torch.from_numpy(y[j]))
            opt.zero_grad()
            loss.backward()
            opt.step()
        acc = window_scores(val_sites, model, classes, threshold)["accuracy"]
        print(f"  epoch {epoch + 1}: val window accuracy {acc:.1%} ({time.perf_counter() - t:.0f} s)", flush=True)
        if acc > best_acc:
            best, best_acc = copy.deepcopy(model).eval(), acc
    return best


def save_run(run_dir: Path, out: Path, model) -> None:
    """``out``: a copy of ``run_dir``'s dataset, roi and classifier stages with ``model``'s
    weights as the classifier (module doc)."""
    import torch

    from pipelines.layout import CLASSIFIER_DIR, CLASSIFIER_MODEL
    from pipelines.generate.dataset import SCENES_DIR
    from pipelines.layout import ROI_DIR

    out.mkdir(parents=True)
    for item in run_dir.iterdir():
        if item.is_file():
            shutil.copy2(item, out / item.name)
    for name in (SCENES_DIR, ROI_DIR, CLASSIFIER_DIR):
        shutil.copytree(run_dir / name, out / name)
    torch.save(model.state_dict(), out / CLASSIFIER_DIR / CLASSIFIER_MODEL)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--train-sites", type=int, default=200, help="train sites whose windows train the network")
    ap.add_argument("--epochs", type=int, default=25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-policies", action="store_true", help="leave out the heuristic and raster episodes")
    ap.add_argument("--save-run", default=None, help="a new run directory with the survey-trained classifier")
    args = ap.parse_args()
    if args.train_sites < 1 or args.epochs < 1:
        raise SystemExit("error: --train-sites and --epochs must be at least 1")
    if args.save_run is not None and Path(args.save_run).exists():
        raise SystemExit(f"error: --save-run {args.save_run}: already exists (nothing was written)")

    import torch

    from pipelines.agents.baselines import RasterSurvey, SweepHeuristic
    from pipelines.agents.evaluate import evaluate_policy
    from pipelines.stages.train_agent import make_env
    from pipelines.stages.train_classifier import load_classifier
    from pipelines.config import resolve_config
    from pipelines.stages.upstream import load_perception

    torch.set_num_threads(1)
    cfg = resolve_config(args.preset, [], [])
    a, window = cfg.agent, cfg.agent.raster_window or cfg.survey.max_line_traces
    threshold = cfg.survey.detect_threshold
    run_perception = load_perception(args.run_dir, calibrated=False)
    classes = list(run_perception.classes)
    _, meta = load_classifier(args.run_dir)
    sites = {}
    for split, n in (("train", args.train_sites), ("val", None), ("test", None)):
        t = time.perf_counter()
        env = make_env(cfg, args.run_dir, split, "gain", perception=run_perception)
        count = len(env.sites) if n is None else min(n, len(env.sites))
        sites[split] = [site_windows(env, k, window, with_crops=True) for k in range(count)]
        print(f"{split}: {count} sites, {sum(map(len, sites[split]))} windows ({time.perf_counter() - t:.0f} s)",
              flush=True)
    x, y = crops_and_labels([w for ws in sites["train"] for w in ws], classes)
    print(f"training on {len(x)} train-site window crops", flush=True)
    t = time.perf_counter()
    survey_model = train_on_windows(x, y, sites["val"], classes, meta, cfg.classifier, args.epochs, args.seed,
                                    threshold)
    print(f"trained in {time.perf_counter() - t:.0f} s")
    if args.save_run is not None:
        save_run(Path(args.run_dir), Path(args.save_run), survey_model)
        print(f"wrote {args.save_run} (the run's dataset, RoI detector and the survey-trained classifier)")

    models = {"run's classifier (whole B-scans)": run_perception.classifier, "trained on survey windows": survey_model}
    print(f"\n{'classifier':34s} {'split':5s} {'window acc':>10s} {'oracle':>7s} {'r_i x conf':>10s}")
    for name, model in models.items():
        for split in ("val", "test"):
            s = window_scores(sites[split], model, classes, threshold)
            print(f"{name:34s} {split:5s} {s['accuracy']:10.1%} {s['oracle']:7.1%} {s['rule']:10.1%}")
    if args.no_policies:
        return
    print(f"\n{'classifier':34s} {'split':5s} {'method':10s} {'success':>8s} {'metal':>7s} {'material':>9s}")
    for name, model in models.items():
        perception = copy.copy(run_perception)
        perception.classifier = model
        for split in ("val", "test"):
            env = make_env(cfg, args.run_dir, split, "gain", perception=perception)
            for method, policy in (("heuristic", SweepHeuristic(slow_ri=a.heuristic_slow_ri, pass_m=a.heuristic_pass_m,
                                                                 shift_m=a.heuristic_shift_m,
                                                                 declare_ri=a.heuristic_declare_ri)),
                                   ("raster", RasterSurvey(spacing=a.raster_spacing, window=a.raster_window))):
                s = evaluate_policy(env, policy, a.eval_episodes, seed=a.eval_seed, name=method)["summary"]
                ma = s["material_accuracy"]
                print(f"{name:34s} {split:5s} {method:10s} {s['success_rate']:8.1%} {s['success_rate_metal']:7.1%} "
                      f"{'n/a' if ma is None else f'{ma:.1%}':>9s}", flush=True)


if __name__ == "__main__":
    main()
