"""The evaluate stage and `acgpr run`: convergence and trend maths on known answers, the sweep
configs, the training plan, and the whole smoke pipeline through the real console script
(every figure, every metrics.json number finite, caching, --force, errors)."""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np
import pytest

from cli import run_cli
from conftest import copy_smoke_run

from pipelines.config import ConfigError, EvaluateConfig, preset, resolve_config
from pipelines.evaluate import (SweepPoint, compare_trend, convergence_index, moving_average, steps_to_convergence,
                                sweep_generate_config, sweep_points, trend)
from pipelines.stages.agent_trainings import training_jobs
from pipelines.stages.evaluate import BUDGET_FIGURE, FIGURES
from pipelines.scenes.sampler import sample_scenes




# --- convergence (Table IV's definition) ------------------------------------------------------

def test_moving_average_is_trailing_mean():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(moving_average(x, 2), [1.0, 1.5, 2.5, 3.5, 4.5])
    np.testing.assert_allclose(moving_average(x, 10), np.cumsum(x) / np.arange(1, 6))
    with pytest.raises(ValueError):
        moving_average(x, 0)


def test_convergence_of_a_ramp_then_plateau():
    returns = np.concatenate([np.linspace(-10.0, 0.0, 50), np.zeros(100)])
    k = convergence_index(returns, window=1, tolerance=0.1)
    # with window 1 the band is |r| <= 1: the ramp enters it at -1, i.e. index 45
    assert k == int(np.flatnonzero(np.abs(returns) <= 1.0)[0])
    steps = np.arange(1, returns.size + 1) * 10
    assert steps_to_convergence(steps, returns, window=1, tolerance=0.1) == steps[k]


def test_no_convergence_when_still_rising_or_too_short():
    assert convergence_index(np.linspace(0.0, 1.0, 100), window=10, tolerance=0.05) is None
    assert convergence_index([], window=5) is None
    assert convergence_index(np.ones(30), window=5) == 0  # flat from the start
    with pytest.raises(ValueError):
        steps_to_convergence([1, 2], [0.0], window=1)


def test_trend_and_comparison_with_the_paper():
    t = trend([0.1, 0.5, 0.9], [0.9, 0.5, 0.1])
    assert t["direction"] == -1 and t["slope"] == pytest.approx(-1.0)
    assert trend([0.1, 0.9], [0.5, 0.52])["direction"] == 0  # a 2-point change is flat
    c = compare_trend("clay", [0.1, 0.5, 0.9], [0.6, 0.4, 0.2])
    assert c["agrees"] and "falls" in c["sentence"] and "agrees" in c["sentence"]
    d = compare_trend("diameter", [0.05, 0.3], [0.6, 0.2])
    assert not d["agrees"] and "differs" in d["sentence"]


# --- sweeps -------------------------------------------------------------------------------

def test_sweep_points_cover_both_figures():
    e = EvaluateConfig()
    pts = sweep_points(e)
    n = len(e.clay_values) + len(e.sand_values) + len(e.sweep_media) * (len(e.diameter_values) + len(e.depth_values))
    assert len(pts) == n
    assert {p.medium for p in pts if p.factor in ("clay", "sand")} == {"heterogeneous"}
    assert len({p.name for p in pts}) == n  # one directory per point


@pytest.mark.parametrize("world", ["paper", "utilities"])
@pytest.mark.parametrize("factor,value", [("clay", 0.9), ("clay", 0.1), ("sand", 0.9), ("sand", 0.3)])
def test_sweep_config_pins_the_fraction_and_stays_feasible(factor, value, world):
    base = resolve_config("quick", sets=[f"scenes.materials={world}"]).generate
    e = EvaluateConfig()
    cfg = sweep_generate_config(base, SweepPoint(factor, value, "heterogeneous"), e, index=3)
    scenes = sample_scenes(cfg)  # validates the config too
    assert len(scenes) == e.sweep_scenes_per_material * len(base.materials)
    for s in scenes:
        assert getattr(s, factor) == pytest.approx(value)
        assert s.sand + s.clay <= 1.0 + 1e-9
        assert s.split == "test" and s.medium == "heterogeneous"
        assert s.diameter == pytest.approx(e.sweep_diameter) and s.depth == pytest.approx(e.sweep_depth)
    assert cfg.seed != base.seed


@pytest.mark.parametrize("world", ["paper", "utilities"])
def test_sweep_config_widens_the_domain_for_a_large_pipe(world):
    base = resolve_config("quick", sets=[f"scenes.materials={world}"]).generate
    cfg = sweep_generate_config(base, SweepPoint("diameter", 1.2, "wet_sand"), EvaluateConfig(), index=0)
    scenes = sample_scenes(cfg)  # wet sand: short lines (slow soil), so the margin must grow
    assert all(s.diameter == pytest.approx(1.2) and s.medium == "wet_sand" for s in scenes)
    assert cfg.margin > base.margin
    assert all(abs(s.x_offset) + 0.6 <= s.line_length / 2 + cfg.margin for s in scenes)
    with pytest.raises(ConfigError, match="clay_values"):
        sweep_generate_config(base, SweepPoint("clay", 1.2, "heterogeneous"), EvaluateConfig())


def test_sweep_tasks_on_the_scheduler_make_each_point_once_and_report_a_missing_dataset(tmp_path):
    """Points made by the scheduler's workers are the generate stage's datasets (the same files
    the in-process path writes); a made point is not queued again; a point that cannot be
    written is reported by collect() (naming the task and the path), not raised."""
    from pipelines.layout import RunLayout
    from pipelines.stages.scheduler import Scheduler
    from pipelines.stages.sweep_datasets import generate_sweep_point, point_dir, sweep_keys, sweep_tasks

    cfg = preset("smoke")
    pts = sweep_points(cfg.evaluate)
    run = copy_smoke_run(tmp_path / "a", "smoke") / "smoke"
    tasks = sweep_tasks(cfg, RunLayout(run))
    assert [t.key for t in tasks] == sweep_keys(cfg) and len(tasks) == len(pts)
    with Scheduler(2) as sched:
        sched.submit([tasks[1]])
        made, errors = sched.collect([tasks[1].key])
    assert not errors and [o["name"] for o in made.values()] == [pts[1].name]
    assert [t.key for t in sweep_tasks(cfg, RunLayout(run))] == [k for i, k in enumerate(sweep_keys(cfg)) if i != 1]
    twin = copy_smoke_run(tmp_path / "b", "smoke") / "smoke"
    again = generate_sweep_point(cfg, twin, 1)  # the same point in this process, elsewhere
    assert not again["skipped"] and again["scenes"] == made["sweep:1"]["scenes"]
    shards = sorted(point_dir(run, pts[1]).rglob("shard-*.npz"))
    assert shards
    for shard in shards:
        assert shard.read_bytes() == (point_dir(twin, pts[1]) / shard.relative_to(point_dir(run, pts[1]))).read_bytes()
    not_a_dir = tmp_path / "c"
    not_a_dir.write_text("a file where the run directory should be")
    with Scheduler(1) as sched:
        sched.submit(sweep_tasks(cfg, RunLayout(not_a_dir))[:1])
        made, errors = sched.collect(["sweep:0"])
    assert made == {} and re.search(not_a_dir.name, errors["sweep:0"])


def test_training_plan():
    cfg = preset("quick")
    jobs = training_jobs(cfg)
    e = cfg.evaluate
    assert [j.label for j in jobs[:3]] == ["dqn-gain-decay", "sb3-gain-decay", "qlearning-gain-decay"]
    conv = [j for j in jobs if j.group == "convergence"]
    assert len(conv) == len(e.convergence_rewards) * (len(e.convergence_epsilons) + 1)
    assert all(j.steps == e.convergence_steps and "convergence" in j.stage_dir for j in conv)
    assert len({j.stage_dir for j in jobs}) == len(jobs)
    assert "sb3-gain-decay" not in [j.label for j in training_jobs(cfg, include_sb3=False)]
    from dataclasses import replace
    assert not e.budget_agent and not [j for j in jobs if j.group == "budget"]  # quick: over its 30 minutes
    on = training_jobs(replace(cfg, evaluate=replace(e, budget_agent=True)))
    told = [j for j in on if j.group == "budget"]  # the DQN told its budget (evaluate.budget_agent)
    assert [(j.policy, j.stage_dir, j.steps, j.budgeted) for j in told] == [
        ("dqn", "agent/budget/dqn-gain-decay", 0, True)] and not any(j.budgeted for j in on if j not in told)
    assert preset("standard").evaluate.budget_agent and preset("smoke").evaluate.budget_agent
    assert not [j for j in training_jobs(replace(cfg, evaluate=replace(e, budget_agent=True, budgets=())))
                if j.group == "budget"]
    with pytest.raises(ConfigError, match="convergence_rewards"):
        training_jobs(replace(cfg, evaluate=replace(e, convergence_rewards=("fast",))))
    from pipelines.config import apply_overrides
    with pytest.raises(ConfigError, match="headline_seeds"):
        apply_overrides(cfg, {"evaluate.headline_seeds": 0})
    with pytest.raises(ConfigError, match="pgpr_images"):
        apply_overrides(cfg, {"evaluate.pgpr_images": -1})


def test_training_plan_with_three_headline_seeds():
    from dataclasses import replace

    from pipelines.stages.agent_trainings import job_config

    cfg = preset("quick")
    cfg = replace(cfg, agent=replace(cfg.agent, seed=5), evaluate=replace(cfg.evaluate, headline_seeds=3))
    jobs = training_jobs(cfg)
    seeded = [j for j in jobs if j.group == "seed"]
    assert [(j.policy, j.seed) for j in seeded] == [(p, s) for s in (6, 7) for p in ("dqn", "sb3", "qlearning")]
    assert all(j.stage_dir == f"agent/seeds/{j.policy}-gain-decay-seed{j.seed}" and j.steps == 0 for j in seeded)
    assert len({j.stage_dir for j in jobs}) == len(jobs)
    assert [job_config(cfg, j).agent.seed for j in seeded] == [6, 6, 6, 7, 7, 7]
    assert job_config(cfg, jobs[0]).agent.seed == 5  # the headline runs keep the agent's seed
    assert job_config(cfg, seeded[0]).agent.total_steps == cfg.agent.total_steps  # same budget


def test_sweep_resolution_follows_the_wilson_interval():
    from pipelines.agents.evaluate import episodes_for_half_width, widest_half_width, wilson_interval

    for n in (12, 100, 150):  # the widest interval is the one at half the episodes won
        lo, hi = wilson_interval(n // 2, n)
        assert widest_half_width(n) == pytest.approx((hi - lo) / 2, abs=1e-12)
        assert all((b - a) / 2 <= widest_half_width(n) + 1e-12
                   for a, b in (wilson_interval(w, n) for w in range(n + 1)))
    n = episodes_for_half_width(0.08)
    assert widest_half_width(n) <= 0.08 < widest_half_width(n - 1)
    assert 140 <= n <= 155  # about z^2 / (4 h^2) = 150
    assert widest_half_width(12) == pytest.approx(0.246, abs=1e-3)  # the quick preset's sweeps: +-25 points
    with pytest.raises(ValueError, match="half_width"):
        episodes_for_half_width(0.0)


# --- the whole smoke pipeline -----------------------------------------------------------------

NULLABLE = {"ours", "steps_to_convergence", "material_accuracy", "mean_steps_success", "training_steps",
            "training_seconds", "success_rate_ci95", "train_s", "reason", "budget_to_match"}


def _walk(obj, path=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _walk(v, f"{path}[{i}]")
    else:
        yield path, obj


@pytest.fixture(scope="module")
def smoke_pipeline(tmp_path_factory):
    """``acgpr run --preset smoke`` on a run directory holding only the session's smoke dataset."""
    data = copy_smoke_run(tmp_path_factory.mktemp("pipeline"), "smoke")
    r = run_cli("run", "--preset", "smoke", "--data-dir", str(data), "--no-progress")
    assert r.returncode == 0, r.stderr[-3000:]
    return data, r


def test_run_smoke_end_to_end(smoke_pipeline):
    data, r = smoke_pipeline
    report = data / "smoke" / "report"
    for name in FIGURES:
        png = report / "figures" / name
        assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    m = json.loads((report / "metrics.json").read_text())
    for key in ("headline", "sweeps", "fig9", "convergence", "perception", "pgpr", "timings"):
        assert key in m, key
    for f in ("clay", "sand", "diameter", "depth"):
        assert m["sweeps"][f]["values"] and len(m["sweeps"][f]["dqn_success_pooled"]) == len(m["sweeps"][f]["values"])
    keys = {mm["key"] for mm in m["headline"]["methods"]}
    assert {"dqn", "qlearning", "random", "raster"} <= keys
    assert set(m["convergence"]["table_iv"]) == {"decay", "fixed", "random", "qlearning"}
    for path, v in _walk(m):
        if v is None:
            assert path.rsplit(".", 1)[-1].split("[")[0] in NULLABLE, path
        elif isinstance(v, float):
            assert math.isfinite(v), path
    html = (report / "index.html").read_text()
    n_img = html.count("<img ")
    assert n_img >= len(FIGURES) and html.count('src="data:image/png;base64,') == n_img
    assert "http://" not in html and "https://" not in html and "was not produced" not in html
    md = (report / "report.md").read_text()
    assert all(f"figures/{name}" in md for name in FIGURES)
    assert "Table IV" in md and "Paper:" in md and "Learning curve" in md and "Where physics blurs" in md
    assert "Across training seeds" in md and "points needs 147 episodes per point" in md
    assert "4b. Separability" in md and "Separability" in html and m["separability"]["available"]
    assert m["separability"]["world"] == "paper" and m["separability"]["rows"]
    by_key = {mm["key"]: mm for mm in m["headline"]["methods"]}
    seed = preset("smoke").agent.seed
    for key in ("dqn", "qlearning"):  # the smoke preset trains each learned method with two seeds
        assert [r["seed"] for r in by_key[key]["seeds"]] == [seed, seed + 1]
        assert by_key[key]["across_seeds"]["seeds"] == 2
    assert all("seeds" not in by_key[k] for k in ("random", "heuristic", "raster"))
    assert m["sweep_resolution"]["episodes_per_point"] == 2 and m["sweep_resolution"]["episodes_per_point_for_target"] == 147
    status = _status(r.stdout)
    dirs = {"generate": "scenes", "build-roi": "roi", "train-classifier": "classifier", "train-agent": "agent",
            "evaluate": "report"}
    assert status.get("generate") == "cached", r.stdout  # the copied dataset is current
    for stage in list(dirs)[1:]:
        assert status.get(stage) == "ran", (stage, r.stdout)  # a run directory with a dataset only: the rest ran
    for sub in ("scenes", "roi", "classifier", "report"):
        assert (data / "smoke" / sub / "manifest.json").exists(), sub
    assert m["perception"]["roi_baselines"]["whole_image"]["hit_rate"] == 1.0
    assert set(m["fig9"]["baselines"]) == {"majority", "physical_logistic"}
    # the sweep datasets were made on the scheduler's workers beside the classifier and the
    # trainings, each point once, and evaluate found all 8 current
    n_points = len(m["sweep_datasets"])
    early = re.search(r"sweep datasets made beside the earlier stages: (\d+) \((\d+) generated\)", r.stderr)
    assert early or os.cpu_count() == 1, r.stderr[-3000:]  # one core: no worker beside the stages
    assert early is None or int(early.group(1)) == int(early.group(2)) == n_points == 8, r.stderr[-3000:]
    names = re.findall(r"^  sweep (\S+): \d+ scenes in", r.stderr, flags=re.M)  # each made once
    assert sorted(names) == sorted(p["name"] for p in m["sweep_datasets"]), r.stderr[-3000:]
    assert f"sweeps: {n_points} points (0 generated, {n_points} cached)" in r.stderr, r.stderr[-3000:]


def test_run_smoke_budgeted_comparison(smoke_pipeline):
    """The budgeted comparison (evaluate.budgets, on by default): every method's curve over the
    headline's test episodes, the DQN against the others with Holm, the figure and the section."""
    data, _ = smoke_pipeline
    report = data / "smoke" / "report"
    cfg = preset("smoke")
    m = json.loads((report / "metrics.json").read_text())
    bd = m["budgets"]
    fr = list(cfg.evaluate.budgets)
    assert bd["fractions"] == fr and len(bd["budgets"]) == len(fr) and bd["budgets"] == sorted(bd["budgets"])
    assert bd["budgets"][-1] == bd["raster_full_steps"]  # the largest fraction is the whole survey
    assert bd["n_episodes"] == cfg.agent.eval_episodes and bd["n_sites"] == m["headline"]["test_sites"]
    n_freq = len(bd["frequencies_mhz"])
    keys = {"dqn_budget", "dqn", "cut_raster_cycle", "sprt_raster", "coarse_to_fine", "info_gain", "heuristic", "random",
            "oracle"}
    assert set(bd["methods"]) == keys | {f"cut_raster_f{k}" for k in range(n_freq)}
    for key, c in bd["methods"].items():
        assert len(c["rates"]) == len(fr) and all(0 <= r <= 1 for r in c["rates"]), key
        assert all(lo <= r <= hi for r, (lo, hi) in zip(c["rates"], c["ci"])), key
        assert 0 <= c["area"] <= fr[-1] - fr[0] and c["area_ci"][0] <= c["area"] <= c["area_ci"][1], key
        assert c["n_sites"] == bd["n_sites"] and c["label"]
    oracle, mid = bd["methods"]["oracle"], bd["methods"][f"cut_raster_f{n_freq // 2}"]
    assert all(o >= r for o, r in zip(oracle["rates"], mid["rates"]))  # the best window bounds the declared one
    assert all(x <= y for x, y in zip(oracle["rates"], oracle["rates"][1:]))  # more windows never hurt it
    # the full raster: the headline's raster, row for row
    raster = next(mm for mm in m["headline"]["methods"] if mm["key"] == "raster")
    assert bd["target"] == pytest.approx(raster["success_rate"]) == pytest.approx(mid["rates"][-1])
    dqn = next(mm for mm in m["headline"]["methods"] if mm["key"] == "dqn")
    assert bd["methods"]["dqn"]["success_unbudgeted"] == pytest.approx(dqn["success_rate"])
    # the subject: the DQN told its budget, trained on budgets drawn from these, run once per budget
    assert bd["subject"] == "dqn_budget"
    told = json.loads((data / "smoke" / "agent" / "budget" / "dqn-gain-decay" / "manifest.json").read_text())
    assert told["config"]["step_budget_fractions"] == fr
    steps = bd["methods"]["dqn_budget"]["mean_steps_per_budget"]
    assert all(0 < s <= n for s, n in zip(steps, bd["budgets"]))  # the budget ends every episode by its step
    tests = bd["mcnemar"]
    assert len(tests) == (len(keys) + n_freq - 2) * len(fr) and all("oracle" != t["method"] for t in tests)
    assert all(0 <= t["p"] <= t["p_holm"] <= 1 and t["b"] + t["c"] <= bd["n_episodes"] for t in tests)
    assert m["timings"]["budgets_s"] > 0 and bd["info_gain_sensor_model"]["bscans"] > 0
    png = report / "figures" / BUDGET_FIGURE
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (report / "report.md").read_text()
    assert "1b. Success against a step budget" in md and f"figures/{BUDGET_FIGURE}" in md
    assert "What this resolves" in md and "unbudgeted episode" in md
    # the second column: the same episodes judged by the fused belief (the smoke run's judge is the window)
    sj = bd["second_judge"]
    assert sj["judge"] == "fused belief" and bd["judge"] == "last window" and set(sj["methods"]) == set(bd["methods"])
    assert sj["methods"]["oracle"]["rates"] == oracle["rates"]  # the best window is judged by the window
    for key, c in sj["methods"].items():
        assert len(c["rates"]) == len(fr) and all(lo <= r <= hi for r, (lo, hi) in zip(c["rates"], c["ci"])), key
    assert len(sj["mcnemar"]) == len(tests) and "judged by the fused belief instead" in md


def _status(stdout: str) -> dict[str, str]:
    out = {}
    for line in stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[1] in ("ran", "cached"):
            out[parts[0]] = parts[1]
    return out


def test_run_again_is_a_noop_and_force_redoes_a_stage(smoke_pipeline):
    data, _ = smoke_pipeline
    before = (data / "smoke" / "report" / "metrics.json").stat().st_mtime_ns
    r = run_cli("run", "--preset", "smoke", "--data-dir", str(data), "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert set(_status(r.stdout).values()) == {"cached"}, r.stdout
    assert (data / "smoke" / "report" / "metrics.json").stat().st_mtime_ns == before
    # each stage's command is the stage acgpr run ran: every training run of the run is current
    from pipelines.stages.agent_trainings import training_jobs

    r = run_cli("train-agent", "--preset", "smoke", "--data-dir", str(data), "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.count("skipped (current)") == len(training_jobs(preset("smoke"))), r.stdout
    r = run_cli("train-agent", "--preset", "smoke", "--data-dir", str(data), "--no-progress", "--epsilon", "fixed")
    assert r.returncode == 2 and "give --policy too" in r.stderr
    r = run_cli("run", "--preset", "smoke", "--data-dir", str(data), "--no-progress", "--force", "build-roi")
    assert r.returncode == 0, r.stderr[-2000:]
    st = _status(r.stdout)
    assert st["build-roi"] == "ran" and st["generate"] == "cached", r.stdout
    r = run_cli("run", "--preset", "smoke", "--data-dir", str(data), "--no-progress", "--force", "everything")
    assert r.returncode == 2 and "unknown stage 'everything'" in r.stderr


def test_evaluate_errors(smoke_pipeline, tmp_path):
    data, _ = smoke_pipeline
    # a half-finished run: only the dataset
    half = tmp_path / "half"
    (half / "scenes").mkdir(parents=True)
    for p in (data / "smoke" / "scenes").iterdir():
        (half / "scenes" / p.name).symlink_to(p)
    r = run_cli("evaluate", "--preset", "smoke", "--data-dir", str(tmp_path), "--run", "half")
    assert r.returncode == 2 and "stage 'build-roi' has not been run" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    # a report directory that cannot be written (a file stands where a directory must be)
    blocker = tmp_path / "blocker"
    blocker.write_text("not a directory")
    r = run_cli("evaluate", "--preset", "smoke", "--data-dir", str(data), "--report-dir", str(blocker / "report"))
    assert r.returncode == 2 and "cannot be written" in r.stderr, r.stderr
    assert blocker.read_text() == "not a directory"
    r = run_cli("evaluate", "--preset", "smoke", "--data-dir", str(tmp_path), "--run", "absent")
    assert r.returncode == 2 and "no such run directory" in r.stderr


def test_wilson_interval_known_values():
    import math

    from pipelines.agents.evaluate import wilson_interval

    def by_roots(w, n, z=1.96):
        # the interval's ends solve (w/n - p)^2 = z^2 p (1 - p) / n, a quadratic in p
        ph = w / n
        a, b, c = 1 + z * z / n, -(2 * ph + z * z / n), ph * ph
        d = math.sqrt(b * b - 4 * a * c)
        return ((-b - d) / (2 * a), (-b + d) / (2 * a))

    for w, n in ((19, 100), (1, 20), (50, 50), (3, 7)):
        lo, hi = wilson_interval(w, n)
        ref = by_roots(w, n)
        assert lo == pytest.approx(max(0.0, ref[0]), abs=1e-12) and hi == pytest.approx(min(1.0, ref[1]), abs=1e-12)
    lo, hi = wilson_interval(19, 100)
    assert (round(lo, 3), round(hi, 3)) == (0.125, 0.278)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert wilson_interval(0, 0) is None
