"""Would fusing more looks at the pipe name its material better? Agreement of the classifier's
windows over one pipe (docs/experiments.md, "2026-12-21 (afternoon)").

    python benchmarks/window_agreement.py data/quick --split test [--lines 24]

For every site of ``--split``, ``--lines`` lines edge to edge through the area's central square
(random headings and configurations: the recipe of the classifier's training windows,
:func:`pipelines.survey.views.crossing_lines`) are cut into full W-trace windows at half-window
strides (:func:`pipelines.survey.views.site_windows`), and the windows whose RoI holds the true
apex (``apex_in``: the ones a declaration can win on) are classified by the run's classifier.
Fusing them all is the best case of the episode belief (docs/design.md section 12): an oracle
gate that keeps exactly the windows over the apex. The script prints, over the sites with at
least ``--min-windows`` such windows:

- ``window``: the mean accuracy of one apex window (site-weighted: each site counts once);
- ``fused (sum log p)``: the material of the episode belief's fusion
  (:func:`pipelines.classifier.calibration.fuse_log_probabilities`) of the site's apex windows
  (raw softmax; neither a temperature nor the independence correction tau changes the argmax
  of a sum of log-probabilities);
- ``majority``: the most frequent predicted class;
- ``ICC``: the intra-site correlation of a window being right (0: the windows' errors are
  independent and fusing sharpens; 1: every window of a site is right or every one is wrong,
  and fusing gains nothing), from the one-way variance decomposition;
- the sites' distribution over their share of right apex windows;

per material, over all, and per material and fill (solid, air, water). No training; the run's
build-roi and train-classifier stages must be done.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def site_apex_probabilities(run_dir: str, cfg, split: str, n_lines: int,
                            seed: int) -> tuple[list[tuple[int, np.ndarray, str]], tuple[str, ...]]:
    """(label, probabilities (m, K) of the site's apex windows, the pipe's fill) per site of
    ``split``, and the classifier's class names (the labels index them)."""
    from pipelines.stages.train_classifier import load_classifier
    from pipelines.classifier.train import evaluate
    from pipelines.stages.build_roi import load_roi_detector
    from pipelines.stages.upstream import run_sites
    from pipelines.survey.views import crossing_lines, site_windows

    detector, a, b = load_roi_detector(run_dir)
    model, meta = load_classifier(run_dir)
    crop_detector = meta.get("detector_config") or detector
    classes = meta["classes"]
    s = cfg.survey
    w = s.max_line_traces
    out = []
    for i, site in enumerate(run_sites(s, run_dir, split)):
        rng = np.random.default_rng([seed, i])
        lines = crossing_lines(rng, site.area, n_lines, s.n_directions, site.n_frequencies, s.central)
        ws = site_windows(site, lines, detector, crop_detector, classes, window=w, stride=max(1, w // 2),
                          min_traces=w, spacing=s.trace_spacing, a=a, b=b,
                          detect_threshold=s.detect_threshold, site_index=i, crop_spec=meta["crop_spec"])
        ws = ws.take(np.flatnonzero(ws.apex_in))
        label = list(classes).index(site.material)
        probs = evaluate(model, ws.crops, ws.labels)[2] if len(ws) else np.zeros((0, len(classes)))
        out.append((label, probs, str(site.scene.get("fill", "?"))))
    return out, tuple(classes)


def agreement(rows: list[tuple], min_windows: int) -> dict:
    """The module doc's figures over ``rows`` (label, probabilities (m, K), ...) with m >= min_windows."""
    from pipelines.classifier.calibration import fuse_log_probabilities

    kept = [(r[0], r[1]) for r in rows if len(r[1]) >= min_windows]
    if not kept:
        return {"sites": 0}
    share = np.array([np.mean(p.argmax(1) == y) for y, p in kept])
    fused = np.array([fuse_log_probabilities(np.log(np.clip(p, 1e-12, None))).argmax() == y for y, p in kept])
    majority = np.array([np.bincount(p.argmax(1), minlength=p.shape[1]).argmax() == y for y, p in kept])
    n = np.array([len(p) for _, p in kept], dtype=np.float64)
    # one-way ANOVA estimate of the intra-class correlation of the 0/1 "window is right"
    k, N = len(kept), n.sum()
    grand = float(np.sum(share * n) / N)
    msb = float(np.sum(n * (share - grand) ** 2) / max(k - 1, 1))
    msw = float(np.sum(n * share * (1.0 - share)) / max(N - k, 1))
    n0 = (N - np.sum(n ** 2) / N) / max(k - 1, 1)
    icc = (msb - msw) / (msb + (n0 - 1.0) * msw) if msb + (n0 - 1.0) * msw > 0 else float("nan")
    hist = np.histogram(share, bins=(0.0, 0.2, 0.4, 0.6, 0.8, 1.0 + 1e-9))[0]
    return {"sites": k, "windows_per_site": float(n.mean()), "window": float(share.mean()),
            "fused": float(fused.mean()), "majority": float(majority.mean()), "icc": float(icc),
            "share_hist": hist.tolist()}


def main() -> None:
    from pipelines.config import preset
    from pipelines.generate.dataset import with_dataset_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--split", default="test")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--lines", type=int, default=24, help="crossing lines per site")
    ap.add_argument("--min-windows", type=int, default=3, help="fewest apex windows for a site to count")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = with_dataset_config(preset(args.preset), args.run_dir)
    t = time.perf_counter()
    rows, classes = site_apex_probabilities(args.run_dir, cfg, args.split, args.lines, args.seed)
    print(f"{args.split}: {len(rows)} sites, {args.lines} crossing lines each, "
          f"{sum(len(r[1]) for r in rows)} apex windows ({time.perf_counter() - t:.0f} s)")
    print(f"{'material':15s} {'sites':>5s} {'win/site':>8s} {'window':>7s} {'fused':>6s} {'majority':>8s} "
          f"{'ICC':>5s}  sites by share of right windows 0-.2/.2-.4/.4-.6/.6-.8/.8-1")
    fills = sorted({r[2] for r in rows})
    groups = [(c, [r for r in rows if r[0] == k]) for k, c in enumerate(classes)] + [("all", rows)]
    groups += [(f"{c} {f}", [r for r in rows if r[0] == k and r[2] == f]) for k, c in enumerate(classes)
               for f in fills]
    for name, sub in groups:
        g = agreement(sub, args.min_windows)
        if not g["sites"]:
            print(f"{name:15s} {0:5d}")
            continue
        print(f"{name:15s} {g['sites']:5d} {g['windows_per_site']:8.1f} {g['window']:7.1%} {g['fused']:6.1%} "
              f"{g['majority']:8.1%} {g['icc']:5.2f}  {' / '.join(str(h) for h in g['share_hist'])}")


if __name__ == "__main__":
    main()
