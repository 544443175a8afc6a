"""The separability ceiling: how well a pipe's class can be told from its apex echo.

Inputs are the random matched triplets of :mod:`pipelines.probe.study` (echoes relative to the
direct wave's peak). Each echo gets band-limited noise of RMS ``NOISE_DB`` dB of the direct
wave (receiver noise and clutter as one floor; a seeded draw per echo), then two models are
scored by 5-fold cross-validation grouped by triplet (a scene's three pipes never straddle
train and test), every prediction out of fold:

* logistic regression on physical features (:data:`FEATURES`, :func:`physical_features`);
* a small 1-D CNN on the echo from 2 periods before its onset, scaled to its own peak, with
  the log peak ratio and the soil's eps_r beside it (a B-scan gives the soil's velocity from
  the hyperbola's shape, so the classifier may know it).

Tasks: metal vs non-metal (air and partly filled), metal vs water-filled non-metal, PVC vs
concrete (every fill; the pipes share the diameter band and the depths), the three classes;
and, as the floor, PVC vs concrete from diameter and depth alone. Accuracy is reported by
frequency, overall and per band of the scene's contrast |eps_r(soil) - eps_r(wall)|
(steel's contrast is undefined: metal tasks are reported overall), with Wilson 95 % intervals;
each also over the visible echoes alone (noise-free peak >= ``VISIBLE_SNR`` x the noise RMS).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from pipelines.scenes.noise import band_noise
from pipelines.stats import wilson_interval
from pipelines.probe.scene import Pipe, soil_at, time_window

NOISE_DB = -60.0
#: An echo is visible when its noise-free peak is at least this many times the noise RMS (20 dB).
VISIBLE_SNR = 10.0
FEATURES = ("log10 peak / direct", "largest lobe sign", "first lobe sign", "onset (periods)",
            "late energy share", "second peak delay (periods)", "second / first peak",
            "spectral centroid / f", "soil eps_r")
CONTRAST_BANDS = ((0.0, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, math.inf))
SEGMENT = 256  # samples of the CNN's input (32 periods at 8 samples per period)
FOLDS = 5


def with_noise(echoes: np.ndarray, dt: float, frequency: float, level_db: float,
               seed: int) -> np.ndarray:
    """``echoes`` (..., n) relative to the direct wave, each with its own band noise of RMS
    10^(level_db / 20)."""
    rng = np.random.default_rng(seed)
    flat = echoes.reshape(-1, echoes.shape[-1]).astype(np.float64)
    level = 10.0 ** (level_db / 20.0)
    out = np.stack([e + band_noise(len(e), dt, frequency, level, rng) for e in flat])
    return out.reshape(echoes.shape)


def _lobes(echo: np.ndarray) -> np.ndarray:
    """Indices of the local extrema of |echo| (sign changes of the derivative)."""
    d = np.diff(echo)
    return np.flatnonzero((d[:-1] > 0) != (d[1:] > 0)) + 1


def physical_features(echo: np.ndarray, dt: float, frequency: float, eps_soil: float) -> np.ndarray:
    """The :data:`FEATURES` of one echo (n,) relative to the direct wave; float64 (9,)."""
    a = np.abs(echo)
    peak = float(a.max()) + 1e-30
    k_peak = int(np.argmax(a))
    onset = int(np.argmax(a >= 0.1 * peak))
    lobes = _lobes(echo)
    strong = lobes[a[lobes] >= 0.3 * peak] if len(lobes) else np.array([k_peak])
    first = int(strong[0]) if len(strong) else k_peak
    period = 1.0 / (frequency * dt)  # samples per period
    energy = echo ** 2
    late = float(energy[int(onset + 3 * period):].sum() / (energy.sum() + 1e-60))
    # the second envelope peak: the largest lobe at least one period away from the first
    far = lobes[np.abs(lobes - k_peak) >= period] if len(lobes) else lobes
    if len(far):
        k2 = int(far[np.argmax(a[far])])
        second_delay, second_ratio = (k2 - k_peak) / period, float(echo[k2] / echo[k_peak])
    else:
        second_delay, second_ratio = 0.0, 0.0
    spec = np.abs(np.fft.rfft(echo[max(onset - int(2 * period), 0):]))
    fr = np.fft.rfftfreq(len(echo[max(onset - int(2 * period), 0):]), dt)
    centroid = float((spec * fr).sum() / (spec.sum() + 1e-30) / frequency)
    return np.array([math.log10(peak), np.sign(echo[k_peak]), np.sign(echo[first]), onset / period,
                     late, second_delay, second_ratio, centroid, eps_soil])


def cnn_segment(echo: np.ndarray, dt: float, frequency: float, length: int = SEGMENT) -> np.ndarray:
    """The echo from 2 periods before its onset, ``length`` samples, scaled to its own peak."""
    a = np.abs(echo)
    peak = float(a.max()) + 1e-30
    onset = int(np.argmax(a >= 0.1 * peak))
    start = max(0, onset - int(round(2.0 / (frequency * dt))))
    seg = np.zeros(length)
    part = echo[start:start + length]
    seg[:len(part)] = part / peak
    return seg


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score 95 % interval of a proportion (:func:`pipelines.stats.wilson_interval`);
    (nan, nan) for n = 0."""
    return wilson_interval(successes, n, z) or (float("nan"), float("nan"))


def logistic_oof(X: np.ndarray, y: np.ndarray, groups: np.ndarray, seed: int) -> np.ndarray:
    """Out-of-fold predictions of a standardised logistic regression (grouped 5-fold)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import StratifiedGroupKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    pred = np.empty(len(y), dtype=int)
    for tr, te in StratifiedGroupKFold(FOLDS, shuffle=True, random_state=seed).split(X, y, groups):
        model = make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))
        model.fit(X[tr], y[tr])
        pred[te] = model.predict(X[te])
    return pred


def cnn_oof(segments: np.ndarray, scalars: np.ndarray, y: np.ndarray, groups: np.ndarray,
            seed: int, epochs: int = 40) -> np.ndarray:
    """Out-of-fold predictions of the small 1-D CNN (grouped 5-fold; Adam 1e-3, batch 64)."""
    from sklearn.model_selection import StratifiedGroupKFold

    n_classes = int(y.max()) + 1
    pred = np.empty(len(y), dtype=int)
    for fold, (tr, te) in enumerate(StratifiedGroupKFold(FOLDS, shuffle=True, random_state=seed)
                                    .split(segments, y, groups)):
        torch.manual_seed(seed * 100 + fold)
        mu, sd = scalars[tr].mean(0), scalars[tr].std(0) + 1e-9
        xs = torch.tensor(segments[:, None, :], dtype=torch.float32)
        xv = torch.tensor((scalars - mu) / sd, dtype=torch.float32)
        yt = torch.tensor(y, dtype=torch.long)
        net = EchoNet(scalars.shape[1], n_classes)
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        gen = torch.Generator().manual_seed(seed * 100 + fold)
        trt = torch.tensor(tr)
        for _ in range(epochs):
            net.train()
            for idx in trt[torch.randperm(len(tr), generator=gen)].split(64):
                opt.zero_grad()
                loss = torch.nn.functional.cross_entropy(net(xs[idx], xv[idx]), yt[idx])
                loss.backward()
                opt.step()
        net.eval()
        with torch.no_grad():
            pred[te] = net(xs[te], xv[te]).argmax(1).numpy()
    return pred


class EchoNet(nn.Module):
    """Three strided 1-D convolutions pooled to 8 positions, beside ``n_scalars`` scalars,
    then two dense layers to ``n_classes`` logits. Input (batch, 1, SEGMENT), (batch, n_scalars)."""

    def __init__(self, n_scalars: int, n_classes: int):
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv1d(1, 16, 7, stride=2, padding=3), nn.ReLU(),
            nn.Conv1d(16, 32, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv1d(32, 32, 5, stride=2, padding=2), nn.ReLU(), nn.AdaptiveAvgPool1d(8),
            nn.Flatten())
        self.head = nn.Sequential(nn.Linear(32 * 8 + n_scalars, 64), nn.ReLU(), nn.Linear(64, n_classes))

    def forward(self, x: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.conv(x), s], dim=1))


TASKS = ("metal vs non-metal (air, partial)", "metal vs water-filled non-metal", "pvc vs concrete",
         "three-class")


def task_samples(fill: np.ndarray, task: str) -> list[tuple[int, int, int]]:
    """(triplet, member, label) of every sample of ``task``; members 0 steel, 1 pvc, 2 concrete;
    ``fill`` (n,) indexes air, water, partial."""
    out = []
    for k, f in enumerate(fill.astype(int)):
        if task == TASKS[0] and f != 1:
            out += [(k, 0, 0), (k, 1, 1), (k, 2, 1)]
        elif task == TASKS[1] and f == 1:
            out += [(k, 0, 0), (k, 1, 1), (k, 2, 1)]
        elif task == TASKS[2]:
            out += [(k, 1, 0), (k, 2, 1)]
        elif task == TASKS[3]:
            out += [(k, 0, 0), (k, 1, 1), (k, 2, 2)]
    return out


def band_name(lo: float, hi: float) -> str:
    return f"{lo:g}+" if math.isinf(hi) else f"{lo:g}-{hi:g}"


def score_rows(frequency: float | str, task: str, model: str, pred: np.ndarray, y: np.ndarray,
               contrast: np.ndarray | None, visible: np.ndarray | None = None,
               fill: np.ndarray | None = None) -> list[dict]:
    """Accuracy overall and per contrast band (when ``contrast`` is given), with intervals;
    with ``visible`` (bool per sample) also over the visible samples alone ("visible", and
    each band's "<band> visible"); with ``fill`` (index into air, water, partial per sample)
    also per fill ("fill <name>", with visible-only and >= 2 contrast variants). ``frequency``
    in Hz, or a label such as "all"."""
    rows = []
    everyone = np.ones(len(y), dtype=bool)
    bands = [("all", everyone)]
    if visible is not None:
        bands.append(("visible", visible))
    if fill is not None:
        for k, name in enumerate(("air", "water", "partial")):
            sel = fill == k
            bands.append((f"fill {name}", sel))
            if visible is not None:
                bands.append((f"fill {name} visible", sel & visible))
                if contrast is not None:
                    bands.append((f"fill {name} visible, contrast 2+", sel & visible & (contrast >= 2.0)))
    if contrast is not None:
        for lo, hi in CONTRAST_BANDS:
            sel = (contrast >= lo) & (contrast < hi)
            bands.append((band_name(lo, hi), sel))
            if visible is not None:
                bands.append((band_name(lo, hi) + " visible", sel & visible))
    for name, sel in bands:
        n = int(sel.sum())
        hits = int((pred[sel] == y[sel]).sum())
        lo, hi = wilson(hits, n)
        majority = float(np.bincount(y[sel]).max() / n) if n else float("nan")
        recalls = [float((pred[sel & (y == c)] == c).mean()) for c in np.unique(y[sel])] if n else []
        rows.append({"frequency_mhz": frequency / 1e6 if isinstance(frequency, float) else frequency,
                     "task": task, "model": model, "contrast": name, "n": n,
                     "accuracy": round(hits / n, 3) if n else float("nan"),
                     "ci95": f"{lo:.2f}-{hi:.2f}" if n else "", "majority": round(majority, 3),
                     "balanced": round(float(np.mean(recalls)), 3) if n else float("nan")})
    return rows


def study_rows(out: Path, frequencies: list[float], seed: int = 0,
               noise_levels: tuple[float, ...] = (NOISE_DB, -40.0, -80.0),
               with_cnn: bool = True, n_triplets: int | None = None) -> list[dict]:
    """The separability table from the ``triplets-<MHz>.npz`` files under ``out``: at each
    noise level (dB of the direct wave; the CNN at the first only), every task per frequency
    and with the features of all frequencies side by side (``frequency_mhz`` "all"); and at
    the first level once more with the echoes cut at the bore's top (:func:`bore_top_echoes`,
    ``window`` "bore top" against "far side").
    ``n_triplets``: the first that many triplets of each file (None: all; the files must agree)."""
    data = [_first(np.load(Path(out) / f"triplets-{int(f / 1e6)}.npz", allow_pickle=False), n_triplets)
            for f in frequencies]
    if len({len(d["fill"]) for d in data}) > 1:
        raise ValueError(f"the triplet files under {out} hold different numbers of triplets; pass n_triplets")
    rows: list[dict] = []
    runs = [(level, "far side") for level in noise_levels] + [(noise_levels[0], "bore top")]
    for level, window in runs:
        per_f = []
        for fi, (f, d) in enumerate(zip(frequencies, data)):
            dt = float(d["dt"])
            clean = d["echoes"] if window == "far side" else bore_top_echoes(d, f)
            echoes = with_noise(clean, dt, f, level, seed + 1000 * fi)
            visible = np.abs(clean).max(axis=-1) >= VISIBLE_SNR * 10.0 ** (level / 20.0)
            cnn = with_cnn and level == noise_levels[0] and window == "far side"
            r, feats = _frequency_rows(f, echoes, visible, dt, d, seed, cnn)
            rows += [dict(x, noise_db=level, window=window) for x in r]
            per_f.append(feats)
        if len(per_f) > 1:
            for task in per_f[0]:
                X = np.hstack([feats[task][0] for feats in per_f])
                _, y, k, contrast, vis, by_fill = per_f[0][task]
                vis = np.any([feats[task][4] for feats in per_f], axis=0)  # visible at some frequency
                rows += [dict(x, noise_db=level, window=window) for x in
                         score_rows("all", task, "logistic (features)", logistic_oof(X, y, k, seed), y,
                                    contrast, vis, by_fill)]
    return rows


def bore_top_echoes(data: dict, frequency: float) -> np.ndarray:
    """The triplets' echoes cut after the window a bore-top survey would record: each
    triplet's latest bore top (:func:`pipelines.probe.scene.two_way_times`) plus the
    window's tail (``WINDOW_TAIL_PERIODS``); zero after it. Same shape as ``data["echoes"]``."""
    echoes = np.array(data["echoes"], copy=True)
    dt = float(data["dt"])
    for k in range(len(echoes)):
        soil = soil_at(data["sand"][k], data["clay"][k], data["mv"][k], frequency)
        pipes = [Pipe("pvc", data["diameter"][k], data["wall_pvc"][k], data["eps_pvc"][k], 0.0, "air"),
                 Pipe("concrete", data["diameter"][k], data["wall_concrete"][k], data["eps_concrete"][k],
                      data["sigma_concrete"][k], "air")]
        end = time_window(pipes, soil, float(data["depth"][k]), frequency, far_side=False)
        echoes[k, :, int(math.ceil(end / dt)):] = 0.0
    return echoes


def _first(data, n: int | None) -> dict:
    """The arrays of a triplets file, cut to its first ``n`` triplets (scalars kept)."""
    out = {k: data[k] for k in data.files}
    if n is not None:
        out = {k: (v[:n] if v.ndim and len(v) == len(data["fill"]) else v) for k, v in out.items()}
    return out


def _frequency_rows(f: float, echoes: np.ndarray, visible: np.ndarray, dt: float, data, seed: int,
                    with_cnn: bool) -> tuple[list[dict], dict]:
    """Rows of every task at one frequency, and each task's (features, labels, triplets,
    contrast, visible, fill). ``visible``: bool (n_triplets, 3)."""
    rows: list[dict] = []
    feats = {}
    eps = data["eps_soil"]
    fill = data["fill"]
    wall_eps = np.stack([np.full(len(eps), np.nan), data["eps_pvc"], data["eps_concrete"]], axis=1)
    for task in TASKS:
        samples = task_samples(fill, task)
        if len({a for a, _, _ in samples}) < FOLDS:
            warnings.warn(f"separability: '{task}' has fewer than {FOLDS} triplets at "
                          f"{f / 1e6:g} MHz; left out")
            continue
        k, m, y = (np.array(v) for v in zip(*samples))
        X = np.stack([physical_features(echoes[a, b], dt, f, eps[a]) for a, b in zip(k, m)])
        contrast = np.abs(eps[k] - wall_eps[k, m]) if task == TASKS[2] else None
        vis = visible[k, m]
        by_fill = fill[k].astype(int) if task in (TASKS[2], TASKS[3]) else None
        feats[task] = (X, y, k, contrast, vis, by_fill)
        rows += score_rows(f, task, "logistic (features)", logistic_oof(X, y, k, seed), y, contrast, vis,
                           by_fill)
        if with_cnn:
            seg = np.stack([cnn_segment(echoes[a, b], dt, f) for a, b in zip(k, m)])
            scal = X[:, [0, 8]]
            rows += score_rows(f, task, "1-D CNN", cnn_oof(seg, scal, y, k, seed), y, contrast, vis,
                               by_fill)
        if task == TASKS[2]:
            size = np.stack([data["diameter"][k], data["depth"][k]], axis=1)
            rows += score_rows(f, task, "logistic (diameter, depth)", logistic_oof(size, y, k, seed), y,
                               contrast, vis)
    return rows, feats


def overall_table(rows: list[dict]) -> list[dict]:
    """One row per task x model, a column per frequency: overall accuracy [interval]."""
    out: dict[tuple, dict] = {}
    for r in rows:
        if r["contrast"] != "all":
            continue
        key = (r["window"], r["noise_db"], r["task"], r["model"])
        row = out.setdefault(key, {"window": r["window"], "noise dB": r["noise_db"], "task": r["task"],
                                   "model": r["model"], "n": r["n"], "majority": r["majority"]})
        row[_freq(r)] = _cell(r)
    return list(out.values())


def _cell(r: dict, with_n: bool = False) -> str:
    if not r["n"]:
        return "-"
    text = f"{r['accuracy']:.2f} [{r['ci95']}] bal. {r['balanced']:.2f}"
    return text + (f", n {r['n']}, majority {r['majority']:.2f}" if with_n else "")


def _freq(r: dict) -> str:
    f = r["frequency_mhz"]
    return f"{f} (fused)" if isinstance(f, str) else f"{f:g} MHz"


def band_table(rows: list[dict], noise_db: float = NOISE_DB) -> list[dict]:
    """PVC vs concrete at ``noise_db``: one row per model x contrast band, a column per frequency."""
    out: dict[tuple, dict] = {}
    for r in rows:
        if (r["task"] != TASKS[2] or r["contrast"] == "all" or r["noise_db"] != noise_db
                or r["window"] != "far side" or r["contrast"].startswith("fill")):
            continue
        row = out.setdefault((r["model"], r["contrast"]), {"model": r["model"], "contrast": r["contrast"]})
        row[_freq(r)] = _cell(r, with_n=True)
    return list(out.values())


def fill_table(rows: list[dict], noise_db: float = NOISE_DB) -> list[dict]:
    """PVC vs concrete and three classes per fill at ``noise_db`` (far-side windows): one row
    per task x model x fill subset, a column per frequency."""
    out: dict[tuple, dict] = {}
    for r in rows:
        if (not r["contrast"].startswith("fill") or r["noise_db"] != noise_db
                or r["window"] != "far side"):
            continue
        key = (r["task"], r["model"], r["contrast"])
        row = out.setdefault(key, {"task": r["task"], "model": r["model"], "subset": r["contrast"]})
        row[_freq(r)] = _cell(r, with_n=True)
    return list(out.values())
