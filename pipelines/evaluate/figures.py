"""The report's figures (paper Figs. 7, 8, 10 and the headline comparison) from the
experiment dicts of :mod:`.experiments` and the comparison of the train-agent stage.
Each function writes one PNG atomically and returns its path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipelines.artefacts import save_png

__all__ = ["plot_fig7", "plot_fig8", "plot_fig10", "plot_comparison", "plot_budget_curves", "METHOD_STYLE"]

METHOD_STYLE = {"dqn": ("AC-GPR DQN", "-", "o"), "raster": ("conventional raster", "--", "s"),
                "random": ("random", ":", "x"), "heuristic": ("sweep heuristic", "-.", "^")}
MEDIUM_COLOR = {"dry_sand": "tab:orange", "wet_sand": "tab:blue", "pavement": "tab:grey",
                "heterogeneous": "tab:brown"}
REWARD_COLOR = {"roi": "tab:blue", "class": "tab:orange", "combined": "tab:green", "gain": "tab:red"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    return save_png(fig, path)


def _rate(summary: dict) -> tuple[float, float, float]:
    """Success rate and its 95 % interval in percent."""
    p = summary["success_rate"] or 0.0
    ci = summary.get("success_rate_ci95") or (p, p)
    return 100 * p, 100 * (p - ci[0]), 100 * (ci[1] - p)


def _sweep_panel(ax, rows: list[dict], methods, title: str, xlabel: str, by_medium: bool) -> None:
    for m in methods:
        label, ls, marker = METHOD_STYLE.get(m, (m, "-", "o"))
        groups = sorted({r["medium"] for r in rows}) if by_medium else [None]
        for med in groups:
            sel = sorted((r for r in rows if (med is None or r["medium"] == med) and m in r["methods"]),
                         key=lambda r: r["value"])
            if not sel:
                continue
            x = np.array([r["value"] for r in sel])
            y, lo, hi = np.array([_rate(r["methods"][m]["summary"]) for r in sel]).T
            name = label if med is None else f"{label}, {med.replace('_', ' ')}"
            ax.errorbar(x, y, yerr=[lo, hi] if m == "dqn" else None, ls=ls, marker=marker, capsize=3,
                        color=MEDIUM_COLOR.get(med) if med else None, alpha=1.0 if m == "dqn" else 0.6,
                        label=name)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate w/(w+l) (%)")
    ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def plot_fig7(points: list[dict], methods, path: Path, title: str) -> Path:
    """Success rate versus clay fraction (a) and sand fraction (b), heterogeneous soil."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110, sharey=True)
    for ax, factor, tag in zip(axes, ("clay", "sand"), "ab"):
        _sweep_panel(ax, [r for r in points if r["factor"] == factor], methods,
                     f"({tag}) {factor} fraction analysis", f"{factor} fraction", by_medium=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_fig8(points: list[dict], methods, path: Path, title: str) -> Path:
    """Success rate versus pipe diameter (a) and burial depth (b), one line per medium."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), dpi=110, sharey=True)
    for ax, factor, tag, xl in zip(axes, ("diameter", "depth"), "ab", ("object diameter (m)", "burial depth (m)")):
        _sweep_panel(ax, [r for r in points if r["factor"] == factor], methods,
                     f"({tag}) varying object {factor}", xl, by_medium=True)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


PANELS = (("decay", "AC-GPR (epsilon decay)"), ("fixed", "AC-GPR (epsilon = 0.001)"),
          ("random", "AC-GPR (epsilon = 1)"), ("qlearning", "Q-learning"))


def plot_fig10(curves: list[dict], path: Path, title: str) -> Path:
    """Episode return (moving average) versus env steps per reward type, one panel per
    epsilon policy and one for Q-learning; dotted lines mark the convergence step."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), dpi=110)
    for ax, (panel, name), tag in zip(axes.ravel(), PANELS, "abcd"):
        sel = [c for c in curves if c["panel"] == panel]
        for c in sel:
            color = REWARD_COLOR.get(c["reward"])
            ax.plot(c["steps"], c["moving_average"], color=color, label=f"{c['reward']}")
            if c["steps_to_convergence"] is not None:
                ax.axvline(c["steps_to_convergence"], color=color, ls=":", lw=1)
        ax.set_title(f"({tag}) {name}", fontsize=10)
        ax.set_xlabel("time steps (env steps)")
        ax.set_ylabel("episode return (moving average)")
        ax.grid(alpha=0.3)
        if sel:
            ax.legend(fontsize=8, title="reward", title_fontsize=8)
        else:
            ax.text(0.5, 0.5, "not run", transform=ax.transAxes, ha="center", color="grey")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_comparison(methods: list[dict], path: Path, title: str) -> Path:
    """Headline comparison: success rate (with 95 % interval) and mean steps per method."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), dpi=110)
    labels = [m["label"] for m in methods]
    y = np.arange(len(methods))
    rates = np.array([_rate(m["summary"]) for m in methods]).reshape(-1, 3)
    axes[0].barh(y, rates[:, 0], xerr=[rates[:, 1], rates[:, 2]], color="tab:green", alpha=0.8, capsize=3)
    axes[0].set_xlabel("success rate w/(w+l) (%)")
    axes[0].set_xlim(0, 100)
    steps = [m["summary"]["mean_steps"] or 0.0 for m in methods]
    axes[1].barh(y, steps, color="tab:blue", alpha=0.8)
    axes[1].set_xlabel("mean steps per episode")
    for ax in axes:
        ax.set_yticks(y)
        ax.set_yticklabels(labels if ax is axes[0] else [""] * len(labels), fontsize=8)
        ax.invert_yaxis()
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_budget_curves(budgets: dict, path: Path, title: str) -> Path:
    """Success rate against the step budget (fraction of the raster's full-survey steps) per
    method of the budgeted comparison (``metrics.json`` ``budgets``), bars: the 95 %
    site-bootstrap interval; methods side by side at each budget (a small x offset)."""
    plt = _pyplot()
    methods = budgets["methods"]
    fig, ax = plt.subplots(figsize=(9.5, 5.2))
    n = len(methods)
    span = float(budgets["fractions"][-1] - budgets["fractions"][0]) or 1.0
    width = 0.018 * span
    for i, key in enumerate(budgets.get("order") or list(methods)):
        m = methods[key]
        x = np.asarray(m["fractions"], dtype=float) + (i - (n - 1) / 2) * width
        y = 100 * np.asarray(m["rates"], dtype=float)
        ci = 100 * np.asarray(m["ci"], dtype=float).reshape(-1, 2)
        dqn, oracle = key == budgets.get("subject", "dqn"), key == "oracle"
        ax.errorbar(x, y, yerr=[y - ci[:, 0], ci[:, 1] - y], marker="o" if dqn else ("*" if oracle else "."),
                    ls="--" if oracle else "-", lw=2.2 if dqn else 1.0, capsize=2, color="black" if dqn else None,
                    alpha=1.0 if dqn else 0.75, label=m.get("label", key))
    if budgets.get("target") is not None:
        ax.axhline(100 * budgets["target"], color="grey", lw=0.8, ls=":", label="full raster's success")
    ax.set_xlabel("step budget (fraction of the raster's full-survey steps)")
    ax.set_ylabel("success rate (%)")
    ax.set_xticks(budgets["fractions"])
    ax.set_xticklabels([f"{f:g}\n({b})" for f, b in zip(budgets["fractions"], budgets.get("budgets", budgets["fractions"]))],
                       fontsize=8)
    ax.set_ylim(-3, 103)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    fig.tight_layout()
    return _save(fig, path)
