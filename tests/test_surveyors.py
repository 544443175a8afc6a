"""The budgeted comparison's baselines (pipelines/agents/surveyors.py; docs/design.md section 8,
issue #30) on hand-made sites whose answer is known: the cut raster keeps its budget, the SPRT
stops on its first confident look, the coarse-to-fine pass crosses the apex, the
information-gain policy heads for the likelier apex. Synthetic sites and a stub classifier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.agents.baselines import RasterSurvey
from pipelines.agents.evaluate import evaluate_policy
from pipelines.agents.surveyors import (CoarseToFine, CutRaster, InfoGainSurveyor, SprtRaster, entropy,
                                        expected_position_drop, material_information, posterior_odds,
                                        sprt_threshold)
from pipelines.evaluate.budgets import outcomes_under_budgets
from pipelines.survey import Perception, SurveyConfig, SurveyEnv, synthetic_site
from pipelines.survey.sites import perpendicular_distance

AXIS_POINT, AXIS_ANGLE = (1.4, 1.6), math.pi / 3  # an oblique pipe through the middle of the 3 m area


def stub(probs) -> Perception:
    p = np.asarray(probs, dtype=np.float64)
    return Perception(classifier=lambda crop: p)


def oblique_env(probs=(0.9, 0.05, 0.05), **cfg) -> SurveyEnv:
    site = synthetic_site(material="metal", axis_point=AXIS_POINT, axis_angle=AXIS_ANGLE)
    config = SurveyConfig(**{"battery_capacity": 500.0, "max_steps": 200, **cfg})
    return SurveyEnv(sites=[site], perception=stub(probs), config=config)


def drive(env, policy, seed=0, options=None):
    """One episode; returns the per-step (decoded move or None, info) and the last info."""
    obs, info = env.reset(seed=seed, options={"site": 0, **(options or {})})
    policy.reset(env, obs, info)
    steps, done = [], False
    while not done:
        a = policy.act(obs, info)
        move = env.decode_action(a)
        obs, r, term, trunc, info = env.step(a)
        steps.append((move, info))
        done = term or trunc
    return steps, info


def test_wald_threshold_and_odds():
    assert sprt_threshold(0.05, 0.05) == pytest.approx(19.0)
    assert sprt_threshold(0.1, 0.1) == pytest.approx(9.0)
    assert posterior_odds(0.9) == pytest.approx(9.0) and posterior_odds(1.0) == math.inf
    with pytest.raises(ValueError):
        sprt_threshold(0.0, 0.1)


# --- (a) the cut raster -------------------------------------------------------------------

def test_the_cut_raster_never_exceeds_its_budget_and_is_the_raster_when_it_need_not_cut():
    env = oblique_env()
    full = RasterSurvey(spacing=0.5).run_episode(env, site=0, seed=0)
    assert full["success"]
    for budget in (1, 3, 10, 25, 60, full["steps"], 500):
        row = CutRaster(spacing=0.5, budget=budget).run_episode(env, site=0, seed=0)
        assert row["steps"] <= budget and row["steps"] == min(budget, full["steps"])
        assert row["budget"] == budget
    same = CutRaster(spacing=0.5).with_budget(500).run_episode(env, site=0, seed=0)
    for key in ("success", "steps", "traces", "distance_m", "lines", "predicted_material", "confidence"):
        assert same[key] == full[key], key
    cyc = CutRaster(spacing=0.5, budget=500, cycle=True).run_episode(env, site=0, seed=0)
    assert cyc["steps"] == full["steps"] and cyc["line_frequencies"] == [1, 2, 0, 1, 2, 0]
    # the first line crosses the pipe at x = 0.62 after 3 fast steps: 5 steps are enough
    assert CutRaster(spacing=0.5, budget=5).run_episode(env, 0, 0)["success"]
    assert not CutRaster(spacing=0.5, budget=1).run_episode(env, 0, 0)["success"]
    ok, sites = outcomes_under_budgets(env, CutRaster(spacing=0.5), [1, 5], n_episodes=1, seed=0)
    assert ok.tolist() == [[False, True]]


# --- (b) the SPRT raster ------------------------------------------------------------------

def first_confident_step(steps, env, threshold, pass_m=0.3) -> int | None:
    """The first step (1-based) whose window, by the test's own reading of info, passes the
    SPRT: an RoI touching neither window end, its centre pass_m behind the newest trace, odds >= A."""
    spacing = env.site.spacing
    for t, (_, info) in enumerate(steps, start=1):
        box, n = info["detected_box"], info["line_traces"]
        if box is None or box[0] == 0 or box[2] == n:
            continue
        lag = (n - 1 - 0.5 * (box[0] + box[2] - 1)) * spacing
        p = info["confidence"]
        if lag >= pass_m and p / (1 - p) >= threshold:
            return t
    return None


def test_the_sprt_stops_after_its_first_confident_look():
    env = oblique_env()
    for seed in (0, 1, 2):
        plain, _ = drive(env, SprtRaster(stop=False, alpha=0.1, beta=0.1), seed)
        t = first_confident_step(plain, env, threshold=9.0)
        assert t is not None
        steps, last = drive(env, SprtRaster(alpha=0.1, beta=0.1), seed)
        assert len(steps) == t + 1 and steps[-1][0] is None  # the look after step t, then declare
        assert [m for m, _ in steps[:t]] == [m for m, _ in plain[:t]]  # the same raster until then
        assert last["declared"] and last["success"]
    # a look at 0.8 (odds 4) never reaches A = 9: the raster runs to its end and declares there
    env8 = oblique_env(probs=(0.8, 0.1, 0.1))
    steps, _ = drive(env8, SprtRaster(alpha=0.1, beta=0.1), 0)
    plain, _ = drive(env8, SprtRaster(stop=False), 0)
    assert len(steps) == len(plain) > 60
    assert all(info["truncation_reason"] != "left the area" for _, info in steps)


# --- (c) coarse to fine -------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_coarse_to_fine_pass_crosses_the_apex(seed):
    env = oblique_env()
    policy = CoarseToFine(coarse_spacing=1.0)
    steps, last = drive(env, policy, seed)
    assert last["declared"] and last["success"] and last["crossed"]
    fine = [info for move, info in steps if move is not None and move[2] == 2]
    coarse = [info for move, info in steps if move is not None and move[2] == 0]
    assert fine and coarse and steps[-1][0] is None
    # the coarse lines' apexes lie on the axis (within a few cm)
    apexes = np.array([v[1] for v in policy.views.values()])
    assert len(apexes) >= 2
    d = perpendicular_distance(apexes, AXIS_POINT, AXIS_ANGLE)
    assert np.all(np.abs(d) < 0.06)
    # the pass goes across the axis (within half a heading step, 22.5 degrees) through the best apex
    pass_angle = env.heading(policy.pass_heading)
    across = abs(math.sin(pass_angle - AXIS_ANGLE))
    assert across >= math.cos(math.radians(22.5)) - 1e-9
    assert abs(perpendicular_distance(policy.pass_centre, AXIS_POINT, AXIS_ANGLE)) < 0.06
    # the pass (the last run of moves along its heading) starts and ends on either side of the axis
    moves = [m for m, _ in steps[:-1]]
    k = len(moves)
    while k > 0 and moves[k - 1][0] == policy.pass_heading:
        k -= 1
    assert len(moves) - k >= 3 and all(m[2] == 2 for m in moves[k:])
    ends = np.array([steps[k - 1][1]["position"], steps[-2][1]["position"]])
    sides = np.sign(perpendicular_distance(ends, AXIS_POINT, AXIS_ANGLE))
    assert sides[0] != sides[1]


# --- (d) greedy information gain ----------------------------------------------------------

def test_entropy_drops_by_hand():
    prior = np.array([0.5, 0.25, 0.25])
    # a look covering cell 0 with p_detect 1: a hit ends it, a miss leaves (0.5, 0.5)
    drop = expected_position_drop(prior, np.array([[True, False, False]]), 1.0)
    assert drop[0] == pytest.approx(entropy(prior) - 0.5 * math.log(2))
    assert expected_position_drop(prior, np.array([[False] * 3]), 0.9)[0] == pytest.approx(0.0)
    K = 3
    eye, flat = np.eye(K), np.full((K, K), 1.0 / K)
    info = material_information(np.full(K, 1.0 / K), np.stack([flat, eye]))
    np.testing.assert_allclose(info, [0.0, math.log(K)], atol=1e-12)


def blob_prior(grid: int, centres_masses, cell: float, radius: int = 1) -> np.ndarray:
    p = np.full((grid, grid), 1e-6)
    for (x, y), m in centres_masses:
        i, j = int(y / cell), int(x / cell)
        patch = p[i - radius:i + radius + 1, j - radius:j + radius + 1]
        patch += m / patch.size
    return p / p.sum()


def info_gain_env():
    return oblique_env()


def confusion(informative_freq: int | None = None):
    C = np.tile(np.full((3, 3), 0.4) + np.eye(3) * 0.2, (3, 1, 1))  # weakly informative everywhere
    if informative_freq is not None:
        C[informative_freq] = np.eye(3) * 0.9 + 0.05 / 1.0 * (1 - np.eye(3))
    return C / C.sum(axis=2, keepdims=True)


@pytest.mark.parametrize("east_mass, heading", [(0.75, 0), (0.25, 4)])
def test_the_information_gain_policy_heads_for_the_likelier_apex(east_mass, heading):
    env = info_gain_env()
    cell = 0.1
    prior = blob_prior(30, [((2.05, 1.55), east_mass), ((0.95, 1.55), 1 - east_mass)], cell)
    policy = InfoGainSurveyor(confusion(), cell_m=cell, look_m=0.6, position_prior=prior)
    obs, info = env.reset(seed=0, options={"site": 0, "position": (1.5, 1.55), "freq": 1})
    policy.reset(env, obs, info)
    g, lengths = policy.gains(env.position)
    assert int(np.argmax(g.max(axis=1))) == heading  # east (0) or west (4: 180 degrees)
    move = env.decode_action(policy.act(obs, info))
    assert move[0] == heading


def test_the_information_gain_policy_picks_the_informative_frequency():
    env = info_gain_env()
    policy = InfoGainSurveyor(confusion(informative_freq=2))
    obs, info = env.reset(seed=0, options={"site": 0, "position": (1.5, 1.5)})
    policy.reset(env, obs, info)
    g, _ = policy.gains(env.position)
    assert np.all(np.argmax(g, axis=1) == 2)  # at every heading the frequency whose classes separate
    assert env.decode_action(policy.act(obs, info))[2] == 2


def test_the_information_gain_policy_finds_and_declares_the_pipe():
    env = info_gain_env()
    res = evaluate_policy(env, InfoGainSurveyor(confusion(), alpha=0.1, beta=0.1), n_episodes=3, seed=0)
    rows = res["episodes"]
    assert all(r["declared"] and r["success"] for r in rows), [(r["steps"], r["truncation_reason"]) for r in rows]
    assert all(r["truncation_reason"] != "left the area" for r in rows)
    with pytest.raises(ValueError, match="confusion"):
        InfoGainSurveyor(np.ones((3, 3))).reset(env)


def test_confusion_by_frequency_counts_arg_max_predictions_per_frequency():
    from pipelines.agents.surveyors import confusion_by_frequency

    freqs = [2e8, 2e8, 2e8, 4e8, 4e8]
    true = ["metal", "metal", "pvc", "pvc", "concrete"]
    probs = [[0.8, 0.1, 0.1], [0.2, 0.7, 0.1], [0.1, 0.8, 0.1], [0.1, 0.1, 0.8], [0.1, 0.1, 0.8]]
    C = confusion_by_frequency(freqs, true, probs, [2e8, 4e8, 6e8], ["metal", "pvc", "concrete"], prior_count=0.0 + 1e-12)
    np.testing.assert_allclose(C[0, 0], [0.5, 0.5, 0.0], atol=1e-9)  # metal at 200 MHz: one right, one as pvc
    np.testing.assert_allclose(C[0, 1], [0.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(C[1, 1], [0.0, 0.0, 1.0], atol=1e-9)  # pvc at 400 MHz: called concrete
    np.testing.assert_allclose(C[2], np.full((3, 3), 1 / 3))  # no crops at 600 MHz: uniform
    laplace = confusion_by_frequency(freqs, true, probs, [2e8, 4e8, 6e8], ["metal", "pvc", "concrete"])
    np.testing.assert_allclose(laplace[0, 0], [2 / 5, 2 / 5, 1 / 5])
    np.testing.assert_allclose(laplace.sum(axis=2), 1.0)


def test_the_cut_raster_oracle_bounds_its_declaration_and_a_percept_memo_changes_nothing():
    from pipelines.stages.budget_comparison import memo_perception

    env = oblique_env()
    full = CutRaster(spacing=0.5).run_episode(env, site=0, seed=1)
    per = env.perception
    env.perception = memo_perception(per)
    for n in (full["steps"], 30, 12):
        row = CutRaster(spacing=0.5, budget=n).run_episode(env, site=0, seed=2)
        env.perception = per
        plain = CutRaster(spacing=0.5, budget=n).run_episode(env, site=0, seed=5)
        env.perception = memo_perception(per)
        assert row == plain  # the memo's percepts are the perceptor's; the reset seed does not matter
        assert row["oracle_success"] >= row["success"]  # the best window is at least the declared one's
    assert full["success"] and full["oracle_success"]
