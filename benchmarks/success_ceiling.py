"""How far any survey policy could go with this perceptor: the success ceiling of a run's sites
(docs/experiments.md, "2026-12-18 (evening)").

    python benchmarks/success_ceiling.py data/quick --split val [--train-sites 240]

For every site of ``--split``, straight lines through the area's centre at four headings (0,
45, 90 and 135 degrees) are driven edge to edge at the fast speed, at each configuration, by
the same private survey env the offline raster uses (the env's own trace accounting), and
every window of W traces at half-window strides is perceived (RoI detector + classifier, raw
softmax) and judged by the success test (docs/design.md sections 7 and 12). Per subset of
headings x frequencies the script prints, over the sites:

- ``oracle``: some window of the subset would win a declaration (the most any selection of
  windows, online or offline, can reach with these looks);
- ``r_i x conf``: the window with the best r_i x confidence is declared (the raster's rule);
- ``learned`` (with ``--train-sites N``): the window with the highest success probability
  predicted by a logistic regression on the perceptor's outputs (r_i, confidence, the class
  probabilities, predicted class x frequency, the RoI's size and place in the window),
  fitted on the first N train sites' windows;
- ``material``: the share of the subset's classified windows whose class is right.

Each site counts once (the raster's episodes on one site are all alike). No training of a
policy; the run's build-roi and train-classifier stages must be done.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

#: (direction index of the env's 8 headings, start point as a fraction of the area side)
HEADINGS: tuple[tuple[int, tuple[float, float]], ...] = (
    (0, (0.0, 0.5)), (2, (0.5, 0.0)), (1, (0.0, 0.0)), (3, (1.0, 0.0)))
HEADING_DEGREES = (0, 90, 45, 135)


def site_windows(env, site: int, window: int, with_crops: bool = False) -> list[dict]:
    """Every window of the site's full lines (module doc): one dict per window; with
    ``with_crops`` also the classifier's input crop (64, 64) of its RoI ("crop", None without
    an RoI), the site's material ("material") and whether the RoI holds the true apex
    ("apex_in": the success test with the right material)."""
    from pipelines.agents.baselines import RasterSurvey, room_along
    from pipelines.classifier.data import classifier_input
    from pipelines.survey.judge import judge_window

    if env.n_directions != 8:
        raise ValueError(f"the ceiling's headings are indices of 8 directions (the env has {env.n_directions})")
    renv = RasterSurvey(spacing=env.sites[site].area, window=window).survey_env(env, site)
    s, per, c = renv.sites[0], renv.perception, env.config
    fast = int(np.argmax(c.speeds))
    out = []
    for line, (direction, (fx, fy)) in enumerate(HEADINGS):
        for freq in range(env.n_frequencies):
            renv.reset(seed=0, options={"site": 0, "position": (fx * s.area, fy * s.area), "freq": freq})
            steps = 0
            while room_along(renv.position, renv.heading(direction), s.area) > 1e-6:
                *_, truncated, _ = renv.step(renv.encode_action(direction, fast, freq))
                steps += 1
                if truncated:
                    break
            bscan, points = renv.line_bscan(), renv.line_points()
            n = len(bscan)
            starts = (sorted(set(range(0, n - window + 1, window // 2)) | {n - window}) if n > window else [0])
            for i in starts:
                p = per.perceive(bscan[i:i + window], s.dt)
                pred = None if p.predicted_index is None else per.classes[p.predicted_index]
                pts = points[i:i + window]
                box = p.box or (0, 0, 0, 0)
                out.append({
                    "line": line, "freq": freq, "steps": steps, "r_i": p.r_i, "confidence": p.confidence,
                    "classified": p.classified, "probabilities": p.probabilities,
                    "box": (box[0] / window, box[1] / bscan.shape[1], box[2] / window, box[3] / bscan.shape[1]),
                    "right": pred == s.material,
                    "win": judge_window(s, pts, freq, p.box, pred, p.confidence, c.detect_threshold),
                    "win_metal": judge_window(s, pts, freq, p.box, pred, p.confidence, c.detect_threshold,
                                              metal_only=True)})
                if with_crops:
                    crop = (None if p.box is None else
                            classifier_input(bscan[i:i + window], s.dt, per.crop_detector, p.box,
                                             spec=per.crop_spec)[0])
                    apex_in = judge_window(s, pts, freq, p.box, s.material, 1.0, c.detect_threshold)
                    out[-1].update(crop=crop, material=s.material, apex_in=apex_in)
    return out


def features(w: dict, n_freq: int) -> np.ndarray:
    """The learned selector's inputs of one window (module doc)."""
    probs = np.asarray(w["probabilities"], np.float64)
    k = len(probs)
    pred = np.eye(k)[int(np.argmax(probs))] * float(w["classified"])
    freq = np.eye(n_freq)[w["freq"]]
    t0, s0, t1, s1 = w["box"]
    centre = 0.5 * (t0 + t1)
    return np.concatenate([[w["r_i"], min(w["r_i"], 2.0) ** 2, w["confidence"], float(w["confidence"] >= 0.5),
                            float(w["classified"])], probs, pred, freq, np.outer(pred, freq).ravel(),
                           [t1 - t0, s1 - s0, centre, (centre - 0.5) ** 2, 0.5 * (s0 + s1)]])


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1e-3):
    """Logistic regression (L-BFGS, L2 on the standardised weights); returns a scorer."""
    import torch

    mu, sd = x.mean(0), x.std(0) + 1e-6
    xt = torch.tensor((x - mu) / sd, dtype=torch.float64)
    yt = torch.tensor(y, dtype=torch.float64)
    w = torch.zeros(x.shape[1], dtype=torch.float64, requires_grad=True)
    b = torch.zeros(1, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w, b], max_iter=500)

    def closure():
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(xt @ w + b, yt) + l2 * (w ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    wn, bn = w.detach().numpy(), float(b.detach().numpy()[0])
    return lambda z: ((z - mu) / sd) @ wn + bn


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--split", default="val", help="sites: val (to choose) or test (to report)")
    ap.add_argument("--train-sites", type=int, default=0,
                    help="fit the learned selector on this many train sites (0: leave it out)")
    args = ap.parse_args()
    if args.train_sites < 0:
        raise SystemExit(f"error: --train-sites {args.train_sites}: expected a count >= 0")

    from pipelines.stages.train_agent import make_env
    from pipelines.config import resolve_config
    from pipelines.stages.upstream import load_perception

    cfg = resolve_config(args.preset, [], [])
    window = cfg.agent.raster_window or cfg.survey.max_line_traces
    perception = load_perception(args.run_dir, calibrated=False)
    t = time.perf_counter()
    env = make_env(cfg, args.run_dir, args.split, "gain", perception=perception)
    sites = [site_windows(env, k, window) for k in range(len(env.sites))]
    n_freq = env.n_frequencies
    print(f"{args.split}: {len(sites)} sites, {sum(map(len, sites))} windows ({time.perf_counter() - t:.0f} s)")
    scorer = None
    if args.train_sites:
        t = time.perf_counter()
        tenv = make_env(cfg, args.run_dir, "train", "gain", perception=perception)
        train = [w for k in range(min(args.train_sites, len(tenv.sites))) for w in site_windows(tenv, k, window)]
        x = np.array([features(w, n_freq) for w in train])
        scorer = fit_logistic(x, np.array([w["win"] for w in train], np.float64))
        print(f"learned selector: {len(train)} train windows, {np.mean([w['win'] for w in train]):.1%} winning "
              f"({time.perf_counter() - t:.0f} s)")

    subsets = [((0,), (n_freq // 2,)), ((0,), tuple(range(n_freq))), ((0, 1), tuple(range(n_freq))),
               ((0, 1, 2, 3), (n_freq // 2,)), ((0, 1, 2, 3), tuple(range(n_freq)))]
    print(f"{'headings (deg)':16s} {'freqs':8s} {'line steps':>10s} {'oracle':>7s} {'r_i x conf':>11s} "
          f"{'learned':>8s} {'material':>9s}   metal vs non-metal: oracle / r_i x conf")
    for lines, freqs in subsets:
        win = {"oracle": [], "score": [], "learned": [], "oracle_m": [], "score_m": []}
        right, steps = [], []
        for ws in sites:
            sub = [w for w in ws if w["line"] in lines and w["freq"] in freqs]
            best = max(sub, key=lambda w: w["r_i"] * w["confidence"] if w["classified"] else -1.0)
            win["oracle"].append(any(w["win"] for w in sub))
            win["oracle_m"].append(any(w["win_metal"] for w in sub))
            win["score"].append(best["win"])
            win["score_m"].append(best["win_metal"])
            if scorer is not None:
                s = scorer(np.array([features(w, n_freq) for w in sub]))
                win["learned"].append(sub[int(np.argmax(s))]["win"])
            right += [w["right"] for w in sub if w["classified"]]
            steps.append(sum({(w["line"], w["freq"]): w["steps"] for w in sub}.values()))
        learned = f"{np.mean(win['learned']):8.1%}" if win["learned"] else f"{'-':>8s}"
        print(f"{','.join(str(HEADING_DEGREES[k]) for k in lines):16s} {','.join(map(str, freqs)):8s} "
              f"{np.mean(steps):10.1f} {np.mean(win['oracle']):7.1%} {np.mean(win['score']):11.1%} {learned} "
              f"{np.mean(right):9.1%}   {np.mean(win['oracle_m']):.1%} / {np.mean(win['score_m']):.1%}")


if __name__ == "__main__":
    main()
