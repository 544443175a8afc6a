"""The ``train-agent`` stage, the baselines and the evaluation (pipelines/agents/{baselines,evaluate,stage}).

Fast parts use hand-made synthetic sites and a stub classifier; the stage and the CLI run on a
tiny smoke dataset made in a temporary directory (generate -> build-roi -> train-classifier
with one epoch), trained for a few hundred steps.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from cli import load_benchmark, run_cli
from conftest import copy_smoke_run
import torch

from pipelines.agents.baselines import RandomPolicy, RasterSurvey, SweepHeuristic, battery_used
from pipelines.agents.evaluate import ROW_FIELDS, evaluate_policy
from pipelines.stages.comparison import run_comparison
from pipelines.stages.train_agent import run_train_agent
from pipelines.agents.run_config import agent_dir, sb3_available
from pipelines.artefacts import ArtefactError
from pipelines.config import ConfigError, apply_overrides, preset
from pipelines.survey import ENV_ID, Perception, SurveyConfig, SurveyEnv, synthetic_site


def stub(probs=(0.9, 0.05, 0.05)) -> Perception:
    """Default detector and a classifier that always returns ``probs``."""
    p = np.asarray(probs, dtype=np.float64)
    return Perception(classifier=lambda crop: p)




# --- stable-baselines3 on the registered env, unchanged ---------------------------------------

@pytest.mark.skipif(not sb3_available(), reason="stable-baselines3 is not installed (optional extra 'sb3')")
def test_sb3_dqn_trains_on_the_registered_survey_env():
    from stable_baselines3 import DQN

    env = gym.make(ENV_ID, sites=[synthetic_site(axis_angle=1.0)], perception="untrained")
    model = DQN("MultiInputPolicy", env, buffer_size=500, learning_starts=50, batch_size=16, train_freq=4,
                target_update_interval=100, policy_kwargs={"normalize_images": False}, seed=0, verbose=0)
    model.learn(total_timesteps=300)
    assert model.num_timesteps >= 300
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))


# --- the conventional raster survey ------------------------------------------------------------

def test_raster_covers_the_area_and_its_accounting_adds_up():
    site = synthetic_site(axis_point=(1.4, 1.6), axis_angle=math.pi / 2)  # a pipe along y: every line crosses
    cfg = SurveyConfig()
    env = SurveyEnv(sites=[site], config=cfg, perception=stub())
    spacing = 0.5
    row = RasterSurvey(spacing=spacing).run_episode(env, site=0, seed=0)
    A = site.area
    n = row["lines"]
    assert n == 6
    offsets = np.asarray(row["line_offsets"])
    np.testing.assert_allclose(offsets, spacing / 2 + spacing * np.arange(n), atol=1e-9)
    # coverage: no point of the area is farther than spacing / 2 from a line
    assert offsets[0] <= spacing / 2 + 1e-9 and A - offsets[-1] <= spacing / 2 + 1e-9
    assert np.all(np.diff(offsets) <= spacing + 1e-9)
    np.testing.assert_allclose(row["line_lengths"], A)
    # distance = the lines + the shifts between them
    assert row["distance_m"] == pytest.approx(sum(row["line_lengths"]) + row["turn_distance_m"])
    assert row["turn_distance_m"] == pytest.approx((n - 1) * spacing)
    # traces every `spacing` metres of path, plus the first trace of each new segment
    segments = n + (n - 1)
    assert abs(row["traces"] - row["distance_m"] / site.spacing) <= segments + 1
    # steps at the fast speed
    fast = max(cfg.speeds)
    assert row["steps"] == n * round(A / fast) + (n - 1) * round(spacing / fast)
    # battery from the env's drain rates, not truncated: a full raster exceeds the agent's battery
    assert row["battery_used"] == pytest.approx(battery_used(cfg, row["distance_m"], row["traces"]))
    assert row["battery_used"] > 1.0
    # the offline processing finds the pipe on every crossing line and declares a success
    assert row["lines_crossing"] == n and row["declared"] and row["success"]
    assert row["predicted_material"] == "metal" and row["material_correct"]


def test_raster_fails_with_the_wrong_material_and_reports_it():
    site = synthetic_site(axis_point=(1.4, 1.6), axis_angle=math.pi / 2, material="pvc")
    env = SurveyEnv(sites=[site], perception=stub())
    res = evaluate_policy(env, RasterSurvey(), n_episodes=1, seed=0)
    s = res["summary"]
    assert s["success_rate"] == 0.0 and s["material_accuracy"] == 0.0 and s["losses"] == 1


# --- the heuristic, random and the evaluation protocol ------------------------------------------

def test_heuristic_and_random_run_and_rows_carry_scene_factors():
    sites = [synthetic_site(axis_point=(1.4, 1.6), axis_angle=a) for a in (0.4, 1.3, 2.5)]
    env = SurveyEnv(sites=sites, perception=stub())
    for policy in (SweepHeuristic(), RandomPolicy(seed=3)):
        res = evaluate_policy(env, policy, n_episodes=6, seed=0)
        s = res["summary"]
        assert s["episodes"] == 6 and s["wins"] + s["losses"] == 6
        assert s["success_rate"] == pytest.approx(s["wins"] / 6)
        for key in ("material_accuracy", "mean_steps", "mean_distance_m", "mean_traces", "mean_battery_used"):
            assert key in s
        rows = res["episodes"]
        assert [r["site"] for r in rows] == [0, 1, 2, 0, 1, 2]  # the same sites for every policy
        for r in rows:
            assert set(ROW_FIELDS) <= set(r)
            assert r["material"] == sites[r["site"]].material and r["medium"] == "synthetic"
            assert r["declared"] or r["truncated"]
            # the move that empties the battery completes, so only then can the use pass 100 %
            assert r["battery_used"] >= 0.0
            assert r["battery_used"] <= 1.0 or r["truncation_reason"] == "battery empty"
    # the heuristic moves in straight sweeps at the middle frequency
    assert {r["frequency_index"] for r in evaluate_policy(env, SweepHeuristic(), 3, seed=0)["episodes"]} == {1}


def test_truncations_count_as_losses():
    env = SurveyEnv(sites=[synthetic_site()], config=SurveyConfig(max_steps=3), perception=stub())

    def never_declares(obs, info):
        return env.encode_action(0, 0, 1)  # slowly east, never declares

    res = evaluate_policy(env, never_declares, n_episodes=2, seed=0)
    assert res["summary"]["success_rate"] == 0.0 and res["summary"]["truncations"] == 2
    assert res["summary"]["material_accuracy"] is None  # nothing declared


# --- the stage and the CLI on a tiny smoke run ------------------------------------------------

@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    """generate -> build-roi (a small grid) -> train-classifier (one epoch), in process."""
    from pipelines.stages.train_classifier import run_train_classifier
    from pipelines.stages.build_roi import run_build_roi

    data = tmp_path_factory.mktemp("agent")
    cfg = apply_overrides(preset("smoke"), {"roi.alphas": "1,2", "roi.gains": "none,power:2",
                                            "classifier.epochs": 1})
    threads = torch.get_num_threads()
    try:
        copy_smoke_run(data)
        run_build_roi(cfg, data / "s")
        run_train_classifier(cfg, data / "s")
    finally:
        torch.set_num_threads(threads)
    return data


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread: the nets are tiny, and a second thread on a busy 2-core machine is
    many times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_cli_trains_dqn_and_writes_its_artefacts(smoke_run):
    args = ("train-agent", "--preset", "smoke", "--run", "s", "--data-dir", str(smoke_run), "--no-progress",
            "--policy", "dqn", "--set", "agent.total_steps=200")
    r = run_cli(*args)
    assert r.returncode == 0, r.stderr
    out = smoke_run / "s" / "agent" / "dqn-gain-decay"
    for name in ("model.pt", "episodes.csv", "learning_curve.png", "manifest.json", "checkpoints/last.pt"):
        assert (out / name).is_file(), name
    with open(out / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and {"episode", "return", "length", "success", "distance", "traces", "battery", "epsilon",
                     "loss"} <= set(rows[0])
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["inputs"]) == {"scenes/manifest.json", "roi/roi.json", "classifier/model.pt"}
    assert manifest["counts"]["steps"] == 200
    ckpt = torch.load(out / "model.pt", map_location="cpu", weights_only=True)
    assert ckpt["counters"]["global_step"] == 200
    r2 = run_cli(*args)
    assert r2.returncode == 0 and "skipped (current)" in r2.stdout
    # a checkpoint from another config is refused, naming the field
    r3 = run_cli(*args, "--set", "agent.dqn.learning_rate=0.002")
    assert r3.returncode == 2 and "checkpoint from another config" in r3.stderr and "learning_rate" in r3.stderr
    assert "Traceback" not in r3.stderr
    # Q-learning writes its table (in process: the same call the CLI makes)
    cfg = apply_overrides(preset("smoke"), {"agent.total_steps": 200})
    s = run_train_agent(cfg, smoke_run / "s", "qlearning")
    assert s["steps"] == 200 and (smoke_run / "s" / "agent" / "qlearning-gain-decay" / "q_table.npz").is_file()


def _interrupt_on_third_episode(seen: list[int]):
    """An episode callback that records each episode's step count in ``seen`` and raises
    KeyboardInterrupt at the third episode (before its log line)."""
    def interrupt(record, info, agent):
        seen.append(record["step"])
        if len(seen) == 3:
            raise KeyboardInterrupt
    return interrupt


def test_resume_after_interruption_continues_from_the_checkpoint(smoke_run):
    # short episodes (a near-greedy policy may circle until the step limit): several per run
    cfg = apply_overrides(preset("smoke"), {"agent.total_steps": 240, "agent.checkpoint_every": 1,
                                            "agent.dqn.learning_starts": 50, "survey.max_steps": 25})
    run_dir = smoke_run / "s"
    seen: list[int] = []
    interrupt = _interrupt_on_third_episode(seen)
    with pytest.raises(KeyboardInterrupt):
        run_train_agent(cfg, run_dir, "dqn", "roi", "fixed", force=True, callback=interrupt)
    out = agent_dir(run_dir, "dqn", "roi", "fixed")
    saved = torch.load(out / "checkpoints" / "last.pt", map_location="cpu", weights_only=True)
    step0, ep0 = saved["counters"]["global_step"], saved["counters"]["episode"]
    # the interruption came before the third episode's log line: the checkpoint claims the two
    # logged episodes and every step taken
    assert step0 == seen[-1] and ep0 == 2
    first = []
    s = run_train_agent(cfg, run_dir, "dqn", "roi", "fixed", callback=lambda r, i, a: first.append(r))
    assert s["resumed_from_episode"] == ep0 and s["steps"] == 240
    assert first[0]["episode"] == ep0 + 1 and first[0]["step"] > step0
    assert first[0]["step"] - first[0]["length"] == step0  # the first resumed episode starts at the checkpoint
    with open(out / "episodes.csv", newline="") as fh:
        eps = [int(r["episode"]) for r in csv.DictReader(fh)]
    assert eps == sorted(set(eps)) and eps[-1] == s["episodes"]


def test_comparison_runs_every_method_with_two_training_seeds(smoke_run):
    cfg = apply_overrides(preset("smoke"), {"agent.total_steps": 120, "agent.eval_episodes": 2,
                                            "agent.dqn.learning_starts": 50, "evaluate.headline_seeds": 2})
    res = run_comparison(cfg, smoke_run / "s", reward="gain", epsilon="random")
    keys = [m["key"] for m in res["methods"]]
    expected = ["dqn", "sb3", "qlearning", "random", "heuristic", "raster"]
    if not sb3_available():
        expected.remove("sb3")
        assert any("SB3" in n for n in res["notes"])
    assert keys == expected
    for m in res["methods"]:
        assert m["summary"]["episodes"] == 2
        if m["key"] not in ("dqn", "sb3", "qlearning"):
            assert "seeds" not in m
            continue
        seed0, seed1 = m["seeds"]  # the headline run, then agent.seed + 1 in agent/seeds/
        assert (seed0["seed"], seed1["seed"]) == (cfg.agent.seed, cfg.agent.seed + 1)
        assert seed0["wins"] == m["summary"]["wins"] and seed1["episodes"] == 2
        assert (smoke_run / "s" / "agent" / "seeds" / f"{m['key']}-gain-random-seed1" / "manifest.json").is_file()
        rates = [seed0["success_rate"], seed1["success_rate"]]
        sp = m["across_seeds"]["success_rate"]
        assert sp["mean"] == pytest.approx(sum(rates) / 2) and sp["sd"] == pytest.approx(abs(rates[0] - rates[1]) / 2 ** 0.5)
    md = (smoke_run / "s" / "agent" / "comparison.md").read_text()
    assert "success rate" in md and "conventional raster" in md and "Across training seeds" in md
    assert (smoke_run / "s" / "agent" / "comparison_episodes.csv").is_file()


def test_methods_evaluated_on_two_processes_give_the_one_process_episodes(smoke_run):
    from pipelines.stages.comparison import evaluate_methods
    from pipelines.stages.train_agent import make_env

    cfg = apply_overrides(preset("smoke"), {"agent.eval_episodes": 3})
    env = make_env(cfg, smoke_run / "s", "test")
    methods = ["random", "heuristic", "raster"]
    one = evaluate_methods(cfg, smoke_run / "s", methods, env, "gain", "decay", workers=1)
    two = evaluate_methods(cfg, smoke_run / "s", methods, env, "gain", "decay", workers=2)
    assert list(one) == list(two) == methods
    for m in methods:
        cols = ("site", "declared", "success", "steps", "distance_m", "predicted_material", "return")
        assert [[r[c] for c in cols] for r in one[m]["episodes"]] == [[r[c] for c in cols] for r in two[m]["episodes"]]
        assert one[m]["summary"]["episodes"] == 3


def test_seed_spread_known_values():
    from pipelines.evaluate.spread import format_spread, seed_spread

    rows = [{"success_rate": r, "success_rate_metal": r + 0.1, "mean_steps": s} for r, s in ((0.2, 50), (0.3, 60), (0.1, 40))]
    sp = seed_spread(rows)
    assert sp["seeds"] == 3
    assert sp["success_rate"]["mean"] == pytest.approx(0.2) and sp["success_rate"]["sd"] == pytest.approx(0.1)
    assert (sp["mean_steps"]["min"], sp["mean_steps"]["max"]) == (40, 60) and sp["mean_steps"]["sd"] == pytest.approx(10)
    assert format_spread(sp["success_rate"], pct=True) == "20.0 ± 10.0 % (10-30)"
    assert seed_spread(rows[:1])["success_rate"]["sd"] == 0.0
    assert seed_spread([{**rows[0], "success_rate_metal": None}])["success_rate_metal"] is None


def test_cli_user_errors(smoke_run, tmp_path):
    # missing roi.json: names the stage to run
    scenes = tmp_path / "noroi" / "scenes"
    scenes.parent.mkdir(parents=True)
    os.symlink(smoke_run / "s" / "scenes", scenes)
    r = run_cli("train-agent", "--preset", "smoke", "--run", "noroi", "--data-dir", str(tmp_path), "--no-progress")
    assert r.returncode == 2 and "acgpr build-roi" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("train-agent", "--preset", "smoke", "--run", "s", "--data-dir", str(smoke_run), "--no-progress",
                "--policy", "ppo")
    assert r.returncode == 2 and "unknown policy 'ppo'" in r.stderr
    with pytest.raises(ValueError, match="unknown reward 'bogus'"):
        run_train_agent(preset("smoke"), smoke_run / "s", reward="bogus")
    with pytest.raises(ArtefactError, match="acgpr generate"):
        run_train_agent(preset("smoke"), tmp_path / "empty")


def test_qlearning_resume_after_interruption_continues_the_log(smoke_run):
    cfg = apply_overrides(preset("smoke"), {"agent.total_steps": 240, "agent.checkpoint_every": 1,
                                            "survey.max_steps": 25})
    run_dir = smoke_run / "s"
    seen: list[int] = []
    interrupt = _interrupt_on_third_episode(seen)
    with pytest.raises(KeyboardInterrupt):
        run_train_agent(cfg, run_dir, "qlearning", "roi", "fixed", force=True, callback=interrupt)
    out = agent_dir(run_dir, "qlearning", "roi", "fixed")
    meta = json.loads(str(np.load(out / "checkpoints" / "q_last.npz")["meta"]))
    # the third episode was interrupted before its log line: the checkpoint claims two episodes, every step
    assert meta["episode"] == 2 and meta["global_step"] == seen[-1]
    first = []
    s = run_train_agent(cfg, run_dir, "qlearning", "roi", "fixed", callback=lambda r, i, a: first.append(r))
    assert s["resumed_from_episode"] == 2 and s["steps"] == 240
    assert first[0]["episode"] == 3 and first[0]["step"] - first[0]["length"] == seen[-1]
    with open(out / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode"]) for r in rows] == list(range(1, s["episodes"] + 1))
    assert all(r["success"] in ("True", "False") and r["states"] for r in rows)  # the stage's survey columns



def test_a_checkpoint_on_other_upstream_artefacts_starts_over_and_a_config_change_is_still_refused(smoke_run):
    from pipelines.layout import CHECKPOINT_STAGE

    cfg = apply_overrides(preset("smoke"), {"agent.total_steps": 240, "agent.checkpoint_every": 1,
                                            "survey.max_steps": 25})
    run_dir = smoke_run / "s"
    with pytest.raises(KeyboardInterrupt):
        run_train_agent(cfg, run_dir, "qlearning", "roi", "fixed", force=True,
                        callback=_interrupt_on_third_episode([]))
    stage_json = agent_dir(run_dir, "qlearning", "roi", "fixed") / "checkpoints" / CHECKPOINT_STAGE
    key = json.loads(stage_json.read_text())
    key["inputs"]["classifier/model.pt"] = "0" * 64  # the checkpoint was trained before train-classifier was redone
    stage_json.write_text(json.dumps(key))
    # a config change on top is still refused, naming the field, and nothing is removed
    other = apply_overrides(cfg, {"agent.qlearning.learning_rate": 0.3})
    with pytest.raises(ArtefactError, match="checkpoint from another config .*learning_rate"):
        run_train_agent(other, run_dir, "qlearning", "roi", "fixed")
    assert stage_json.exists()
    said: list[str] = []
    s = run_train_agent(cfg, run_dir, "qlearning", "roi", "fixed", log=said.append)
    assert s["resumed_from_episode"] is None and s["steps"] == 240
    assert any("other upstream artefacts (classifier/model.pt changed)" in m for m in said)
    with open(agent_dir(run_dir, "qlearning", "roi", "fixed") / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode"]) for r in rows] == list(range(1, s["episodes"] + 1))
    assert json.loads(stage_json.read_text())["inputs"]["classifier/model.pt"] != "0" * 64


def test_sb3_stage_trains_checkpoints_and_resumes(smoke_run, tmp_path, monkeypatch):
    """The stage's own SB3 path (policy "sb3"): episodes logged (with SB3's training loss), a
    checkpoint with SB3's counters, an interrupted run resumed at the checkpoint's step and
    episode, and no SB3-<time> log folder left in the temp directory."""
    pytest.importorskip("stable_baselines3")
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    cfg = apply_overrides(preset("smoke"), {"agent.total_steps": 200, "agent.checkpoint_every": 1,
                                            "agent.dqn.learning_starts": 50, "survey.max_steps": 25})
    run_dir = smoke_run / "s"
    seen: list[int] = []
    interrupt = _interrupt_on_third_episode(seen)
    with pytest.raises(KeyboardInterrupt):
        run_train_agent(cfg, run_dir, "sb3", "gain", "decay", force=True, callback=interrupt)
    out = agent_dir(run_dir, "sb3", "gain", "decay")
    saved = torch.load(out / "checkpoints" / "sb3_last.pt", map_location="cpu", weights_only=True)
    # interrupted inside the third episode's callback: the checkpoint claims the two logged episodes
    assert saved["episode"] == 2 and saved["num_timesteps"] >= seen[-1] and 0 < saved["n_calls"] <= saved["num_timesteps"]
    first = []
    s = run_train_agent(cfg, run_dir, "sb3", "gain", "decay", callback=lambda r, i, a: first.append(r))
    assert s["resumed_from_episode"] == saved["episode"] and s["steps"] >= 200
    assert first[0]["episode"] == saved["episode"] + 1 and first[0]["step"] > saved["num_timesteps"]
    with open(out / "episodes.csv", newline="") as fh:
        eps = [int(r["episode"]) for r in csv.DictReader(fh)]
    assert eps == list(range(1, s["episodes"] + 1))
    assert (out / "model.pt").exists() and (out / "sb3.json").exists()
    with open(out / "episodes.csv", newline="") as fh:
        assert any(math.isfinite(float(r["loss"])) for r in csv.DictReader(fh))
    assert not list(tmp_path.glob("SB3-*"))


def test_a_checkpoint_of_the_former_flat_agent_layout_is_refused_with_how_to_go_on(tmp_path):
    from pipelines.agents.run_config import resume_key, stage_config
    from pipelines.layout import CHECKPOINT_STAGE
    from pipelines.agents.trainers import check_checkpoint_stage

    cfg = preset("smoke")
    key = resume_key(stage_config(cfg, "dqn", "gain", "decay"))
    old = json.loads(json.dumps(key))
    old["agent"] = {k: v for k, v in old["agent"].items() if k not in ("dqn", "qlearning")}
    old["agent"].update(epsilon_start=1.0, epsilon_end=0.05, learning_rate=5e-4, q_learning_rate=0.1)
    (tmp_path / CHECKPOINT_STAGE).write_text(json.dumps(old))
    with pytest.raises(ArtefactError, match="before the \\[agent\\] section embedded .* --force"):
        check_checkpoint_stage(tmp_path, key, tmp_path / "last.pt")
    (tmp_path / CHECKPOINT_STAGE).write_text(json.dumps(key))
    check_checkpoint_stage(tmp_path, key, tmp_path / "last.pt")  # the same layout resumes


def test_sb3_has_its_own_learning_rate_and_exploration_when_set():
    from pipelines.agents.run_config import sb3_kwargs

    base = preset("quick")
    assert sb3_kwargs(base)["learning_rate"] == base.agent.dqn.learning_rate  # 0: the DQN's
    tuned = apply_overrides(base, {"agent.sb3_learning_rate": 3e-4, "agent.sb3_exploration_fraction": 0.25})
    kw = sb3_kwargs(tuned)
    assert kw["learning_rate"] == 3e-4 and kw["exploration_fraction"] == 0.25
    assert tuned.agent.dqn.learning_rate == base.agent.dqn.learning_rate  # ours is untouched
    with pytest.raises(ConfigError, match="sb3_learning_rate"):
        apply_overrides(base, {"agent.sb3_learning_rate": -1})
    with pytest.raises(ConfigError, match="sb3_exploration_fraction"):
        apply_overrides(base, {"agent.sb3_exploration_fraction": 0})


def test_agent_variants_script_reads_named_override_sets():
    mod = load_benchmark("agent_variants")
    assert mod.parse_variant("lr 1e-4:agent.sb3_learning_rate=1e-4; agent.sb3_exploration_fraction = 0.25") == (
        "lr 1e-4", {"agent.sb3_learning_rate": "1e-4", "agent.sb3_exploration_fraction": "0.25"})
    for bad in ("no-colon", "name:", "name:key-without-value"):
        with pytest.raises(SystemExit, match="--variant"):
            mod.parse_variant(bad)
    name, sets = mod.parse_variant("1-step returns:agent.dqn.n_step=1")
    assert apply_overrides(preset("quick"), sets).agent.dqn.n_step == 1 and mod._slug(name) == "1-step-returns"
    # a later call's rows replace the same variants' rows and keep the others (seeds, then an ablation)
    seeds = [{"variant": "headline", "wins": 28}, {"variant": "seed 1", "wins": 28}]
    ablation = [{"variant": "headline", "wins": 27}, {"variant": "1-step returns", "wins": 20}]
    assert mod.merge_rows(seeds, ablation) == [{"variant": "seed 1", "wins": 28}, *ablation]


def test_stopping_rule_script_replays_each_threshold_on_the_greedy_path():
    mod = load_benchmark("stopping_rule")
    # episode 1: declaring pays only at step 3 (margin -0.6); episode 2: greedy declares at step 2 and loses
    eps = [{"margins": [-2.0, -1.2, -0.6, -0.9], "declare_rewards": [-2.0, -2.0, 10.0, -2.0]},
           {"margins": [-0.4, 0.5], "declare_rewards": [10.0, -2.0]}]
    greedy, loose, looser = (mod.stopping_rule(eps, d) for d in (0.0, 0.5, 1.0))
    assert (greedy["wins"], greedy["declared"], greedy["mean_steps"]) == (0, 1, 3.0)  # 4 steps + 2 steps
    assert (loose["wins"], loose["declared"], loose["mean_steps"]) == (1, 1, 2.5)  # ep 2 stops at step 1
    assert (looser["wins"], looser["mean_steps"]) == (2, 2.0)  # ep 1 at step 3, ep 2 at step 1
    assert mod.stopping_rule(eps, 1.5)["wins"] == 1  # ep 1 now stops at step 2, too early


def test_success_ceiling_sees_wins_only_on_the_lines_that_cross_the_pipe():
    import math

    from pipelines.survey import Perception, SurveyConfig, SurveyEnv, synthetic_site

    mod = load_benchmark("success_ceiling")
    # the axis runs north through the centre: the 90-degree line drives along it, the others cross it
    site = synthetic_site(material="metal", axis_point=(1.5, 1.5), axis_angle=math.pi / 2)
    metal = np.array([0.9, 0.05, 0.05])
    env = SurveyEnv(sites=[site], perception=Perception(classifier=lambda crop: metal), config=SurveyConfig())
    windows = mod.site_windows(env, 0, 64)
    along = [w for w in windows if mod.HEADING_DEGREES[w["line"]] == 90]
    assert along and not any(w["win"] for w in along)
    for line in (0, 2, 3):
        for f in range(3):
            assert any(w["win"] for w in windows if w["line"] == line and w["freq"] == f)
    steps = {mod.HEADING_DEGREES[w["line"]]: w["steps"] for w in windows}
    assert steps == {0: 12, 90: 12, 45: 17, 135: 17}  # 3 m and 3 sqrt(2) m at 0.25 m a step
    # with crops: each RoI's classifier input, and apex_in (the RoI holds the apex) true wherever a window wins
    cropped = mod.site_windows(env, 0, 64, with_crops=True)
    assert [w["win"] for w in cropped] == [w["win"] for w in windows]
    assert all((w["crop"] is None) == (not w["classified"]) for w in cropped)
    assert all(w["crop"].shape == (64, 64) for w in cropped if w["crop"] is not None)
    assert all(w["apex_in"] for w in cropped if w["win"]) and not any(w["apex_in"] for w in cropped
                                                                       if mod.HEADING_DEGREES[w["line"]] == 90)
    # the same site of PVC: the metal-saying classifier never wins, but wins metal vs non-metal nowhere either
    pvc = SurveyEnv(sites=[synthetic_site(material="pvc", axis_point=(1.5, 1.5), axis_angle=math.pi / 2)],
                    perception=Perception(classifier=lambda crop: metal), config=SurveyConfig())
    assert not any(w["win"] or w["win_metal"] for w in mod.site_windows(pvc, 0, 64))


def test_success_ceilings_learned_selector_ranks_a_known_rule():
    mod = load_benchmark("success_ceiling")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 3))
    y = (x[:, 1] - 0.5 * x[:, 2] > 0).astype(float)
    score = mod.fit_logistic(x, y)(x)
    assert np.mean((score > 0) == (y > 0)) > 0.95


def test_survey_classifier_scores_windows_with_any_model():
    import torch

    mod = load_benchmark("survey_classifier")
    classes = ["metal", "pvc", "concrete"]
    bright, dark = np.ones((64, 64)), np.zeros((64, 64))

    def w(crop, material, r_i, apex_in):
        return {"crop": crop, "material": material, "r_i": r_i, "apex_in": apex_in}

    # site 1: the apex window is bright metal, a clutter window scores higher r_i; site 2: pvc, no RoI at all
    sites = [[w(bright, "metal", 0.5, True), w(dark, "metal", 0.9, False)], [{"crop": None}]]
    x, y = mod.crops_and_labels(sites[0], classes)
    assert x.shape == (2, 1, 64, 64) and list(y) == [0, 0]

    class Brightness(torch.nn.Module):  # metal for a bright crop, pvc for a dark one, sure of either
        def forward(self, t):
            m = t.mean(dim=(1, 2, 3))
            return torch.stack([10 * m, 10 * (1 - m), torch.zeros_like(m)], 1)

    s = mod.window_scores(sites, Brightness(), classes, 0.5)
    assert s["accuracy"] == 0.5  # the dark window says pvc on a metal site
    assert s["oracle"] == 0.5  # site 1 has a winning window, site 2 none
    assert s["rule"] == 0.0  # r_i x confidence picks the clutter window


def test_survey_classifier_saves_a_run_with_its_weights_beside_the_original(tmp_path):
    import torch

    mod = load_benchmark("survey_classifier")
    run = tmp_path / "run"
    for d, f in (("scenes", "manifest.json"), ("roi", "roi.json"), ("classifier", "model.pt"), ("agent", "x")):
        (run / d).mkdir(parents=True)
        (run / d / f).write_text(d)
    (run / "notes.txt").write_text("top level")
    net = torch.nn.Linear(2, 3)
    mod.save_run(run, tmp_path / "out", net)
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["classifier", "notes.txt", "roi", "scenes"]  # no agents
    assert (out / "roi" / "roi.json").read_text() == "roi" and (run / "classifier" / "model.pt").read_text() == "classifier"
    saved = torch.load(out / "classifier" / "model.pt", weights_only=True)
    assert torch.equal(saved["weight"], net.weight.detach())
    with pytest.raises(FileExistsError):
        mod.save_run(run, out, net)


def test_the_belief_settings_identify_a_run_only_when_the_belief_is_kept():
    from pipelines.agents.run_config import stage_config

    base = preset("quick")
    gated = apply_overrides(base, {"survey.belief_gate": 0.8})
    assert stage_config(gated, "dqn", "gain", "decay") == stage_config(base, "dqn", "gain", "decay")
    on = apply_overrides(base, {"survey.evidence": True})
    on_gated = apply_overrides(on, {"survey.belief_gate": 0.8})
    assert stage_config(on_gated, "dqn", "gain", "decay")["survey"]["belief_gate"] == 0.8
    assert stage_config(on_gated, "dqn", "gain", "decay") != stage_config(on, "dqn", "gain", "decay")
    raw = apply_overrides(base, {"survey.belief_probabilities": "raw"})
    assert stage_config(raw, "dqn", "gain", "decay") == stage_config(base, "dqn", "gain", "decay")
    on_raw = apply_overrides(on, {"survey.belief_probabilities": "raw"})
    assert stage_config(on_raw, "dqn", "gain", "decay")["survey"]["belief_probabilities"] == "raw"


def test_window_agreement_fuses_and_measures_correlated_errors_on_known_sites():
    mod = load_benchmark("window_agreement")
    right, wrong, unsure = [0.7, 0.2, 0.1], [0.2, 0.7, 0.1], [0.34, 0.33, 0.33]
    # independent errors: each site has 2 of 3 windows right -> fused and majority right everywhere
    indep = [(0, np.array([right, right, wrong])) for _ in range(4)]
    g = mod.agreement(indep, min_windows=3)
    assert (g["sites"], g["window"], g["fused"], g["majority"]) == (4, pytest.approx(2 / 3), 1.0, 1.0)
    # every site alike: no between-site variance, the ICC at its floor -1 / (n - 1)
    assert g["icc"] == pytest.approx(-0.5) and g["share_hist"] == [0, 0, 0, 4, 0]
    # correlated errors: half the sites all right, half all wrong -> fusing gains nothing, ICC 1
    corr = [(0, np.array([right] * 3)), (0, np.array([right] * 3)), (0, np.array([wrong] * 3)),
            (0, np.array([wrong] * 3))]
    g = mod.agreement(corr, min_windows=3)
    assert (g["window"], g["fused"], g["majority"]) == (0.5, 0.5, 0.5) and g["icc"] == pytest.approx(1.0)
    # a confident right window outweighs two unsure wrong-leaning ones in the log-sum, not in the vote
    mixed = [(0, np.array([[0.98, 0.01, 0.01], [0.3, 0.4, 0.3], [0.3, 0.4, 0.3]]))]
    g = mod.agreement(mixed + [(0, np.array([unsure]))], min_windows=3)  # the one-window site is left out
    assert (g["sites"], g["fused"], g["majority"]) == (1, 1.0, 0.0)
    assert mod.agreement([(0, np.array([right]))], min_windows=3) == {"sites": 0}


def test_the_budget_step_cost_identifies_only_a_budgeted_training():
    from pipelines.agents.run_config import stage_config

    base = preset("quick")
    priced = apply_overrides(base, {"survey.budget_step_cost": 0.05})
    assert stage_config(priced, "dqn", "gain", "decay") == stage_config(base, "dqn", "gain", "decay")
    fractions = (0.15, 0.3, 1.0)
    assert stage_config(priced, "dqn", "gain", "decay", fractions)["survey"]["budget_step_cost"] == 0.05
    assert stage_config(priced, "dqn", "gain", "decay", fractions) != stage_config(base, "dqn", "gain", "decay",
                                                                                  fractions)
