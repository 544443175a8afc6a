"""Evaluate a survey policy on held-out sites: success rate w / (w + l), material accuracy,
operating cost, and one row per episode (docs/design.md section 8-9; paper section V).

    from pipelines.agents.evaluate import evaluate_policy, AgentPolicy
    res = evaluate_policy(lambda: test_env, AgentPolicy(dqn_agent), n_episodes=100, seed=10_000)
    res["summary"]["success_rate"]

Protocol. Episode i runs on site ``i mod n_sites`` of the env (so every policy sees the same
sites in the same order) and resets with ``seed + i`` (the same start positions for every
policy). A policy is any of:

- an object with ``run_episode(env, site, seed) -> row`` (the offline raster survey);
- an object with ``act(obs, info) -> action`` and optionally ``reset(env, obs, info)`` (the
  heuristic, random, and the :class:`AgentPolicy` / :class:`SB3Policy` adapters);
- a plain callable ``policy(obs, info) -> action``.

Scoring. A **win** is a declaration the env judges a success (the declared RoI contains the
true apex of the declared line and the material is right); everything else is a **loss**:
failed declarations *and* truncations (battery, area, trace or step limit). success_rate =
w / (w + l) = wins / episodes; ``success_rate_metal`` the same with metal vs non-metal for
the material (what the physics lets any method resolve). material_accuracy = right materials among the declared
episodes that carried a prediction (None when nothing was declared). Operating cost per
episode: env steps, distance (m), traces, battery used (fraction of the env's capacity, from
its drain rates; > 1 only for the raster, which runs without the env's limits). Means are over
all episodes, and also over successful episodes only (``*_success``).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

from pipelines.stats import wilson_interval

from .baselines import battery_used, scene_factors

__all__ = ["evaluate_policy", "summarise", "by_views", "AgentPolicy", "SB3Policy", "wilson_interval", "ROW_FIELDS"]

#: The columns every per-episode row has (the raster adds its own diagnostics).
ROW_FIELDS: tuple[str, ...] = (
    "episode", "site", "scene_id", "medium", "material", "diameter", "depth", "sand", "clay", "fill", "surface",
    "declared", "success", "success_metal", "truncated", "truncation_reason", "predicted_material", "material_correct",
    "confidence", "views", "steps", "distance_m", "traces", "battery_used", "return", "frequency_index",
)


class AgentPolicy:
    """Adapter: an agent of this package (``act(obs, epsilon[, info])``) as a policy acting
    with a fixed ``epsilon`` (0 = greedy)."""

    def __init__(self, agent: Any, epsilon: float = 0.0, name: str | None = None):
        self.agent, self.epsilon = agent, float(epsilon)
        self.name = name or type(agent).__name__
        self.wants_info = bool(getattr(agent, "wants_info", False))

    def act(self, obs: Any, info: dict) -> int:
        if self.wants_info:
            return int(self.agent.act(obs, self.epsilon, info))
        return int(self.agent.act(obs, self.epsilon))


class SB3Policy:
    """Adapter: a stable-baselines3 model (``predict(obs, deterministic)``) as a policy."""

    def __init__(self, model: Any, deterministic: bool = True, name: str = "sb3"):
        self.model, self.deterministic, self.name = model, bool(deterministic), name

    def act(self, obs: Any, info: dict) -> int:
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return int(np.asarray(action).reshape(-1)[0])




def widest_half_width(n: int, z: float = 1.96) -> float:
    """The widest half-width of the Wilson interval over all success rates of ``n`` episodes
    (at a rate of 1/2, where the interval is widest), as a fraction."""
    den = 1.0 + z * z / n
    return z * math.sqrt(0.25 / n + z * z / (4 * n * n)) / den


def episodes_for_half_width(half_width: float, z: float = 1.96) -> int:
    """The fewest episodes whose Wilson interval is at most ``half_width`` (a fraction, e.g.
    0.08) either side at every success rate."""
    if not 0 < half_width < 0.5:
        raise ValueError(f"half_width must be in (0, 0.5), got {half_width}")
    n = 1
    while widest_half_width(n, z) > half_width:
        n += 1
    return n


def _mean(rows: list[dict], key: str) -> float | None:
    vals = [float(r[key]) for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def summarise(rows: list[dict]) -> dict:
    """The summary of per-episode rows (module doc)."""
    n = len(rows)
    wins = sum(1 for r in rows if r["success"])
    declared = [r for r in rows if r["declared"]]
    judged = [r for r in declared if r.get("material_correct") is not None]
    succ = [r for r in rows if r["success"]]
    reasons: dict[str, int] = {}
    for r in rows:
        if r["truncated"]:
            reasons[str(r["truncation_reason"])] = reasons.get(str(r["truncation_reason"]), 0) + 1
    out = {
        "episodes": n, "wins": wins, "losses": n - wins,
        "success_rate": wins / n if n else None,
        "success_rate_ci95": wilson_interval(wins, n),
        "success_rate_metal": (sum(1 for r in rows if r.get("success_metal")) / n) if n else None,
        "success_rate_metal_ci95": wilson_interval(sum(1 for r in rows if r.get("success_metal")), n),
        "declared_rate": len(declared) / n if n else None,
        "failed_declarations": len(declared) - wins,
        "truncations": sum(1 for r in rows if r["truncated"]),
        "truncation_reasons": reasons,
        "material_accuracy": (sum(1 for r in judged if r["material_correct"]) / len(judged)) if judged else None,
        "material_judged": len(judged),
    }
    for key in ("steps", "distance_m", "traces", "battery_used", "return"):
        out[f"mean_{key}"] = _mean(rows, key)
    for key in ("steps", "distance_m", "traces", "battery_used"):
        out[f"mean_{key}_success"] = _mean(succ, key)
    out["by_views"] = by_views(rows)
    return out


def by_views(rows: list[dict], top: int = 3) -> list[dict]:
    """Success rate and material accuracy of the declared episodes grouped by the number of
    views their belief fused (1, 2, ..., ``top`` or more; empty groups and rows without
    ``views`` are left out)."""
    out = []
    declared = [r for r in rows if r["declared"] and r.get("views") is not None and int(r["views"]) > 0]
    for k in range(1, top + 1):
        g = [r for r in declared if (int(r["views"]) >= k if k == top else int(r["views"]) == k)]
        if not g:
            continue
        judged = [r for r in g if r.get("material_correct") is not None]
        wins = sum(1 for r in g if r["success"])
        out.append({"views": f"{k}+" if k == top else str(k), "episodes": len(g),
                    "success_rate": wins / len(g), "success_rate_ci95": wilson_interval(wins, len(g)),
                    "material_accuracy": (sum(1 for r in judged if r["material_correct"]) / len(judged))
                    if judged else None})
    return out


def play_episode(env, policy, site: int, seed: int, options: dict | None = None,
                 on_step: Callable[[dict], None] | None = None) -> tuple[dict, float, bool, bool]:
    """One episode of the evaluation protocol: ``env`` reset on ``site`` with ``seed`` (and
    ``options``), ``policy`` (``act(obs, info)`` or a callable; optional ``reset(env, obs,
    info)``) acting to the end. ``on_step(info)`` sees every step's info. Returns (the last
    info, the return, terminated, truncated)."""
    obs, info = env.reset(seed=seed, options={**(options or {}), "site": site})
    if hasattr(policy, "reset"):
        policy.reset(env, obs, info)
    act = policy.act if hasattr(policy, "act") else policy
    total, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        obs, r, terminated, truncated, info = env.step(act(obs, info))
        total += float(r)
        if on_step is not None:
            on_step(info)
    return info, total, terminated, truncated


def _episode(env, policy, site: int, seed: int, options: dict | None = None) -> dict:
    info, total, terminated, truncated = play_episode(env, policy, site, seed, options)
    s = env.sites[site]
    c = env.config
    pred = info["declared_material"]
    declared = bool(info["declared"])
    dist, traces = float(info["distance_m"]), int(info["traces"])
    return {
        "site": int(site), "scene_id": int(s.scene_id), **scene_factors(s),
        "declared": declared, "success": bool(info["success"]), "success_metal": bool(info["success_metal"]),
        "truncated": bool(truncated and not terminated),
        "truncation_reason": info["truncation_reason"],
        "predicted_material": pred if declared else None,
        "material_correct": (pred == s.material) if (declared and pred is not None) else None,
        "confidence": float(info["belief_confidence"] if c.evidence else info["confidence"]),
        "views": int(info["views"]), "steps": int(info["steps"]), "distance_m": dist,
        "traces": traces, "battery_used": battery_used(c, dist, traces), "return": total,
        "frequency_index": int(info["frequency_index"]),
    }


def evaluate_policy(env_factory: Callable[[], Any] | Any, policy: Any, n_episodes: int, seed: int = 10_000,
                    name: str | None = None, log: Callable[[str], None] | None = None,
                    options: dict | None = None) -> dict:
    """Run ``n_episodes`` episodes of ``policy`` (module doc) on the env ``env_factory()``
    (or an env instance) and return ``{"name", "summary", "episodes", "seconds"}``;
    ``summary`` has success_rate (w / (w + l), truncations are losses), material_accuracy,
    mean steps / distance_m / traces / battery_used and more (:func:`summarise`); each row of
    ``episodes`` has :data:`ROW_FIELDS` (site id and scene factors included). ``options``: more
    reset options for every episode of an online policy (e.g. ``{"step_budget": n}``; the site
    is always the protocol's)."""
    env = env_factory() if callable(env_factory) and not hasattr(env_factory, "step") else env_factory
    base = getattr(env, "unwrapped", env)
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1 (got {n_episodes})")
    label = name or getattr(policy, "name", type(policy).__name__)
    rows = []
    t0 = time.perf_counter()
    for i in range(int(n_episodes)):
        site = i % len(base.sites)
        if hasattr(policy, "run_episode"):
            row = policy.run_episode(base, site=site, seed=seed + i)
        else:
            row = _episode(base, policy, site, seed + i, options)
        rows.append({"episode": i, **row})
        if log is not None and ((i + 1) % max(1, n_episodes // 5) == 0 or i + 1 == n_episodes):
            wins = sum(r["success"] for r in rows)
            log(f"{label}: {i + 1}/{n_episodes} episodes, success {wins}/{i + 1}, "
                f"{time.perf_counter() - t0:.0f} s")
    return {"name": label, "summary": summarise(rows), "episodes": rows, "seconds": time.perf_counter() - t0}
