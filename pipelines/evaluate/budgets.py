"""Success against a step budget (docs/design.md section 9; issue #30).

A reviewer asks what a survey method achieves in a given number of steps, beside the
conventional raster that needs the whole area. A **budget** is a fraction of the raster's
full-survey steps on the site (:func:`raster_full_steps`; default fractions
:data:`DEFAULT_FRACTIONS` = 0.15, 0.30, 0.45, 0.60, 1.00), turned into whole steps by
:func:`budget_steps` (floor, at least 1: a budget is never more than its fraction).

Under a budget of n steps the survey env (:mod:`pipelines.survey.env`, "Step budget") ends an
episode after step n with a declaration of what its judge's belief holds then. So a method's
outcome under every budget comes either

- from **one unbudgeted episode** of a policy that never reads the budget
  (:func:`record_episode` keeps each step's ``info["declare_success"]``;
  :func:`outcomes_from_record` scores it: under budget n the episode's own ending if it came
  at or before step n, else what a declaration after step n would have been judged), or
- from **one episode per budget** for a policy that reads it (the env's ``step_budget`` reset
  option, :func:`outcomes_under_budgets`; an offline policy with ``with_budget(n)``, such as
  :class:`pipelines.agents.surveyors.CutRaster`, makes its own budgeted survey).

Either way the result is a success matrix (episodes x budgets), and :func:`success_curve`
gives the success rate at every budget with its site-bootstrap interval
(:mod:`pipelines.evaluate.statistics`; the same site draws for every budget, so the curve's
replicates are whole curves), the area under the curve (trapezoid over the budget
fractions; divided by the fractions' span it is the mean success over the range) with its
interval, and :func:`budget_to_match` the smallest budget at which the method reaches a
target rate, e.g. the raster's full-survey success.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipelines.agents.evaluate import play_episode

from .statistics import (bootstrap_replicates, discordant_counts, holm, mcnemar_exact, site_bootstrap_difference,
                         site_groups)

__all__ = ["DEFAULT_FRACTIONS", "budget_steps", "raster_full_steps", "comparison_budgets", "outcomes_from_record",
           "success_matrix", "JUDGES", "record_episode", "outcomes_under_budgets", "area_under_curve", "success_curve", "budget_to_match",
           "compare_methods"]

#: The budgets of the comparison, as fractions of the raster's full-survey steps.
DEFAULT_FRACTIONS: tuple[float, ...] = (0.15, 0.30, 0.45, 0.60, 1.00)


def budget_steps(full_steps: int, fractions=DEFAULT_FRACTIONS) -> np.ndarray:
    """Whole-step budgets (int64, one per fraction): floor(fraction x ``full_steps``), at least 1."""
    f = np.asarray(fractions, dtype=np.float64).reshape(-1)
    if np.any(f <= 0):
        raise ValueError(f"budget fractions must be positive (got {f.tolist()})")
    if int(full_steps) < 1:
        raise ValueError(f"full_steps must be at least 1 (got {full_steps})")
    return np.maximum(1, np.floor(f * int(full_steps) + 1e-9)).astype(np.int64)


def raster_full_steps(env, raster=None, site: int = 0) -> int:
    """The steps of ``raster``'s (default: :class:`~pipelines.agents.baselines.RasterSurvey`)
    full survey of ``env``'s site ``site``: its boustrophedon driven in its private env with the
    perceptor switched off (the path does not depend on what it sees)."""
    from pipelines.agents.baselines import RasterSurvey

    raster = RasterSurvey() if raster is None else raster
    renv = raster.survey_env(env, site)
    renv.config = replace(renv.config, min_line_traces=10 ** 9)  # motion only: the perceptor never runs
    freq = env.n_frequencies // 2 if raster.freq is None else int(raster.freq)
    _, _, info = raster._drive_lines(renv, env.config, freq, None)
    return int(info["steps"])


def comparison_budgets(cfg, env, fractions=None) -> tuple[int, list[int]]:
    """(the raster's full-survey steps on ``env``'s first site, the budgets of ``fractions``
    (default ``cfg.evaluate.budgets``) in steps): the raster of the headline
    (``agent.raster_spacing``, ``agent.raster_window``)."""
    from pipelines.agents.baselines import RasterSurvey

    a = cfg.agent
    fractions = cfg.evaluate.budgets if fractions is None else fractions
    full = raster_full_steps(env, RasterSurvey(spacing=a.raster_spacing, window=a.raster_window))
    return full, [int(b) for b in budget_steps(full, tuple(float(f) for f in fractions))]


def outcomes_from_record(declare_success, final_success: bool, declared: bool, budgets) -> np.ndarray:
    """Success (bool, one per budget) of a budget-blind policy's unbudgeted episode under each
    of ``budgets`` (steps), as the env's budget would have judged it (module doc).

    declare_success: (T,) bool, entry t - 1 whether a declaration after step t would succeed
    (``info["declare_success"]`` of step t); T = the episode's steps. final_success,
    declared: the episode's own outcome and whether it ended by a declaration (on step T).

    Budget n < T: ``declare_success[n - 1]``; n = T: the declaration's outcome if the episode
    declared on step T, else the budget's declaration (``declare_success[T - 1]``: the env's
    budget declares even when another limit ends that step); n > T: the episode ended on its
    own first, with ``final_success`` (a truncation is a loss).
    """
    ds = np.asarray(declare_success, dtype=bool).reshape(-1)
    T = ds.size
    if T < 1:
        raise ValueError("an episode has at least one step")
    b = np.asarray(budgets, dtype=np.int64).reshape(-1)
    if np.any(b < 1):
        raise ValueError("budgets are whole numbers of steps >= 1")
    out = np.empty(b.size, dtype=bool)
    for i, n in enumerate(b):
        if n < T:
            out[i] = ds[n - 1]
        elif n == T:
            out[i] = bool(final_success) if declared else ds[T - 1]
        else:
            out[i] = bool(final_success)
    return out


#: the judges a record is scored by: the env's own, the last window's, the fused belief's
JUDGES = ("env", "window", "belief")


def success_matrix(records: list[dict], budgets, judge: str = "env") -> np.ndarray:
    """(episodes, budgets) bool: :func:`outcomes_from_record` of each of ``records``
    (:func:`record_episode`'s dicts) as ``judge`` (one of :data:`JUDGES`) would score them."""
    if judge not in JUDGES:
        raise ValueError(f"judge must be one of {', '.join(JUDGES)} (got {judge!r})")
    key = "" if judge == "env" else f"_{judge}"
    return np.array([outcomes_from_record(r[f"declare_success{key}"], r[f"success{key}"], r["declared"], budgets)
                     for r in records], dtype=bool).reshape(len(records), -1)


def record_episode(env, policy, site: int, seed: int, options: dict | None = None) -> dict:
    """One episode of an online ``policy`` (``act(obs, info)``, optional ``reset(env, obs,
    info)``) on ``env``'s site ``site`` reset with ``seed`` (evaluation protocol,
    :mod:`pipelines.agents.evaluate`), keeping every step's ``declare_success`` and each judge's
    (``declare_success_window``, ``_belief``): ``{"site", "seed", "steps", "declared", "success",
    "truncated", "truncation_reason", "declare_success" (T,) bool, "declare_success_window" (T,),
    "declare_success_belief" (T,), "success_window", "success_belief"}``; a judge's ``success_*``
    is its verdict on the episode's declaration (the declaring step's state: declaring moves
    nothing), False when the episode did not declare."""
    keys = ("declare_success", "declare_success_window", "declare_success_belief")
    flags: dict[str, list[bool]] = {k: [] for k in keys}

    def keep(i: dict) -> None:
        for k in keys:
            flags[k].append(bool(i[k]))

    info, _, terminated, truncated = play_episode(getattr(env, "unwrapped", env), policy, site, seed, options,
                                                  on_step=keep)
    declared = bool(info["declared"])
    out = {"site": int(site), "seed": int(seed), "steps": int(info["steps"]), "declared": declared,
           "success": bool(info["success"]), "truncated": bool(truncated and not terminated),
           "truncation_reason": info["truncation_reason"], **{k: np.array(v, dtype=bool) for k, v in flags.items()}}
    for judge in ("window", "belief"):
        out[f"success_{judge}"] = bool(declared and flags[f"declare_success_{judge}"][-1])
    return out


def outcomes_under_budgets(env, policy, budgets, n_episodes: int, seed: int = 10_000) -> tuple[np.ndarray, np.ndarray]:
    """(success (n_episodes, n_budgets) bool, sites (n_episodes,)): ``policy`` run once per
    budget on the evaluation protocol's episodes (episode i on site i mod n_sites, seed + i).
    An offline policy with ``with_budget(n)`` (returning one that surveys within n steps and
    has ``run_episode(env, site, seed)``) runs that; an online policy runs in ``env`` reset
    with the ``step_budget`` option."""
    base = getattr(env, "unwrapped", env)
    b = np.asarray(budgets, dtype=np.int64).reshape(-1)
    out = np.zeros((int(n_episodes), b.size), dtype=bool)
    sites = np.array([i % len(base.sites) for i in range(int(n_episodes))], dtype=np.int64)
    for j, n in enumerate(b):
        if hasattr(policy, "with_budget"):
            p = policy.with_budget(int(n))
            for i in range(int(n_episodes)):
                out[i, j] = bool(p.run_episode(base, site=int(sites[i]), seed=seed + i)["success"])
        elif hasattr(policy, "run_episode"):
            raise ValueError(f"{getattr(policy, 'name', policy)!r} surveys offline and has no with_budget(n)")
        else:
            for i in range(int(n_episodes)):
                out[i, j] = record_episode(base, policy, int(sites[i]), seed + i, {"step_budget": int(n)})["success"]
    return out, sites


def area_under_curve(rates, fractions) -> float:
    """The trapezoid area under success ``rates`` against budget ``fractions`` (ascending)."""
    r = np.asarray(rates, dtype=np.float64).reshape(-1)
    f = np.asarray(fractions, dtype=np.float64).reshape(-1)
    if r.shape != f.shape or r.size < 2:
        raise ValueError("one rate per budget fraction, at least two of them")
    if np.any(np.diff(f) <= 0):
        raise ValueError("budget fractions must be strictly ascending")
    return float(np.sum(0.5 * (r[1:] + r[:-1]) * np.diff(f)))


def success_curve(success, sites, fractions=DEFAULT_FRACTIONS, n_boot: int = 2000, seed: int = 0,
                  level: float = 0.95) -> dict:
    """Success against budget (module doc) from ``success`` (episodes, budgets) bool on
    ``sites`` (episodes,): ``{"fractions", "rates", "ci" (per budget, site bootstrap),
    "area", "area_ci", "mean_rate" (area / the fractions' span), "mean_rate_ci", "n_episodes",
    "n_sites", "n_boot", "level"}``."""
    s = np.asarray(success, dtype=np.float64)
    f = np.asarray(fractions, dtype=np.float64).reshape(-1)
    if s.ndim != 2 or s.shape[1] != f.size:
        raise ValueError(f"success must be (episodes, {f.size} budgets), got {s.shape}")
    reps = np.stack([bootstrap_replicates(s[:, j], sites, n_boot, seed) for j in range(f.size)], axis=1)
    lo, hi = (1 - level) / 2, (1 + level) / 2
    rates = s.mean(axis=0)
    area = area_under_curve(rates, f)
    rep_area = np.array([area_under_curve(r, f) for r in reps])
    span = float(f[-1] - f[0])
    a_lo, a_hi = (float(v) for v in np.quantile(rep_area, [lo, hi]))
    return {"fractions": f.tolist(), "rates": rates.tolist(),
            "ci": [tuple(float(v) for v in np.quantile(reps[:, j], [lo, hi])) for j in range(f.size)],
            "area": area, "area_ci": (a_lo, a_hi), "mean_rate": area / span, "mean_rate_ci": (a_lo / span, a_hi / span),
            "n_episodes": int(s.shape[0]), "n_sites": int(site_groups(sites)[0].size), "n_boot": int(n_boot),
            "level": float(level)}


def budget_to_match(rates, fractions, target: float) -> float | None:
    """The smallest budget fraction whose success rate reaches ``target`` (e.g. the raster's
    full-survey success), or None when no budget does."""
    r = np.asarray(rates, dtype=np.float64).reshape(-1)
    f = np.asarray(fractions, dtype=np.float64).reshape(-1)
    if r.shape != f.shape:
        raise ValueError("one rate per budget fraction")
    hit = np.flatnonzero(r >= float(target) - 1e-12)
    return None if hit.size == 0 else float(f[hit].min())


def compare_methods(matrices: dict, sites, fractions=DEFAULT_FRACTIONS, reference: str | None = None,
                    subject: str | None = None, exclude=(), n_boot: int = 2000, seed: int = 0,
                    level: float = 0.95) -> dict:
    """Several methods' success matrices ``matrices`` (name -> (episodes, budgets) bool, the
    same episodes on ``sites``) side by side: each one's :func:`success_curve` (the same site
    draws for every method) with ``budget_to_match`` the smallest budget reaching the
    ``reference``'s rate at the largest budget (``target``; the full raster's success when the
    largest fraction is 1), and the exact McNemar test of ``subject`` against every other method
    not in ``exclude`` at every budget, Holm-adjusted over that whole family, beside the paired
    site-bootstrap interval of the difference of their rates (McNemar counts episodes as
    independent; the bootstrap resamples sites). Returns ``{"fractions", "reference", "subject",
    "target", "methods": {name: curve}, "mcnemar": [{"method", "fraction", "b" (subject won, the
    other lost), "c", "p", "p_holm", "difference" (subject - other), "difference_ci"}], "n_episodes", "n_sites",
    "half_width": {"max", "median"} of the intervals over every method and budget}``."""
    f = [float(v) for v in np.asarray(fractions, dtype=np.float64).reshape(-1)]
    mats = {k: np.asarray(v, dtype=bool) for k, v in matrices.items()}
    for k, v in mats.items():
        if v.shape != (np.asarray(sites).size, len(f)):
            raise ValueError(f"{k}: success must be (episodes, {len(f)} budgets), got {v.shape}")
    curves = {k: success_curve(v, sites, f, n_boot=n_boot, seed=seed, level=level) for k, v in mats.items()}
    target = None if reference is None else float(curves[reference]["rates"][-1])
    for c in curves.values():
        c["budget_to_match"] = None if target is None else budget_to_match(c["rates"], f, target)
    tests = []
    if subject is not None:
        for k, v in mats.items():
            if k == subject or k in exclude:
                continue
            for j, frac in enumerate(f):
                b, c = discordant_counts(mats[subject][:, j], v[:, j])
                d = site_bootstrap_difference(mats[subject][:, j], v[:, j], sites, n_boot, seed, level)
                tests.append({"method": k, "fraction": frac, "b": b, "c": c, "p": mcnemar_exact(b, c),
                              "difference": d["difference"], "difference_ci": d["ci"]})
        for t, adj in zip(tests, holm([t["p"] for t in tests])):
            t["p_holm"] = float(adj)
    halves = [0.5 * (hi - lo) for c in curves.values() for lo, hi in c["ci"]]
    return {"fractions": f, "reference": reference, "subject": subject, "target": target, "methods": curves,
            "order": list(curves),
            "mcnemar": tests, "n_episodes": int(np.asarray(sites).size), "n_sites": int(site_groups(sites)[0].size),
            "half_width": {"max": float(max(halves)) if halves else None,
                           "median": float(np.median(halves)) if halves else None}}
