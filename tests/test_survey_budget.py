"""The survey env's step budget (pipelines/survey/env.py, "Step budget"; docs/design.md section
9, issue #30): off by default, the remaining fraction in the platform vector when asked, and the
budget's declaration judged as a declaration. Synthetic sites and a stub classifier only."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.survey import Perception, SurveyConfig, SurveyEnv, synthetic_site

EAST = 0


def stub(probs) -> Perception:
    p = np.asarray(probs, dtype=np.float64)
    return Perception(classifier=lambda crop: p)


def crossing_env(probs=(0.9, 0.05, 0.05), **kw) -> SurveyEnv:
    """The axis along y through x = 1.5; four fast moves east from (1.0, 1.5) cross its apex."""
    site = synthetic_site(material="metal", axis_point=(1.5, 1.5), axis_angle=math.pi / 2)
    return SurveyEnv(sites=[site], perception=stub(probs), config=SurveyConfig(detect_threshold=0.5), **kw)


def moves(env, n, budget="absent"):
    opts = {"position": (1.0, 1.5), "freq": 1}
    if budget != "absent":
        opts["step_budget"] = budget
    obs, info = env.reset(seed=0, options=opts)
    out = [(obs, 0.0, False, False, info)]
    for _ in range(n):
        out.append(env.step(env.encode_action(EAST, 1, 1)))
        if out[-1][2] or out[-1][3]:
            break
    return out


def test_no_budget_by_default_and_the_layout_is_unchanged():
    env, told = crossing_env(), crossing_env(budget_obs=True)
    assert env.step_budget is None and not env.budget_obs and "budget" not in env.platform_fields
    assert told.platform_fields == env.platform_fields + ("budget",)
    steps = moves(env, 6)
    assert not any(s[3] for s in steps)  # 6 moves: no budget, nothing ends
    for s in steps:
        info = s[4]
        assert info["budget_declared"] is False and info["step_budget"] is None
        assert isinstance(info["declare_success"], bool)
    assert [s[4]["declare_success"] for s in steps[:5]] == [False, False, True, True, True]  # crossed from move 2


def test_the_budget_field_counts_down_and_is_declared_up_front():
    env = crossing_env(step_budget=5)
    assert env.budget_obs and env.platform_fields[-1] == "budget"
    assert env.observation_space["platform"].shape == (len(env.platform_fields),)
    steps = moves(env, 10, budget="absent")
    fractions = [float(s[0]["platform"][-1]) for s in steps]
    np.testing.assert_allclose(fractions, [1.0, 0.8, 0.6, 0.4, 0.2, 0.0], atol=1e-7)
    assert all(env.observation_space.contains(s[0]) for s in steps)
    # without a budget for the episode the field is the remaining share of max_steps
    obs, _ = env.reset(seed=0, options={"position": (1.0, 1.5), "step_budget": None})
    obs, *_ = env.step(env.encode_action(EAST, 1, 1))
    assert obs["platform"][-1] == pytest.approx(1 - 1 / env.config.max_steps)


@pytest.mark.parametrize("budget, success", [(1, False), (4, True)])
def test_the_budget_declares_what_the_judge_holds_then(budget, success):
    env = crossing_env()
    cfg = env.config
    steps = moves(env, 10, budget=budget)
    assert len(steps) == budget + 1
    obs, r, term, trunc, info = steps[-1]
    assert trunc and not term and info["truncation_reason"] == "step budget"
    assert info["budget_declared"] and info["declared"] and info["step_budget"] == budget
    assert info["success"] is success and info["success"] == steps[-1][4]["declare_success"]
    # the reward: the move's own gain (at the budgeted step cost) plus the declaration's bonus or penalty
    plain = moves(crossing_env(), budget)[-1]
    assert r == pytest.approx(plain[1] + cfg.step_cost - cfg.budget_step_cost
                              + (cfg.success_bonus if success else -cfg.failure_penalty))
    assert plain[4]["declare_success"] is success  # the unbudgeted episode agrees at that step


@pytest.mark.parametrize("budget_step_cost", [0.0, 0.3])
def test_a_budgeted_episode_pays_the_budget_step_cost_not_the_step_cost(budget_step_cost):
    """gain rewards telescope: summed over a budgeted episode they are Phi_T minus
    budget_step_cost a step, plus the budget's declaration; unbudgeted, step_cost a step."""
    site = synthetic_site(material="metal", axis_point=(1.5, 1.5), axis_angle=math.pi / 2)
    cfg = SurveyConfig(detect_threshold=0.5, step_cost=0.05, budget_step_cost=budget_step_cost)
    env = SurveyEnv(sites=[site], perception=stub((0.9, 0.05, 0.05)), config=cfg)
    for budget, cost in ((4, budget_step_cost), (None, 0.05)):
        steps = moves(env, 4, budget=budget)
        phi = cfg.eta * env._r_i + cfg.rho * env._r_m
        bonus = cfg.success_bonus if budget is not None else 0.0  # the 4th move crosses the apex
        assert sum(s[1] for s in steps[1:]) == pytest.approx(phi - 4 * cost + bonus)
        assert steps[-1][4]["declare_reward"] == pytest.approx(-cost + cfg.success_bonus)
    with pytest.raises(ValueError, match="budget_step_cost"):
        SurveyConfig(budget_step_cost=-0.1)


def test_declaring_on_the_last_budgeted_step_is_an_ordinary_declaration():
    env = crossing_env(step_budget=5)
    moves(env, 4)
    obs, r, term, trunc, info = env.step(env.declare_action)
    assert term and not trunc and info["declared"] and not info["budget_declared"] and info["success"]


def test_the_reset_option_overrides_the_constructor_budget():
    env = crossing_env(step_budget=2)
    assert len(moves(env, 10)) == 3  # the constructor's 2 steps
    assert len(moves(env, 10, budget=3)) == 4
    assert len(moves(env, 6, budget=None)) == 7 and env.episode_budget is None  # lifted
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="budget"):
            env.reset(seed=0, options={"step_budget": bad})
    with pytest.raises(ValueError, match="budget"):
        crossing_env(step_budget=0)


def test_a_sequence_of_budgets_is_drawn_per_episode_after_every_other_draw():
    sites = [synthetic_site(material=m, axis_point=(1.0 + 0.3 * k, 1.5), axis_angle=math.pi / 2, seed=k)
             for k, m in enumerate(("metal", "pvc", "concrete"))]
    drawn = SurveyEnv(sites=sites, perception=stub((0.9, 0.05, 0.05)), step_budget=(3, 7, None))
    plain = SurveyEnv(sites=sites, perception=stub((0.9, 0.05, 0.05)))
    assert drawn.budget_obs and drawn.platform_fields[-1] == "budget" and drawn.step_budget is None
    seen = []
    for seed in range(40):
        obs, info = drawn.reset(seed=seed)
        obs0, info0 = plain.reset(seed=seed)
        assert info["true_material"] == info0["true_material"]  # the site and start drawn as without budgets
        np.testing.assert_array_equal(obs["platform"][:-1], obs0["platform"])
        seen.append(drawn.episode_budget)
        assert info["step_budget"] == drawn.episode_budget and obs["platform"][-1] == 1.0
    assert set(seen) == {3, 7, None}  # each choice comes up in 40 draws (p of missing one < 1e-6)
    again = [drawn.reset(seed=s)[1]["step_budget"] for s in range(40)]
    assert again == seen  # reset(seed=) decides the draw
    assert drawn.reset(seed=0, options={"step_budget": 5})[1]["step_budget"] == 5  # the option wins
    for bad in ((), (3, 0), (2.5,)):
        with pytest.raises(ValueError, match="budget"):
            SurveyEnv(sites=sites, perception=stub((0.9, 0.05, 0.05)), step_budget=bad)


def test_each_judge_reports_its_verdict_whichever_the_env_uses():
    """Along the same moves: without evidence, declare_success is the window's verdict and the
    belief fused beside the episode gives, step for step, what an env judging by the belief
    (survey.evidence) declares; with evidence the roles swap."""

    def run(evidence):
        site = synthetic_site(material="metal", axis_point=(1.5, 1.5), axis_angle=math.pi / 2)
        env = SurveyEnv(sites=[site], perception=stub((0.9, 0.05, 0.05)),
                        config=SurveyConfig(detect_threshold=0.5, evidence=evidence))
        return [s[4] for s in moves(env, 12)][1:]

    plain, fused = run(False), run(True)
    assert len(plain) == len(fused) > 6
    for a, b in zip(plain, fused):
        assert a["declare_success"] == a["declare_success_window"] == b["declare_success_window"]
        assert a["declare_success_belief"] == b["declare_success_belief"] == b["declare_success"]
    assert any(a["declare_success"] for a in plain) and any(b["declare_success"] for b in fused)
