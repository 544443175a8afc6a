"""Success against a step budget for the budgeted comparison's baselines, on synthetic sites
(issue #30; docs/design.md sections 8-9; not wired into `acgpr run`).

    python benchmarks/budget_curves.py [--scenes RUN_DIR] [--sites 12] [--episodes-per-site 2] \
        [--prob 0.96] [--boot 2000] [--out budget_curves.json]

Sites: with ``--scenes`` the generated scenes of a run directory (e.g. ``acgpr generate --preset
smoke``'s; its train split, :func:`~pipelines.survey.make_sites`), else ``synthetic_site`` (a
clean hyperbola bank, metal); under a 3 m area, the pipe axis through a seeded random point of
the central square at a seeded random angle. The perceptor is the default RoI detector with a
stand-in classifier that names the site's true material with probability ``--prob`` (the rest
shared): a perfect classifier, so the figures measure search and localisation (finding the
pipe and putting the declared RoI on its apex), not material classification. The env is the stage's (relative
actions, start frequency 1) with the battery and the step limit lifted: the budget is the only
limit. Budgets: :data:`pipelines.evaluate.budgets.DEFAULT_FRACTIONS` of the raster's
full-survey steps (0.5 m spacing). Methods: the cut raster at the middle frequency and
cycling, the SPRT raster (alpha = beta = 0.05: A = 19), coarse-to-fine (1 m coarse spacing)
and the greedy information-gain policy (a flat 0.8-diagonal confusion at every frequency);
each run once per budget (the online ones told it by the env's ``step_budget``). Reported:
the curve with site-bootstrap intervals, its area, the smallest budget reaching the full
raster's success, and each method against the cut raster at each budget (exact McNemar, Holm
over the whole family).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from pipelines.agents.baselines import RasterSurvey
from pipelines.agents.surveyors import CoarseToFine, CutRaster, InfoGainSurveyor, SprtRaster
from pipelines.evaluate.budgets import (DEFAULT_FRACTIONS, budget_steps, budget_to_match, outcomes_under_budgets,
                                        raster_full_steps, success_curve)
from pipelines.evaluate.statistics import discordant_counts, holm, mcnemar_exact
from pipelines.survey import CLASSES, Perception, SurveyConfig, SurveyEnv, synthetic_site


def stand_in(material: str, prob: float) -> Perception:
    """The default detector and a classifier that names ``material`` with probability ``prob``."""
    p = np.full(len(CLASSES), (1.0 - prob) / (len(CLASSES) - 1))
    p[CLASSES.index(material)] = prob
    return Perception(classifier=lambda crop: p, classes=CLASSES)


def make_envs(n_sites: int, prob: float, seed: int, scenes: Path | None = None) -> list[SurveyEnv]:
    """One env per site (each with its own stand-in classifier naming the site's material)."""
    if scenes is not None:
        from pipelines.generate.dataset import Dataset
        from pipelines.survey import make_sites

        sites = make_sites(Dataset(scenes), "train", n_sites, area=3.0, seed=seed)
    else:
        rng = np.random.default_rng(seed)
        sites = [synthetic_site(material="metal", axis_point=tuple(rng.uniform(0.75, 2.25, size=2)),
                                axis_angle=float(rng.uniform(0, 2 * math.pi))) for _ in range(n_sites)]
    config = SurveyConfig(relative_actions=True, start_freq=1, battery_capacity=1e9, max_steps=10 ** 6,
                          max_traces=10 ** 9)
    return [SurveyEnv(sites=[s], perception=stand_in(s.material, prob), config=config) for s in sites]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=Path, default=None, help="a run directory with generated scenes/")
    ap.add_argument("--sites", type=int, default=12)
    ap.add_argument("--episodes-per-site", type=int, default=2)
    ap.add_argument("--prob", type=float, default=0.96)
    ap.add_argument("--boot", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    envs = make_envs(args.sites, args.prob, args.seed, args.scenes)
    per_site = args.episodes_per_site
    n = args.sites * per_site
    raster = RasterSurvey(spacing=0.5)
    full = raster_full_steps(envs[0], raster)  # every site has the same area
    budgets = budget_steps(full, DEFAULT_FRACTIONS)
    t0 = time.perf_counter()
    raster_ok = [raster.run_episode(env, site=0, seed=10_000 + i * per_site + e)["success"]
                 for i, env in enumerate(envs) for e in range(per_site)]
    raster_rate = float(np.mean(raster_ok))
    confusion = np.tile(np.full((3, 3), 0.1) + np.eye(3) * 0.7, (envs[0].n_frequencies, 1, 1))
    methods = {
        "cut_raster": CutRaster(spacing=0.5),
        "cut_raster_cycle": CutRaster(spacing=0.5, cycle=True),
        "sprt_raster": SprtRaster(spacing=0.5),
        "coarse_to_fine": CoarseToFine(coarse_spacing=1.0),
        "info_gain": InfoGainSurveyor(confusion),
    }
    results, matrices = {}, {}
    for name, policy in methods.items():
        t = time.perf_counter()
        parts = [outcomes_under_budgets(env, policy, budgets, n_episodes=per_site, seed=10_000 + i * per_site)[0]
                 for i, env in enumerate(envs)]
        ok, sites = np.concatenate(parts), np.repeat(np.arange(len(envs)), per_site)
        matrices[name] = ok
        curve = success_curve(ok, sites, DEFAULT_FRACTIONS, n_boot=args.boot, seed=args.seed)
        curve["budget_to_match_raster"] = budget_to_match(curve["rates"], DEFAULT_FRACTIONS, raster_rate)
        curve["seconds"] = time.perf_counter() - t
        results[name] = curve
    tests, pvals = [], []
    for name, ok in matrices.items():
        if name == "cut_raster":
            continue
        for j, b in enumerate(budgets):
            bb, cc = discordant_counts(ok[:, j], matrices["cut_raster"][:, j])
            tests.append({"method": name, "budget": int(b), "fraction": DEFAULT_FRACTIONS[j], "b": bb, "c": cc,
                          "p": mcnemar_exact(bb, cc)})
            pvals.append(tests[-1]["p"])
    for t, adj in zip(tests, holm(pvals)):
        t["p_holm"] = float(adj)
    out = {"scenes": None if args.scenes is None else str(args.scenes), "sites": args.sites, "episodes": n, "prob": args.prob, "raster_full_steps": full,
           "budgets": budgets.tolist(), "fractions": list(DEFAULT_FRACTIONS), "raster_full_success": raster_rate,
           "methods": results, "mcnemar_vs_cut_raster": tests, "seconds": time.perf_counter() - t0}

    print(f"{n} episodes on {args.sites} {'synthetic' if args.scenes is None else str(args.scenes)} sites; raster full survey {full} steps, success "
          f"{raster_rate:.2f}; budgets {budgets.tolist()} steps")
    head = "".join(f"{f:>18.2f}" for f in DEFAULT_FRACTIONS)
    print(f"{'method':18s}{head}   area [95% CI]          match")
    for name, c in results.items():
        cells = "".join(f"{r:.2f} [{lo:.2f},{hi:.2f}]".rjust(18) for r, (lo, hi) in zip(c["rates"], c["ci"]))
        match = "-" if c["budget_to_match_raster"] is None else f"{c['budget_to_match_raster']:.2f}"
        print(f"{name:18s}{cells}   {c['area']:.3f} [{c['area_ci'][0]:.3f},{c['area_ci'][1]:.3f}]   {match}")
    print("against the cut raster (exact McNemar b/c, Holm-adjusted p):")
    for t in tests:
        print(f"  {t['method']:18s} {t['fraction']:.2f}: b={t['b']:2d} c={t['c']:2d} p={t['p']:.3g} "
              f"holm={t['p_holm']:.3g}")
    if args.out is not None:
        args.out.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
