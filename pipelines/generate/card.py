"""The dataset card of a generated scenes directory: ``scenes.csv``, ``card.md`` (counts per
factor, ranges, cost) and ``examples.png`` (example B-scans per material x medium), plus the
single-B-scan figure of ``acgpr show``. Figures use matplotlib's object API on the Agg canvas
(no display, no global backend switch)."""

from __future__ import annotations

import csv
import io
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ..artefacts import save_png as _save_png
from ..plotting import new_figure as _figure
from ..config import GenerateConfig, PipelineConfig
from ..scenes.spec import SceneSpec, spec_fields
from . import shards

CATEGORICAL = ("material", "medium", "surface", "fill", "split")
NUMERIC = ("diameter", "depth", "x_offset", "sand", "clay", "mv_lo", "mv_hi", "line_length")


def _atomic_text(path: Path, text: str) -> Path:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_scenes_csv(path: str | Path, specs: list[SceneSpec], cfg: GenerateConfig) -> Path:
    """One row per scene: every SceneSpec field of its world (factors, seed, split) and its shard file."""
    names = spec_fields(cfg.scenes.materials)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(names) + ["shard"])
    for s in specs:
        row = [getattr(s, f) for f in names]
        w.writerow([repr(v) if isinstance(v, float) else v for v in row]
                   + [shards.shard_name(s.scene_id // cfg.shard_size)])
    return _atomic_text(Path(path), buf.getvalue())


def factor_counts(specs: list[SceneSpec], cfg: GenerateConfig) -> dict[str, Any]:
    """Counts per categorical factor (and material x medium), ranges of the numeric ones."""
    out: dict[str, Any] = {}
    for name in CATEGORICAL:
        out[f"per_{name}"] = dict(sorted(Counter(getattr(s, name) for s in specs).items()))
    out["per_material_medium"] = {f"{a}/{b}": n for (a, b), n in
                                  sorted(Counter((s.material, s.medium) for s in specs).items())}
    out["per_frequency"] = {f"{f / 1e6:g} MHz": len(specs) for f in cfg.frequencies}
    out["ranges"] = {name: {"min": float(min(getattr(s, name) for s in specs)),
                            "mean": float(np.mean([getattr(s, name) for s in specs])),
                            "max": float(max(getattr(s, name) for s in specs))} for name in NUMERIC}
    return out


def box_coverage(scenes_dir: str | Path, n_shards: int) -> dict[str, Any]:
    """How many in-window truth boxes end inside the survey line on both sides (the whole
    visible hyperbola is in the B-scan), overall and per frequency and medium, from the shards'
    ``truth_box_x``, ``truth_in_window``, ``line_length``, ``medium`` and ``frequencies``."""
    groups: dict[str, list[int]] = {}

    def add(key: str, inside: bool) -> None:
        g = groups.setdefault(key, [0, 0])
        g[0] += 1
        g[1] += int(inside)

    for k in range(n_shards):
        data = shards.load_shard(Path(scenes_dir) / shards.shard_name(k), verify=False)
        half = data["line_length"][:, None] / 2.0
        box = data["truth_box_x"]
        inside = (box[..., 0] > -half + 1e-9) & (box[..., 1] < half - 1e-9)
        for i in range(inside.shape[0]):
            for j, f in enumerate(data["frequencies"]):
                if bool(data["truth_in_window"][i, j]):
                    for key in ("all", f"{f / 1e6:g} MHz", str(data["medium"][i])):
                        add(key, bool(inside[i, j]))
    return {key: {"in_window": n, "inside_line": m, "fraction": m / n if n else None}
            for key, (n, m) in groups.items()}


def _table(title: str, counts: dict[str, int], total: int) -> list[str]:
    lines = [f"| {title} | scenes | share |", "|---|---:|---:|"]
    lines += [f"| {k} | {v} | {100 * v / max(total, 1):.1f} % |" for k, v in counts.items()]
    return lines + [""]


def write_card(path: str | Path, cfg: PipelineConfig, specs: list[SceneSpec], manifest: dict) -> Path:
    """``card.md``: what the dataset is, counts per factor, ranges, cost and the files."""
    g = cfg.generate
    counts = manifest["counts"]
    n = len(specs)
    cost = manifest["cost"]
    lengths = [sp.line_length for sp in specs]
    spacing = (f"a quarter wavelength in the soil at {max(g.frequencies) / 1e6:g} MHz" if g.trace_spacing == 0
               else f"{g.trace_spacing * 100:.3g} cm")
    lines = [f"# Dataset card: acgpr scenes ({cfg.preset} preset)", "",
             f"{n} scenes x {len(g.frequencies)} antenna frequencies = {counts['bscans']} B-scans, "
             f"each {g.n_traces} traces x {g.n_samples} samples over {g.time_window * 1e9:g} ns "
             f"({g.store_dtype}), in {counts['shards']} shard(s) of up to {g.shard_size} scenes.", "",
             f"Config hash `{manifest['config_hash'][:16]}`; seed {g.seed}; "
             f"frequencies {', '.join(f'{f / 1e6:g} MHz' for f in g.frequencies)}; "
             f"survey lines {min(lengths):.2f}-{max(lengths):.2f} m ({spacing} between traces, "
             f"at most {g.line_length:g} m).", "",
             "Simulated with acgpr's 2-D TMz FDTD engine (gprMax 4.0.1 semantics); traces are Ez at the "
             "receiver, resampled with an anti-aliasing low-pass to the fixed time axis. Ground truth "
             "(`truth_*` arrays) comes from the scene geometry and the medium's velocity.", "",
             "## Counts per factor", ""]
    for name in CATEGORICAL:
        lines += _table(name, counts[f"per_{name}"], n)
    lines += _table("material / medium", counts["per_material_medium"], n)
    coverage = manifest["counts"].get("truth_boxes_inside_line") or {}
    if coverage:
        lines += ["## Whole hyperbolas", "",
                  "In-window truth boxes (apex inside the record) that end inside the survey line on both "
                  "sides, so the B-scan holds the apex and both visible legs:", "",
                  "| group | in window | inside the line | fraction |", "|---|---:|---:|---:|"]
        for key, c in coverage.items():
            frac = f"{c['fraction']:.3f}" if c["fraction"] is not None else "-"
            lines.append(f"| {key} | {c['in_window']} | {c['inside_line']} | {frac} |")
        lines.append("")
    lines += ["## Ranges of the continuous factors", "", "| factor | min | mean | max |", "|---|---:|---:|---:|"]
    for name, r in counts["ranges"].items():
        lines.append(f"| {name} | {r['min']:.4g} | {r['mean']:.4g} | {r['max']:.4g} |")
    lines += ["", "## Cost", "",
              f"Engine time per scene (all frequencies): mean {cost['mean_seconds']:.3g} s "
              f"(min {cost['min_seconds']:.3g}, max {cost['max_seconds']:.3g}); "
              f"mean {cost['mean_cell_updates']:.3g} cell updates per scene."]
    p = cost.get("paper_estimate")
    if p:
        cpu = f"{p['cpu_hours']:.1f} h on the CPU of the machine that made this dataset" if "cpu_hours" in p else ""
        lines.append(f"The paper preset ({p['bscans']} B-scans) is {p['cell_updates']:.3g} cell updates: "
                     f"{cpu}{'; ' if cpu else ''}{p['gpu_hours']:.1f} h on one GPU at an assumed "
                     f"{p['assumed_gpu_cells_per_second'] / 1e9:.0f} Gcells/s.")
    lines += ["", "## Files", "",
              "- `shard-NNNNN.npz`: traces (scenes, frequencies, traces, samples), every factor, `truth_*`;",
              "- `shards.json`: sha256 and size of each complete shard, measured cost;",
              "- `scenes.csv`: one row per scene; `manifest.json`: config, versions, counts, checksums;",
              "- `examples.png`: one B-scan per material and medium (middle frequency).", ""]
    return _atomic_text(Path(path), "\n".join(lines))


def _clim(img: np.ndarray) -> float:
    v = float(np.percentile(np.abs(img), 99.5)) if img.size else 1.0
    return v if v > 0 else 1.0


def _bscan_axes(ax, img: np.ndarray, dt: float, title: str, fontsize: int = 8):
    n_traces, n_samples = img.shape
    lim = _clim(img)
    ax.imshow(img.T, aspect="auto", cmap="gray", vmin=-lim, vmax=lim, interpolation="nearest",
              extent=(-0.5, n_traces - 0.5, n_samples - 0.5, -0.5))
    ax.set_title(title, fontsize=fontsize)
    return ax


def plot_examples(scenes_dir: str | Path, specs: list[SceneSpec], cfg: GenerateConfig, out: str | Path) -> Path:
    """A grid of example B-scans: rows = materials, columns = media, the middle frequency of
    the first scene of each pair (background-removed so the hyperbola shows)."""
    scenes_dir = Path(scenes_dir)
    materials = list(dict.fromkeys(s.material for s in specs))
    media = list(dict.fromkeys(s.medium for s in specs))
    k = len(cfg.frequencies) // 2
    cache: dict[int, dict] = {}
    fig = _figure(2.4 * len(media) + 0.6, 2.2 * len(materials) + 0.6)
    axes = fig.subplots(len(materials), len(media), squeeze=False)
    for i, mat in enumerate(materials):
        for j, med in enumerate(media):
            ax = axes[i][j]
            hit = next((s for s in specs if s.material == mat and s.medium == med), None)
            if hit is None:
                ax.text(0.5, 0.5, "no scene", ha="center", va="center", transform=ax.transAxes)
                ax.set_axis_off()
                continue
            shard_k = hit.scene_id // cfg.shard_size
            if shard_k not in cache:
                cache[shard_k] = shards.load_shard(scenes_dir / shards.shard_name(shard_k), verify=False)
            data = cache[shard_k]
            pos = int(np.flatnonzero(data["scene_id"] == hit.scene_id)[0])
            img = data["traces"][pos, k].astype(np.float32)
            img = img - img.mean(axis=0, keepdims=True)
            _bscan_axes(ax, img, float(data["dt"]),
                        f"{mat} / {med}\nd={hit.diameter * 100:.0f} cm, z={hit.depth * 100:.0f} cm")
            _draw_truth(ax, data, pos, k)
            ax.tick_params(labelsize=6)
    fig.suptitle(f"example B-scans at {cfg.frequencies[k] / 1e6:g} MHz (mean trace removed)", fontsize=10)
    fig.tight_layout()
    return _save_png(fig, Path(out))


def truth_box(data: dict[str, np.ndarray], pos: int, k: int) -> tuple[float, float, float, float] | None:
    """(trace_lo, trace_hi, sample_lo, sample_hi) of the ground-truth box in stored indices."""
    for tr_key, sa_key in (("truth_box_trace", "truth_box_sample"), ("truth_box_traces", "truth_box_samples")):
        if tr_key in data and sa_key in data:
            tr = np.asarray(data[tr_key][pos, k], dtype=float)
            sa = np.asarray(data[sa_key][pos, k], dtype=float)
            return float(tr[0]), float(tr[1]), float(sa[0]), float(sa[1])
    if "truth_box" in data:
        b = np.asarray(data["truth_box"][pos, k], dtype=float)
        if b.shape == (4,):
            return tuple(float(v) for v in b)  # type: ignore[return-value]
    return None


def truth_apex(data: dict[str, np.ndarray], pos: int, k: int) -> tuple[float, float] | None:
    """(trace, sample) of the ground-truth apex in stored indices."""
    if "truth_apex_trace" in data and "truth_apex_sample" in data:
        return float(data["truth_apex_trace"][pos, k]), float(data["truth_apex_sample"][pos, k])
    return None


def _draw_truth(ax, data, pos: int, k: int) -> None:
    from matplotlib.patches import Rectangle

    n_traces, n_samples = data["traces"].shape[2:]

    box = truth_box(data, pos, k)
    if box is not None:
        t0, t1, s0, s1 = box
        ax.add_patch(Rectangle((t0, s0), t1 - t0, s1 - s0, fill=False, edgecolor="tab:red", linewidth=1.2))
    apex = truth_apex(data, pos, k)
    if apex is not None:
        ax.plot([apex[0]], [apex[1]], marker="+", color="tab:orange", markersize=8)
    ax.set_xlim(-0.5, n_traces - 0.5)   # an apex after the window is off the picture
    ax.set_ylim(n_samples - 0.5, -0.5)


def render_bscan(data: dict[str, np.ndarray], pos: int, k: int, out: str | Path, source: str = "",
                 raw: bool = False) -> Path:
    """``acgpr show``: one B-scan with its labels, ground-truth box (red) and apex (orange);
    the mean trace (direct wave, flat reflections) is removed unless ``raw``."""
    n_freq = data["traces"].shape[1]
    if not 0 <= k < n_freq:
        raise IndexError(f"frequency index {k} out of range (0 to {n_freq - 1})")
    img = data["traces"][pos, k].astype(np.float32)
    if not raw:
        img = img - img.mean(axis=0, keepdims=True)
    dt = float(data["dt"])
    f = float(data["frequencies"][k])
    label = {name: data[name][pos].item() for name in shards.SPEC_FIELDS}
    fig = _figure(7.5, 5.5)
    ax = fig.add_subplot(1, 1, 1)
    _bscan_axes(ax, img, dt, "")
    _draw_truth(ax, data, pos, k)
    ax.set_xlabel("trace (red box: ground-truth RoI, +: hyperbola apex)")
    ax.set_ylabel(f"time sample (dt = {dt * 1e12:.1f} ps)")
    ax.set_title(f"scene {label['scene_id']} ({label['split']}) at {f / 1e6:g} MHz: {label['material']} "
                 f"({label['fill']}), d = {label['diameter'] * 100:.1f} cm, depth {label['depth'] * 100:.1f} cm, "
                 f"x {label['x_offset'] * 100:+.1f} cm\n{label['medium']}, {label['surface']} surface, "
                 f"S {label['sand']:.2f}, C {label['clay']:.2f}, mv {label['mv_lo']:.3f}-{label['mv_hi']:.3f}"
                 + ("" if raw else "; mean trace removed") + (f"   [{source}]" if source else ""), fontsize=8)
    fig.tight_layout()
    return _save_png(fig, Path(out))
