"""The survey environment (pipelines/survey; docs/design.md section 7): sites, geometry, motion,
limits, rewards, Gymnasium conformance. Fast: a smoke dataset generated once and hand-made synthetic sites, the
default RoI detector and an untrained (or stub) classifier, no trained artefacts."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import smoke_dataset
from gymnasium.utils.env_checker import check_env

from pipelines.classifier.reward import confidence_reward, entropy_reward_literal
from pipelines.generate.dataset import Dataset
from pipelines.roi.detector import detect_roi, roi_reward
from pipelines.roi.preprocess import remove_background
from pipelines.stages.upstream import make_survey_env
from pipelines.survey import (ENV_ID, Perception, Site, SurveyConfig, SurveyEnv, make_sites, perpendicular_distance,
                              synthetic_site, trace_at, traces_at)



smoke = smoke_dataset  # the session's smoke dataset (conftest)

INFO_KEYS = {"detected_box", "predicted_material", "probabilities", "true_material", "success", "distance_m",
             "traces", "battery", "steps", "crossed", "r_i", "r_m", "declared", "truncation_reason", "declare_reward"}
EAST, NORTH = 0, 2  # direction indices with 8 directions


@pytest.fixture(scope="module")
def untrained():
    return Perception.untrained(seed=0)


@pytest.fixture(scope="module")
def smoke_sites():
    return make_sites(Dataset(smoke()), "train", n_sites=4, area=3.0, seed=0)


def stub(probs) -> Perception:
    """Default detector and a classifier that always returns ``probs``."""
    p = np.asarray(probs, dtype=np.float64)
    return Perception(classifier=lambda crop: p)


def crossing_site(angle=math.pi / 2, material="metal") -> Site:
    """A clean synthetic site whose axis passes through (1.5, 1.5) at ``angle``."""
    return synthetic_site(material=material, axis_point=(1.5, 1.5), axis_angle=angle)


def run(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return out


# --- sites -----------------------------------------------------------------------------

def test_perpendicular_distance_signed():
    assert perpendicular_distance((1.0, 2.0), (0.0, 0.0), 0.0) == pytest.approx(2.0)  # left of +x
    assert perpendicular_distance((1.0, -2.0), (0.0, 0.0), 0.0) == pytest.approx(-2.0)
    assert perpendicular_distance((3.0, 5.0), (1.0, 1.0), math.pi / 2) == pytest.approx(-2.0)  # right of +y
    d = perpendicular_distance(np.array([[1.0, 1.0], [2.0, 0.0]]), (0.0, 0.0), math.pi / 4)
    np.testing.assert_allclose(d, [0.0, -math.sqrt(2.0)], atol=1e-12)


def test_trace_lookup_interpolates_and_clamps():
    site = crossing_site(angle=0.0)  # axis along x through y = 1.5: d = y - 1.5
    bank, pos = site.banks[1], site.positions
    np.testing.assert_allclose(trace_at(site, (0.3, 1.5), 1), bank[20], atol=1e-6)  # on the axis: centre trace
    np.testing.assert_allclose(trace_at(site, (2.0, 1.5 + pos[23]), 1), bank[23], atol=1e-6)
    mid = 0.5 * (pos[23] + pos[24])
    np.testing.assert_allclose(trace_at(site, (2.0, 1.5 + mid), 1), 0.5 * (bank[23] + bank[24]), atol=1e-5)
    # beyond the bank's range: the edge trace of that side
    np.testing.assert_allclose(trace_at(site, (1.0, 2.9), 1), bank[-1], atol=1e-6)
    np.testing.assert_allclose(trace_at(site, (1.0, 0.1), 1), bank[0], atol=1e-6)
    many = traces_at(site, np.array([[0.0, 1.5], [1.0, 2.9]]), 1)
    assert many.shape == (2, site.n_samples) and many.dtype == np.float32


def test_make_sites_from_smoke():
    ds = Dataset(smoke())
    train = make_sites(ds, "train", area=4.0, seed=1)
    with pytest.warns(UserWarning, match="val"):
        test = make_sites(ds, "test", area=4.0, seed=1)  # smoke has no test split: val
    assert {s.split for s in train} == {"train"} and {s.split for s in test} == {"val"}
    assert not {s.scene_id for s in train} & {s.scene_id for s in test}  # disjoint scenes
    n_tr = int(ds.manifest["counts"]["traces_per_bscan"])
    recs = {(r.scene["scene_id"], r.freq_index): r for r in ds.records(split="train")}
    for s in train:
        assert s.banks.shape == (3, n_tr, 128) and s.area == 4.0
        L = float(s.scene["line_length"])  # the bank reaches as far as the scene's line
        x = -L / 2 + np.arange(n_tr) * L / (n_tr - 1)
        np.testing.assert_allclose(s.positions, x - s.scene["x_offset"])
        assert 1.0 <= s.axis_point[0] <= 3.0 and 1.0 <= s.axis_point[1] <= 3.0  # central half of the area
        assert s.in_window.any()  # require_apex
        for f in range(3):
            r = recs[(s.scene_id, f)]
            np.testing.assert_array_equal(s.banks[f], r.bscan)
            assert s.apex_samples[f] == pytest.approx(float(r.truth["apex_sample"]))
        assert s.material == recs[(s.scene_id, 0)].scene["material"]
    many = make_sites(ds, "train", n_sites=20, seed=1)  # more sites than scenes: reused under new axes
    assert len(many) == 20 and len({(s.axis_point, s.axis_angle) for s in many}) == 20


# --- geometry of the recorded lines ----------------------------------------------------

def test_moving_along_the_pipe_shows_no_hyperbola(untrained):
    site = crossing_site(angle=0.0)  # axis along x at y = 1.5
    env = SurveyEnv(sites=[site], perception=untrained)
    env.reset(seed=0, options={"position": (0.5, 1.6), "freq": 1})
    steps = run(env, [env.encode_action(EAST, 1, 1)] * 4)
    b = env.line_bscan()
    assert b.shape[0] == 51 and not steps[-1][3]
    expected = trace_at(site, (0.0, 1.6), 1)  # the bank's trace at the constant distance 0.1 m
    np.testing.assert_allclose(b, np.broadcast_to(expected, b.shape), atol=1e-6)
    assert np.abs(remove_background(b)).max() < 1e-5 * np.abs(b).max()
    assert steps[-1][4]["crossed"] is False and steps[-1][4]["apex_trace"] is None


def test_crossing_the_pipe_shows_its_apex(untrained):
    site = crossing_site(angle=math.pi / 2)  # axis along y at x = 1.5
    env = SurveyEnv(sites=[site], perception=untrained)
    env.reset(seed=0, options={"position": (1.0, 1.5), "freq": 1})
    info = run(env, [env.encode_action(EAST, 1, 1)] * 4)[-1][4]
    b = env.line_bscan()
    assert b.shape[0] == 51  # 1 m at 0.02 m spacing, both ends included
    np.testing.assert_allclose(b[25], site.banks[1][20], atol=1e-6)  # the crossing records the apex trace
    peak = np.abs(b).argmax(axis=1)
    assert peak[25] == peak.min() == round(site.apex_samples[1])  # the hyperbola's apex is at the crossing
    assert info["crossed"] is True and info["apex_trace"] == 25


def _apex_width(angle: float, untrained) -> int:
    """Traces whose echo arrives within 20 samples of the apex, on an east line crossing an
    axis at ``angle`` (crossing angle = angle)."""
    site = crossing_site(angle=angle)
    env = SurveyEnv(sites=[site], config=SurveyConfig(max_line_traces=128), perception=untrained)
    env.reset(seed=0, options={"position": (0.5, 1.5), "freq": 2})
    run(env, [env.encode_action(EAST, 1, 2)] * 8)
    b = env.line_bscan()
    assert b.shape[0] == 101
    peak = np.abs(b).argmax(axis=1)
    return int(np.sum(peak <= site.apex_samples[2] + 20))


def test_oblique_crossing_stretches_the_hyperbola(untrained):
    w90 = _apex_width(math.pi / 2, untrained)
    w45 = _apex_width(math.pi / 4, untrained)
    w30 = _apex_width(math.pi / 6, untrained)
    assert 15 <= w90 <= 25
    assert w45 / w90 == pytest.approx(1 / math.sin(math.pi / 4), rel=0.12)
    assert w30 / w90 == pytest.approx(1 / math.sin(math.pi / 6), rel=0.12)


def test_lines_break_on_turns_and_frequency_changes(untrained):
    env = SurveyEnv(sites=[crossing_site()], perception=untrained)
    env.reset(seed=0, options={"position": (0.5, 0.5), "freq": 0})
    i1 = run(env, [env.encode_action(NORTH, 0, 0)])[-1][4]
    assert i1["line_traces"] == 6  # 0.1 m at 0.02 m: both ends
    i2 = run(env, [env.encode_action(NORTH, 1, 0)])[-1][4]  # faster, same heading and frequency: same line
    assert i2["line_traces"] == 6 + 12 and i2["line_length"] == pytest.approx(0.35)
    i3 = run(env, [env.encode_action(NORTH, 1, 2)])[-1][4]  # new frequency: new line
    assert i3["line_traces"] == 13 and i3["frequency_index"] == 2
    i4 = run(env, [env.encode_action(EAST, 0, 2)])[-1][4]  # turn: new line
    assert i4["line_traces"] == 6 and i4["traces"] == 6 + 12 + 13 + 6
    assert i4["distance_m"] == pytest.approx(0.1 + 0.25 + 0.25 + 0.1)
    np.testing.assert_allclose(i4["position"], [0.6, 1.1], atol=1e-12)


def test_relative_actions_turn_and_shift_from_the_current_heading(untrained):
    env = SurveyEnv(sites=[crossing_site()], perception=untrained, config=SurveyConfig(relative_actions=True))
    env.reset(seed=0, options={"position": (1.0, 1.0), "freq": 1})
    straight_fast = (0 * env.n_speeds + 1) * env.n_frequencies + 0  # relative (turn 0, fast, shift 0)
    assert env.decode_action(straight_fast) == (0, 1, 1)  # before the first move: east, the same frequency
    assert env.encode_action(0, 1, 0) == straight_fast + 2  # absolute frequency 0 = a shift of -1 = +2
    i1 = run(env, [env.encode_action(NORTH, 0, 1)])[-1][4]  # absolute north: a turn of +2 from east
    np.testing.assert_allclose(i1["position"], [1.0, 1.1], atol=1e-12)
    straight = straight_fast
    assert env.continue_action(straight + 2) == straight  # the motion of any fast move continues straight on
    i2 = run(env, [straight] * 2)[-1][4]
    assert i2["line_length"] == pytest.approx(0.6) and i2["frequency_index"] == 1  # one line, still north
    np.testing.assert_allclose(i2["position"], [1.0, 1.6], atol=1e-12)
    left = (1 * env.n_speeds + 0) * env.n_frequencies + 1  # turn +45 degrees, slow, next frequency
    assert env.decode_action(left) == (3, 0, 2)
    i3 = run(env, [left])[-1][4]
    assert i3["frequency_index"] == 2 and i3["line_traces"] == 6  # a new line
    np.testing.assert_allclose(i3["position"], [1.0 - 0.1 / math.sqrt(2), 1.6 + 0.1 / math.sqrt(2)], atol=1e-12)
    for a in range(env.declare_action):  # encode inverts decode in any state
        assert env.encode_action(*env.decode_action(a)) == a
    assert env.decode_action(env.declare_action) is None and env.continue_action(env.declare_action) == 48
    absolute = SurveyEnv(sites=[crossing_site()], perception=untrained)
    absolute.reset(seed=0)
    assert absolute.continue_action(17) == 17


# --- episode ends ----------------------------------------------------------------------

def test_straight_run_out_of_the_area_truncates(untrained):
    env = SurveyEnv(sites=[crossing_site()], perception=untrained)
    env.reset(seed=0, options={"position": (2.1, 0.4)})
    steps = run(env, [env.encode_action(EAST, 1, 0)] * 10)
    *_, term, trunc, info = steps[-1]
    assert len(steps) == 4 and trunc is True and term is False
    assert info["truncation_reason"] == "left the area"
    np.testing.assert_allclose(info["position"], [3.0, 0.4], atol=1e-12)  # stopped at the boundary
    assert info["distance_m"] == pytest.approx(0.9)  # the last move stopped after 0.15 of its 0.25 m
    assert info["line_traces"] == 46  # traces up to the boundary only


def test_leaving_the_area_costs_the_exit_penalty(untrained):
    rewards = {}
    for pen in (0.0, 3.0):
        env = SurveyEnv(sites=[crossing_site()], perception=untrained, config=SurveyConfig(exit_penalty=pen))
        env.reset(seed=0, options={"position": (2.1, 0.4)})
        steps = run(env, [env.encode_action(EAST, 1, 0)] * 10)
        assert steps[-1][4]["truncation_reason"] == "left the area" and steps[-1][3] and not steps[-1][2]
        rewards[pen] = [r for _, r, *_ in steps]
    assert rewards[0.0][:-1] == rewards[3.0][:-1]  # the steps inside the area are unchanged
    assert rewards[3.0][-1] == pytest.approx(rewards[0.0][-1] - 3.0)  # only the leaving step pays it
    # the other limits do not
    env = SurveyEnv(sites=[crossing_site()], perception=untrained, config=SurveyConfig(max_steps=2, exit_penalty=5.0))
    env.reset(seed=0, options={"position": (0.5, 0.5)})
    steps = run(env, [env.encode_action(NORTH, 0, 0)] * 3)
    assert steps[-1][4]["truncation_reason"] == "step limit" and steps[-1][1] > -1.0
    with pytest.raises(ValueError, match="exit_penalty"):
        SurveyConfig(exit_penalty=-1.0)


def test_battery_trace_and_step_limits_truncate(untrained):
    site = crossing_site()
    env = SurveyEnv(sites=[site], perception=untrained,
                    config=SurveyConfig(battery_capacity=1.0, drain_per_metre=2.0, drain_per_trace=0.0))
    env.reset(seed=0, options={"position": (0.5, 0.5)})
    steps = run(env, [env.encode_action(NORTH, 1, 0)] * 10)
    assert len(steps) == 2 and steps[-1][3] and not steps[-1][2]
    assert steps[-1][4]["truncation_reason"] == "battery empty" and steps[-1][4]["battery"] == 0.0
    assert steps[0][4]["battery"] == pytest.approx(0.5)

    env = SurveyEnv(sites=[site], perception=untrained, config=SurveyConfig(max_traces=10))
    env.reset(seed=0, options={"position": (0.5, 0.5)})
    steps = run(env, [env.encode_action(NORTH, 0, 0)] * 10)
    assert len(steps) == 2 and steps[-1][3] and not steps[-1][2]
    assert steps[-1][4]["truncation_reason"] == "trace limit" and steps[-1][4]["traces"] == 10

    env = SurveyEnv(sites=[site], perception=untrained, config=SurveyConfig(max_steps=3))
    env.reset(seed=0, options={"position": (0.5, 0.5)})
    steps = run(env, [env.encode_action(NORTH, 0, 0)] * 10)
    assert len(steps) == 3 and steps[-1][3] and not steps[-1][2]
    assert steps[-1][4]["truncation_reason"] == "step limit"


def test_declare_terminates(untrained):
    cfg = SurveyConfig()
    env = SurveyEnv(sites=[crossing_site()], perception=untrained, config=cfg)
    env.reset(seed=0, options={"position": (0.5, 0.5)})
    obs, r, term, trunc, info = env.step(env.declare_action)
    assert term is True and trunc is False and info["declared"] and not info["success"]
    assert r == pytest.approx(-cfg.step_cost - cfg.failure_penalty)  # nothing seen: a failed declaration
    assert env.observation_space.contains(obs)


def test_declaration_success_needs_apex_and_material():
    cfg = SurveyConfig(detect_threshold=0.5)
    cases = [(math.pi / 2, [0.9, 0.05, 0.05], True),  # crossed, box on the apex, metal: success
             (math.pi / 2, [0.05, 0.9, 0.05], False),  # wrong material
             (math.pi / 2, [0.45, 0.3, 0.25], False),  # right but below the confidence threshold
             (0.0, [0.9, 0.05, 0.05], False)]  # along the pipe (at 0.1 m): no apex on the line
    for angle, probs, expected in cases:
        env = SurveyEnv(sites=[crossing_site(angle)], perception=stub(probs), config=cfg)
        start = (1.0, 1.5) if angle else (0.5, 1.6)
        env.reset(seed=0, options={"position": start, "freq": 1})
        info = run(env, [env.encode_action(EAST, 1, 1)] * 4)[-1][4]
        if expected:
            box, k = info["detected_box"], info["apex_trace"]
            assert box is not None and box[0] <= k < box[2] and box[1] <= info["apex_sample"] < box[3]
        obs, r, term, trunc, info = env.step(env.declare_action)
        assert term and info["success"] is expected, (angle, probs)
        assert r == pytest.approx(-cfg.step_cost + (cfg.success_bonus if expected else -cfg.failure_penalty))


@pytest.mark.parametrize("kind", ["gain", "combined"])
def test_declare_reward_is_what_declaring_earns(kind):
    cfg = SurveyConfig(reward=kind)
    for probs, expect_success in (([0.9, 0.05, 0.05], True), ([0.05, 0.9, 0.05], False)):
        outcomes = []
        for n_moves in (0, 2, 4):
            env = SurveyEnv(sites=[crossing_site()], perception=stub(probs), config=cfg)
            obs, info = env.reset(seed=0, options={"position": (1.0, 1.5), "freq": 1})
            for _ in range(n_moves):
                obs, r, term, trunc, info = env.step(env.encode_action(EAST, 1, 1))
            promised = info["declare_reward"]
            obs, r, term, trunc, info = env.step(env.declare_action)
            assert term and r == pytest.approx(promised)
            outcomes.append(info["success"])
        assert outcomes == ([False, True, True] if expect_success else [False] * 3)  # metal, once crossed


def test_auto_declare_when_confident():
    env = SurveyEnv(sites=[crossing_site()], perception=stub([0.9, 0.05, 0.05]),
                    config=SurveyConfig(auto_declare=True, detect_threshold=0.8))
    env.reset(seed=0, options={"position": (1.0, 1.5), "freq": 1})
    steps = run(env, [env.encode_action(EAST, 1, 1)] * 8)
    *_, term, trunc, info = steps[-1]
    assert term and not trunc and info["declared"] and info["detected_box"] is not None


# --- rewards ---------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["roi", "class", "combined", "gain"])
def test_reward_variants_follow_their_formulas(kind):
    probs = [0.7, 0.2, 0.1]
    cfg = SurveyConfig(reward=kind, eta=0.7, rho=1.3, step_cost=0.05, success_bonus=4.0, failure_penalty=1.5)
    env = SurveyEnv(sites=[crossing_site()], perception=stub(probs), config=cfg)
    env.reset(seed=0, options={"position": (1.1, 1.5), "freq": 0})
    actions = [env.encode_action(EAST, 0, 0)] * 2 + [env.encode_action(EAST, 1, 0)] * 3 + [env.declare_action]
    phi_prev, total_gain = 0.0, 0.0
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        b = env.line_bscan()
        if b.shape[0] >= cfg.min_line_traces:  # the perceptor's numbers, recomputed independently
            res = detect_roi(b, env.site.dt, env.perception.detector)
            assert info["detected_box"] == res.box
            assert info["r_i"] == pytest.approx(roi_reward(res) if res.box is not None else 0.0)
            assert info["r_m"] == pytest.approx(confidence_reward(np.array(probs)) if res.box is not None else 0.0)
        else:
            assert info["r_i"] == info["r_m"] == 0.0
        phi = cfg.eta * info["r_i"] + cfg.rho * info["r_m"]
        expected = {"roi": info["r_i"], "class": info["r_m"], "combined": phi,
                    "gain": phi - phi_prev - cfg.step_cost}[kind]
        if info["declared"]:
            expected += cfg.success_bonus if info["success"] else -cfg.failure_penalty
        assert r == pytest.approx(expected)
        total_gain += phi - phi_prev - cfg.step_cost
        phi_prev = phi
    assert term and info["declared"]
    assert info["r_i"] > 0 and info["r_m"] > 0  # the crafted crossing was detected and classified
    # gain telescopes: its per-step part sums to the final potential minus the steps' cost
    assert total_gain == pytest.approx(phi - len(actions) * cfg.step_cost)


def test_literal_classification_reward():
    probs = np.array([0.7, 0.2, 0.1])
    env = SurveyEnv(sites=[crossing_site()], perception=stub(probs),
                    config=SurveyConfig(reward="class", rm_form="literal"))
    env.reset(seed=0, options={"position": (1.0, 1.5), "freq": 1})
    obs, r, term, trunc, info = run(env, [env.encode_action(EAST, 1, 1)] * 4)[-1]
    assert info["detected_box"] is not None
    assert r == pytest.approx(entropy_reward_literal(probs)) == pytest.approx(info["r_m"])


# --- Gymnasium conformance -------------------------------------------------------------

def test_check_env(smoke_sites, untrained):
    env = SurveyEnv(sites=smoke_sites, perception=untrained)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no spec" (render modes not tested): see the next test
        check_env(env.unwrapped, skip_render_check=True)


def test_registered_id_and_render():
    env = gym.make(ENV_ID, run_dir=str(smoke()), perception="untrained", n_sites=3, render_mode="rgb_array")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=3)
    frame = env.render()
    assert frame.shape == (256, 512, 3) and frame.dtype == np.uint8
    env.close()


def test_same_seed_same_episode(smoke_sites, untrained):
    rng = np.random.default_rng(7)
    # long runs in few directions, so that lines grow past min_line_traces and get perceived
    actions = [int(a) for a in np.repeat(rng.integers(0, 48, size=6), 5)]

    def episode(seed):
        env = SurveyEnv(sites=smoke_sites, perception=untrained)
        obs, info = env.reset(seed=seed)
        trail = [(obs, 0.0, info)]
        for a in actions:
            obs, r, term, trunc, info = env.step(a)
            trail.append((obs, r, info))
            if term or trunc:
                break
        return trail

    a, b = episode(11), episode(11)
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b):
        np.testing.assert_array_equal(oa["bscan"], ob["bscan"])
        np.testing.assert_array_equal(oa["platform"], ob["platform"])
        assert ra == rb and ia["detected_box"] == ib["detected_box"] and ia["r_i"] == ib["r_i"]
    assert any(i["line_traces"] >= 4 for _, _, i in a)
    c = episode(12)
    assert not np.array_equal(a[0][0]["platform"], c[0][0]["platform"])  # another start


def test_observation_and_info_layout(untrained):
    env = SurveyEnv(sites=[crossing_site()], perception=untrained)
    obs, info = env.reset(seed=0, options={"position": (1.5, 0.75), "freq": 2})
    assert INFO_KEYS <= set(info)
    assert env.action_space.n == 8 * 2 * 3 + 1 and env.declare_action == 48
    assert env.decode_action(env.encode_action(5, 1, 2)) == (5, 1, 2) and env.decode_action(48) is None
    p = dict(zip(env.platform_fields, obs["platform"]))
    assert p["x"] == pytest.approx(0.5) and p["y"] == pytest.approx(0.25) and p["battery"] == 1.0
    assert p["freq_2"] == 1.0 and sum(v for k, v in p.items() if k.startswith("heading")) == 0.0
    assert np.all(obs["bscan"] == 0.5)  # nothing recorded yet
    obs, r, term, trunc, info = env.step(env.encode_action(NORTH, 1, 2))
    assert INFO_KEYS <= set(info)
    p = dict(zip(env.platform_fields, obs["platform"]))
    assert p["heading_2"] == 1.0 and p["line_length"] == pytest.approx(0.25 / 3.0) and p["time"] == 0.01
    img = obs["bscan"][0]
    assert img.shape == (64, 64) and np.all(img[:, :40] == 0.5)  # 13 of 64 slots filled, newest on the right
    assert env.observation_space.contains(obs)


def test_percept_fields_of_the_platform_vector():
    env = SurveyEnv(sites=[crossing_site()], perception=stub([0.2, 0.7, 0.1]))
    D, F, W = env.n_directions, env.n_frequencies, env.config.max_line_traces
    assert env.platform_fields[5 + F + D:] == ("r_i", "confidence", "line_fill", "roi_lag", "roi_width")
    obs, info = env.reset(seed=0, options={"position": (1.0, 1.5), "freq": 1})
    p = dict(zip(env.platform_fields, obs["platform"]))
    assert p["r_i"] == p["confidence"] == p["line_fill"] == p["roi_lag"] == p["roi_width"] == 0.0
    seen_box = False
    for _ in range(6):  # across the pipe (axis along y through x = 1.5)
        obs, r, term, trunc, info = env.step(env.encode_action(EAST, 1, 1))
        p = dict(zip(env.platform_fields, obs["platform"]))
        n = info["line_traces"]
        assert p["line_fill"] == pytest.approx(n / W)
        assert p["r_i"] == pytest.approx(min(info["r_i"], 2.0), rel=1e-6)
        assert p["confidence"] == pytest.approx(info["confidence"])
        box = info["detected_box"]
        if box is None:
            assert p["roi_lag"] == p["roi_width"] == 0.0
        else:
            seen_box = True
            assert p["confidence"] == pytest.approx(0.7)
            assert p["roi_width"] == pytest.approx((box[2] - box[0]) / W)
            assert p["roi_lag"] == pytest.approx((n - 1 - 0.5 * (box[0] + box[2] - 1)) / W)
        assert env.observation_space.contains(obs)
    assert seen_box and p["roi_lag"] > 0  # the hyperbola's centre fell behind the newest trace
    plain = SurveyEnv(sites=[crossing_site()], perception=stub([0.2, 0.7, 0.1]),
                      config=SurveyConfig(percept_obs=False))
    assert plain.observation_space["platform"].shape == (5 + F + D,)
    assert plain.platform_fields == env.platform_fields[:5 + F + D]


def test_make_survey_env_factory(untrained):
    with pytest.warns(UserWarning, match="val"):
        env = make_survey_env(smoke(), "test", config={"area": 2.0, "max_steps": 5}, perception=untrained,
                              n_sites=2, seed=0)
    assert len(env.sites) == 2 and all(s.split == "val" and s.area == 2.0 for s in env.sites)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    with pytest.raises(ValueError, match="reward"):
        SurveyConfig(reward="typo")
