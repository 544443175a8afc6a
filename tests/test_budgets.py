"""Success against a step budget (pipelines/evaluate/budgets.py; docs/design.md section 9,
issue #30): budgets from the raster's steps, scoring a recorded episode under every budget,
the curve's area and the budget that matches a target. Synthetic sites, a stub classifier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.agents.baselines import RasterSurvey, SweepHeuristic
from pipelines.evaluate.budgets import (DEFAULT_FRACTIONS, area_under_curve, budget_steps, budget_to_match,
                                        outcomes_from_record, outcomes_under_budgets, raster_full_steps,
                                        record_episode, success_curve, success_matrix)
from pipelines.survey import Perception, SurveyConfig, SurveyEnv, synthetic_site


def stub(probs) -> Perception:
    p = np.asarray(probs, dtype=np.float64)
    return Perception(classifier=lambda crop: p)


def test_budget_steps_floor_the_fractions():
    assert DEFAULT_FRACTIONS == (0.15, 0.30, 0.45, 0.60, 1.00)
    assert budget_steps(82).tolist() == [12, 24, 36, 49, 82]  # 12.3, 24.6, 36.9, 49.2, 82
    assert budget_steps(3, (0.1, 1.0)).tolist() == [1, 3]  # never below one step
    with pytest.raises(ValueError):
        budget_steps(10, (0.0, 0.5))


def test_scoring_a_hand_recorded_truncated_episode():
    # truncated (say the battery) after step 6, never declared; a declaration would have held
    # after steps 3, 4 and 6
    ds = [False, False, True, True, False, True]
    got = outcomes_from_record(ds, final_success=False, declared=False, budgets=range(1, 9))
    # budgets 1-5: the budget's declaration after step n; 6: the budget declares on the
    # truncating step; 7, 8: the episode was over before the budget, a loss
    assert got.tolist() == [False, False, True, True, False, True, False, False]


def test_scoring_a_hand_recorded_declared_episode():
    ds = [False, True, False, True]  # declared (successfully) on step 4
    got = outcomes_from_record(ds, final_success=True, declared=True, budgets=[1, 2, 3, 4, 5, 10])
    assert got.tolist() == [False, True, False, True, True, True]
    m = success_matrix([{"declare_success": ds, "success": True, "declared": True},
                        {"declare_success": [True], "success": False, "declared": True}], [1, 3])
    assert m.tolist() == [[False, False], [False, False]]  # second: declared (a failure) on step 1
    with pytest.raises(ValueError):
        outcomes_from_record([], True, True, [1])


def test_the_area_of_known_curves():
    f = DEFAULT_FRACTIONS
    assert area_under_curve([0.0, 0.2, 0.4, 0.6, 1.0], f) == pytest.approx(
        0.15 * 0.1 + 0.15 * 0.3 + 0.15 * 0.5 + 0.40 * 0.8)  # 0.455
    assert area_under_curve(f, f) == pytest.approx((1.0 - 0.15 ** 2) / 2)  # exact for a straight line
    assert area_under_curve([0.7] * 5, f) == pytest.approx(0.7 * 0.85)
    with pytest.raises(ValueError):
        area_under_curve([0.1, 0.2], [0.5, 0.3])


def test_success_curve_and_the_budget_that_matches_the_raster():
    sites = np.repeat(np.arange(10), 4)
    rng = np.random.default_rng(0)
    # a method whose success grows with the budget: episode e succeeds from budget index k_e on
    start = rng.integers(0, 6, size=40)
    success = np.arange(5)[None, :] >= start[:, None]
    curve = success_curve(success, sites, n_boot=500, seed=1)
    np.testing.assert_allclose(curve["rates"], success.mean(axis=0))
    assert all(lo <= r <= hi for r, (lo, hi) in zip(curve["rates"], curve["ci"]))
    assert curve["area"] == pytest.approx(area_under_curve(curve["rates"], DEFAULT_FRACTIONS))
    assert curve["mean_rate"] == pytest.approx(curve["area"] / 0.85)
    assert curve["area_ci"][0] <= curve["area"] <= curve["area_ci"][1]
    assert curve["n_sites"] == 10 and curve["n_episodes"] == 40
    rates = curve["rates"]
    assert budget_to_match(rates, DEFAULT_FRACTIONS, rates[2]) == 0.45
    assert budget_to_match(rates, DEFAULT_FRACTIONS, rates[2] - 1e-3) <= 0.45
    assert budget_to_match(rates, DEFAULT_FRACTIONS, 1.01) is None
    with pytest.raises(ValueError):
        success_curve(success[:, :3], sites)


def crossing_env() -> SurveyEnv:
    site = synthetic_site(material="metal", axis_point=(1.5, 1.5), axis_angle=math.pi / 2)
    return SurveyEnv(sites=[site], perception=stub([0.9, 0.05, 0.05]),
                     config=SurveyConfig(detect_threshold=0.5, max_steps=30))


def test_one_unbudgeted_record_gives_what_every_budget_run_gives():
    env = crossing_env()
    heuristic = SweepHeuristic(slow_ri=9.0, confidence=0.99)  # never confident enough: it sweeps on
    rec = record_episode(env, heuristic, site=0, seed=3)
    T = rec["steps"]
    assert rec["declare_success"].shape == (T,) and rec["declare_success"].any()
    budgets = list(range(1, T + 3))
    run, sites = outcomes_under_budgets(env, heuristic, budgets, n_episodes=1, seed=3)
    assert sites.tolist() == [0]
    assert run[0].tolist() == outcomes_from_record(rec["declare_success"], rec["success"], rec["declared"],
                                                   budgets).tolist()


def test_the_raster_full_steps_are_the_raster_episode_steps():
    env = crossing_env()
    row = RasterSurvey(spacing=1.0).run_episode(env, site=0, seed=0)
    assert raster_full_steps(env, RasterSurvey(spacing=1.0)) == row["steps"] == 3 * 12 + 2 * 4


# --- several methods side by side (the evaluate stage's budgeted comparison) ------------------

def test_compare_methods_curves_match_target_and_holm_over_the_family():
    from pipelines.evaluate.budgets import compare_methods
    from pipelines.evaluate.statistics import discordant_counts, holm, mcnemar_exact

    rng = np.random.default_rng(3)
    sites = np.repeat(np.arange(10), 4)
    f = (0.25, 0.5, 1.0)
    ref = np.zeros((40, 3), dtype=bool)
    ref[:, 2] = rng.random(40) < 0.5  # the full raster: only at the whole survey
    dqn = np.tile(rng.random((40, 1)) < 0.6, (1, 3))  # decides early, keeps it
    oracle = np.ones((40, 3), dtype=bool)
    out = compare_methods({"dqn": dqn, "raster": ref, "oracle": oracle}, sites, f, reference="raster",
                          subject="dqn", exclude=("oracle",), n_boot=200, seed=1)
    assert out["target"] == pytest.approx(ref[:, 2].mean())
    assert out["n_episodes"] == 40 and out["n_sites"] == 10
    assert out["methods"]["raster"]["budget_to_match"] == 1.0
    assert out["methods"]["oracle"]["budget_to_match"] == 0.25
    assert out["methods"]["dqn"]["budget_to_match"] == (0.25 if dqn[:, 0].mean() >= ref[:, 2].mean() else None)
    assert out["methods"]["oracle"]["ci"] == [(1.0, 1.0)] * 3
    # the family: the DQN against the raster at each budget (the oracle left out), Holm over the three
    assert [(t["method"], t["fraction"]) for t in out["mcnemar"]] == [("raster", x) for x in f]
    ps = [mcnemar_exact(*discordant_counts(dqn[:, j], ref[:, j])) for j in range(3)]
    assert [t["p"] for t in out["mcnemar"]] == pytest.approx(ps)
    assert [t["p_holm"] for t in out["mcnemar"]] == pytest.approx(holm(ps).tolist())
    assert 0 <= out["half_width"]["median"] <= out["half_width"]["max"] < 0.5 and out["half_width"]["max"] > 0
    with pytest.raises(ValueError):
        compare_methods({"a": dqn[:, :2]}, sites, f)


def test_evaluate_budgets_config_is_checked():
    from pipelines.config.evaluate import EvaluateConfig

    assert EvaluateConfig().budgets == DEFAULT_FRACTIONS
    assert EvaluateConfig(budgets=()).budgets == ()  # off
    for bad in ((0.5, 0.3), (0.0, 1.0), (0.5,)):
        with pytest.raises(ValueError):
            EvaluateConfig(budgets=bad)
