"""Spread across training seeds: each seed's success figures, their mean, sample standard
deviation, min and max, and the one-cell text the report and comparison tables print."""

from __future__ import annotations

from typing import Any

__all__ = ["SEED_METRICS", "seed_row", "seed_spread", "format_spread"]


def format_spread(v: dict | None, pct: bool = False) -> str:
    """One cell of :func:`seed_spread`'s entry: "mean ± sd (min-max)", in percent if ``pct``."""
    if v is None:
        return "n/a"
    k = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    return f"{k * v['mean']:.1f} ± {k * v['sd']:.1f}{unit} ({k * v['min']:.0f}-{k * v['max']:.0f})"


SEED_METRICS = ("success_rate", "success_rate_metal", "mean_steps")


def seed_row(summary: dict) -> dict:
    return {"wins": summary["wins"], "episodes": summary["episodes"], **{k: summary.get(k) for k in SEED_METRICS}}


def seed_spread(rows: list[dict]) -> dict:
    """Mean, sample standard deviation (0 for one seed), min and max across training seeds of
    each of :data:`SEED_METRICS` in ``rows`` (one dict per seed); None where a seed has none."""
    out: dict[str, Any] = {"seeds": len(rows)}
    for k in SEED_METRICS:
        vals = [r[k] for r in rows]
        if not vals or any(v is None for v in vals):
            out[k] = None
            continue
        mean = sum(vals) / len(vals)
        sd = (sum((v - mean) ** 2 for v in vals) / (len(vals) - 1)) ** 0.5 if len(vals) > 1 else 0.0
        out[k] = {"mean": mean, "sd": sd, "min": min(vals), "max": max(vals)}
    return out
