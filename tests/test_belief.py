"""Evidence over an episode (pipelines/survey/belief.py, judge.py; the fusion fit in
pipelines/classifier/calibration.py; docs/design.md section 12): fused posteriors on known
cases, the independence correction on views whose correlation is known, declarations judged
on the belief, the belief in the observation, and the baselines on the same belief."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.agents.baselines import RasterSurvey, SweepHeuristic
from pipelines.agents.evaluate import by_views, evaluate_policy
from pipelines.agents.tabular import SurveyDiscretiser
from pipelines.classifier.calibration import fit_tempering, fuse_log_probabilities, fusion_report
from pipelines.survey import Perception, SurveyConfig, SurveyEnv, synthetic_site
from pipelines.survey.belief import Belief, View, normalised_entropy

EAST, NORTH = 0, 2


def stub(probs) -> Perception:
    p = np.asarray(probs, dtype=np.float64)
    return Perception(classifier=lambda crop: p)


def crossing_site(material="metal"):
    """Axis along y through (1.5, 1.5): a line driven east at y = 1.5 crosses it at x = 1.5."""
    return synthetic_site(material=material, axis_point=(1.5, 1.5), axis_angle=math.pi / 2)


def view(line, probs, r_i=1.0):
    return View(line, 1, (0, 0, 4, 10), np.zeros((4, 2)), np.log(np.asarray(probs, dtype=np.float64)), r_i)


# --- fusion ------------------------------------------------------------------------------

def test_two_identical_views_are_sharper_than_one_and_contradicting_views_flatter():
    p = np.array([0.7, 0.2, 0.1])
    one = fuse_log_probabilities(np.log(p)[None], 1.0)
    assert one == pytest.approx(p)
    two = fuse_log_probabilities(np.log([p, p]), 1.0)
    assert two[0] == pytest.approx(0.49 / (0.49 + 0.04 + 0.01))  # p^2, renormalised
    assert normalised_entropy(two) < normalised_entropy(one)
    q = p[::-1]  # the other material just as sure
    against = fuse_log_probabilities(np.log([p, q]), 1.0)
    assert normalised_entropy(against) > normalised_entropy(one) and against[0] == pytest.approx(against[2])
    # tau = 0 counts two copies as one view; tau = 1/2 as 1.5 views (p^1.5, renormalised)
    assert fuse_log_probabilities(np.log([p, p]), 0.0) == pytest.approx(p)
    assert fuse_log_probabilities(np.log([p, p]), 0.5) == pytest.approx(p ** 1.5 / (p ** 1.5).sum())
    # one view is its own posterior whatever the correction
    for tau in (0.0, 0.4, 1.0):
        assert fuse_log_probabilities(np.log(p)[None], tau) == pytest.approx(p)
    assert fuse_log_probabilities(np.zeros((0, 3)), 1.0) == pytest.approx([1 / 3] * 3)
    with pytest.raises(ValueError, match="tempering"):
        fuse_log_probabilities(np.log([p]), 1.5)


def _calibrated_views(rng, n_scenes, k, copies: bool):
    """Scenes of uniform label over 3 classes, each seen ``k`` times by a calibrated model:
    x ~ N(mu_label, 1) per view (independent) or one x repeated (copies); p = the exact
    posterior of x, so one view is calibrated and independent views multiply."""
    mu = np.array([[0.0, 0.0], [1.5, 0.0], [0.0, 1.5]])
    labels = rng.integers(3, size=n_scenes)
    probs, lab, groups = [], [], []
    for g, y in enumerate(labels):
        xs = mu[y] + rng.normal(size=(1 if copies else k, 2))
        xs = np.repeat(xs, k, axis=0) if copies else xs
        for x in xs:
            ll = -0.5 * ((x - mu) ** 2).sum(axis=1)
            e = np.exp(ll - ll.max())
            probs.append(e / e.sum())
            lab.append(y)
            groups.append(g)
    return np.array(probs), np.array(lab), np.array(groups)


@pytest.mark.parametrize("k", [2, 3])
def test_the_independence_correction_counts_copies_once_and_independent_views_fully(k):
    rng = np.random.default_rng(0)
    probs, labels, groups = _calibrated_views(rng, 3000, k, copies=True)
    assert fit_tempering(probs, labels, groups) == pytest.approx(0.0, abs=0.05)
    probs, labels, groups = _calibrated_views(rng, 3000, k, copies=False)
    assert fit_tempering(probs, labels, groups) == pytest.approx(1.0, abs=0.05)
    # single views give nothing to fit
    assert fit_tempering(probs[:5], labels[:5], np.arange(5)) == 1.0


def test_fusion_report_scores_one_view_against_the_fused_views():
    rng = np.random.default_rng(1)
    pv, yv, gv = _calibrated_views(rng, 1500, 3, copies=False)
    pe, ye, ge = _calibrated_views(rng, 1500, 3, copies=False)
    rep = fusion_report(pv, yv, gv, pe, ye, ge, metal_class=0)
    assert rep["groups"] == 1500 and rep["mean_views"] == 3.0
    one, fused = rep["one_view"], rep["fused_tau"]
    assert fused["metal_vs_nonmetal_accuracy"] > one["metal_vs_nonmetal_accuracy"] >= one["accuracy"]
    assert rep["fused_tau"]["accuracy"] > rep["one_view"]["accuracy"] + 0.05
    assert rep["fused_tau"]["nll"] < rep["one_view"]["nll"]


# --- the belief --------------------------------------------------------------------------

def test_the_belief_keeps_each_lines_best_view_and_declares_the_best_of_all():
    b = Belief(3, 1.0)
    assert b.n_views == 0 and b.confidence == 0.0 and b.material_index is None and b.declared_view is None
    b = b.with_view(view(1, [0.6, 0.3, 0.1], r_i=0.5))
    b = b.with_view(view(1, [0.1, 0.8, 0.1], r_i=0.2))  # the same line, a weaker window: ignored
    assert b.n_views == 1 and b.material_index == 0
    b = b.with_view(view(1, [0.7, 0.2, 0.1], r_i=0.9))  # a stronger window of the line replaces it
    b = b.with_view(view(2, [0.7, 0.2, 0.1], r_i=0.3))
    assert b.n_views == 2 and b.declared_view.r_i == 0.9
    assert b.posterior == pytest.approx(fuse_log_probabilities(np.log([[0.7, 0.2, 0.1]] * 2), 1.0))


def test_the_belief_ranks_windows_by_r_i_times_confidence_as_the_raster_does():
    sharp_but_unsure = view(1, [0.40, 0.35, 0.25], r_i=1.0)  # score 0.40
    weaker_but_sure = view(1, [0.10, 0.85, 0.05], r_i=0.6)  # score 0.51
    assert sharp_but_unsure.score == pytest.approx(0.40) and weaker_but_sure.score == pytest.approx(0.51)
    b = Belief(3, 1.0).with_view(sharp_but_unsure).with_view(weaker_but_sure)
    assert b.n_views == 1 and b.declared_view is not sharp_but_unsure and b.material_index == 1
    # across lines too: the declared view is the best score, not the best r_i
    b = b.with_view(view(2, [0.5, 0.3, 0.2], r_i=0.9))  # score 0.45
    assert b.declared_view.line == 1
    # with gate 1 the declared RoI and the material come from the same window
    gated = Belief(3, 1.0, gate=1.0).with_view(view(2, [0.5, 0.3, 0.2], r_i=0.9)).with_view(weaker_but_sure)
    assert gated.n_fused == 1 and gated.fused_views[0] is gated.declared_view and gated.material_index == 1


def test_the_belief_reads_calibrated_or_raw_probabilities_as_configured():
    assert SurveyConfig(evidence=True).calibrated_perception  # the default: temperature-scaled
    assert not SurveyConfig(evidence=True, belief_probabilities="raw").calibrated_perception
    assert not SurveyConfig(evidence=False).calibrated_perception  # without evidence: the raw softmax
    with pytest.raises(ValueError, match="belief_probabilities"):
        SurveyConfig(belief_probabilities="softmax")


def test_the_gate_fuses_only_views_nearly_as_hyperbola_like_as_the_best():
    best, clutter = [0.8, 0.1, 0.1], [0.1, 0.1, 0.8]
    views = [view(1, best, r_i=1.0), view(2, [0.6, 0.3, 0.1], r_i=0.7), view(3, clutter, r_i=0.2)]
    beliefs = {}
    for gate in (0.0, 0.5, 1.0):
        b = Belief(3, 1.0, gate=gate)
        for v in views:
            b = b.with_view(v)
        beliefs[gate] = b
    assert [beliefs[g].n_fused for g in (0.0, 0.5, 1.0)] == [3, 2, 1]
    assert all(b.n_views == 3 and b.declared_view.line == 1 for b in beliefs.values())
    assert beliefs[1.0].posterior == pytest.approx(best)  # the best view alone
    assert beliefs[0.5].posterior == pytest.approx(fuse_log_probabilities(np.log([best, [0.6, 0.3, 0.1]]), 1.0))
    # the clutter line pulls the fused posterior towards its class
    assert beliefs[0.0].posterior[2] > beliefs[0.5].posterior[2]
    with pytest.raises(ValueError, match="gate"):
        Belief(3, 1.0, gate=1.5)
    with pytest.raises(ValueError, match="belief_gate"):
        SurveyConfig(belief_gate=-0.1)


# --- declarations judged on the belief ---------------------------------------------------

def _cross_then_run_along(env):
    """Cross the pipe on an east line, then drive north beside it (a line with no apex)."""
    env.reset(seed=0, options={"position": (1.0, 1.5), "freq": 1})
    for _ in range(4):
        obs, r, term, trunc, info = env.step(env.encode_action(EAST, 1, 1))
    assert info["crossed"]
    for _ in range(3):
        obs, r, term, trunc, info = env.step(env.encode_action(NORTH, 1, 1))
    assert not info["crossed"]
    return info


def test_a_declaration_on_a_belief_with_the_true_apex_succeeds_and_without_it_fails():
    probs = [0.9, 0.05, 0.05]
    with_evidence = SurveyEnv(sites=[crossing_site()], perception=stub(probs), config=SurveyConfig(evidence=True))
    info = _cross_then_run_along(with_evidence)
    assert info["views"] >= 1 and info["declare_reward"] > 0
    *_, info = with_evidence.step(with_evidence.declare_action)
    assert info["declared"] and info["success"]  # the east line's view holds the apex
    paper = SurveyEnv(sites=[crossing_site()], perception=stub(probs), config=SurveyConfig(evidence=False))
    _cross_then_run_along(paper)
    *_, info = paper.step(paper.declare_action)
    assert info["declared"] and not info["success"]  # the paper's test: this window has no apex
    # a belief that never saw the crossing fails, and so does the right apex with the wrong material
    never = SurveyEnv(sites=[crossing_site()], perception=stub(probs), config=SurveyConfig(evidence=True))
    never.reset(seed=0, options={"position": (0.5, 0.5), "freq": 1})
    for _ in range(4):
        *_, info = never.step(never.encode_action(NORTH, 1, 1))
    *_, info = never.step(never.declare_action)
    assert not info["success"]
    wrong = SurveyEnv(sites=[crossing_site("pvc")], perception=stub(probs), config=SurveyConfig(evidence=True))
    _cross_then_run_along(wrong)
    *_, info = wrong.step(wrong.declare_action)
    assert info["declared_material"] == "metal" and not info["success"] and not info["success_metal"]
    concrete = SurveyEnv(sites=[crossing_site("concrete")], perception=stub([0.05, 0.9, 0.05]),
                         config=SurveyConfig(evidence=True))
    _cross_then_run_along(concrete)
    *_, info = concrete.step(concrete.declare_action)
    assert info["declared_material"] == "pvc" and not info["success"] and info["success_metal"]  # non-metal: right


def test_the_belief_is_in_the_observation():
    env = SurveyEnv(sites=[crossing_site()], perception=stub([0.2, 0.7, 0.1]), config=SurveyConfig(evidence=True))
    assert env.platform_fields[-4:] == ("belief_confidence", "belief_entropy", "views", "apex_distance")
    obs, info = env.reset(seed=0, options={"position": (1.0, 1.5), "freq": 1})
    p = dict(zip(env.platform_fields, obs["platform"]))
    assert p["belief_confidence"] == 0.0 and p["belief_entropy"] == pytest.approx(1.0) and p["views"] == 0.0
    for _ in range(4):
        obs, r, term, trunc, info = env.step(env.encode_action(EAST, 1, 1))
    p = dict(zip(env.platform_fields, obs["platform"]))
    bel = env.belief
    assert bel.n_views == 1 and p["views"] == pytest.approx(0.25)
    assert p["belief_confidence"] == pytest.approx(0.7) == pytest.approx(info["belief_confidence"])
    assert p["belief_entropy"] == pytest.approx(normalised_entropy([0.2, 0.7, 0.1]), rel=1e-5)
    apex = bel.declared_view.apex_point
    assert abs(apex[0] - 1.5) < 0.1 and apex[1] == pytest.approx(1.5)  # the crossing, on the ground
    assert p["apex_distance"] == pytest.approx(np.linalg.norm(apex - info["position"]) / 3.0, rel=1e-5)
    for _ in range(2):  # a second line across the pipe, westwards at another frequency
        obs, r, term, trunc, info = env.step(env.encode_action(4, 1, 2))
    assert env.belief.n_views == 2 and env.belief.confidence > 0.7  # two agreeing views: sharper
    assert env.observation_space.contains(obs)


def test_the_discretiser_addresses_the_survey_platform_by_field_name():
    env = SurveyEnv(sites=[crossing_site()], perception=stub([0.9, 0.05, 0.05]), config=SurveyConfig(evidence=True))
    disc = SurveyDiscretiser.for_env(env, grid=4, battery_bins=3, roi_threshold=0.1)
    assert disc.n_configs == env.n_frequencies == 3 and disc.n_states == 16 * 3 * 3 * 2
    obs, info = env.reset(seed=0, options={"position": (2.9, 0.1), "freq": 2})
    # x cell 3, y cell 0, full battery (bin 2), frequency 2, no RoI yet
    assert disc(obs, info) == ((3 * 4 + 0) * 3 + 2) * 3 * 2 + 2 * 2 + 0
    assert disc(obs, {"r_i": 0.5}) == disc(obs, info) + 1  # reads the key the env publishes
    # the positional defaults read time and line length where the survey env's one-hot is not
    assert SurveyDiscretiser(env.observation_space).config_slice != disc.config_slice
    with pytest.raises(ValueError, match="lack"):
        SurveyDiscretiser(env.observation_space, fields=("x", "y", "time"))


def test_every_baseline_declares_the_same_belief():
    site = crossing_site()
    env = SurveyEnv(sites=[site], perception=stub([0.9, 0.05, 0.05]),
                    config=SurveyConfig(evidence=True, start="centre"))
    raster = RasterSurvey(spacing=1.0).run_episode(env, 0, seed=0)
    assert raster["views"] == raster["lines"] == 3 and raster["success"]  # every raster line crosses the pipe
    assert raster["confidence"] > 0.9  # three agreeing views, fused
    res = evaluate_policy(env, SweepHeuristic(), n_episodes=2, seed=0)
    rows = res["episodes"]
    assert all(r["views"] >= 1 for r in rows if r["declared"]) and "views" in rows[0]
    assert sum(g["episodes"] for g in res["summary"]["by_views"]) == sum(
        1 for r in rows if r["declared"] and r["views"] > 0)


def test_success_by_views_groups_the_declared_episodes():
    rows = [{"declared": True, "views": 1, "success": True, "material_correct": True},
            {"declared": True, "views": 1, "success": False, "material_correct": False},
            {"declared": True, "views": 2, "success": True, "material_correct": True},
            {"declared": True, "views": 5, "success": False, "material_correct": True},
            {"declared": False, "views": 3, "success": False, "material_correct": None}]
    g = {r["views"]: r for r in by_views(rows)}
    assert g["1"]["episodes"] == 2 and g["1"]["success_rate"] == 0.5 and g["1"]["material_accuracy"] == 0.5
    assert g["2"]["episodes"] == 1 and g["2"]["success_rate"] == 1.0
    assert g["3+"]["episodes"] == 1 and g["3+"]["success_rate"] == 0.0 and g["3+"]["material_accuracy"] == 1.0


def test_the_env_and_the_raster_build_their_belief_with_the_configured_gate():
    probs = [0.9, 0.05, 0.05]
    env = SurveyEnv(sites=[crossing_site()], perception=stub(probs),
                    config=SurveyConfig(evidence=True, belief_gate=0.7))
    info = _cross_then_run_along(env)
    assert env.belief.gate == 0.7 and info["views"] == env.belief.n_fused >= 1
    views = {}
    for gate in (0.0, 1.0):
        genv = SurveyEnv(sites=[crossing_site()], perception=stub(probs),
                         config=SurveyConfig(evidence=True, belief_gate=gate))
        views[gate] = RasterSurvey(spacing=0.5).run_episode(genv, site=0, seed=0)["views"]
    assert views[0.0] > views[1.0] >= 1  # every line's view fused, against the best line's (ties kept)
