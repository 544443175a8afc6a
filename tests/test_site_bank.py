"""Site banks (pipelines/stages/site_bank.py): ``gymnasium.make("acgpr/Survey-v0")`` on the bank
the package ships, with no run directory; ``acgpr make-site-bank`` packing a run; bad banks
refused naming the file; the shipped bank's card and size."""

import json
import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pipelines
from cli import run_cli
from conftest import copy_smoke_run
from pipelines.artefacts import ArtefactError
from pipelines.stages.site_bank import BANK_FILES, BANK_JSON, builtin_bank_path, load_site_bank
from pipelines.vocabulary import ENV_ID

ROOT = Path(pipelines.__file__).resolve().parents[1]
#: what "a few MB" means for the shipped bank: all its files together, and any one of them
MAX_BANK_BYTES = 5_000_000
MAX_FILE_BYTES = 3_000_000
ONE_POINT_ROI = ("--set", "roi.alphas=1", "--set", "roi.smooth_samples=31", "--set", "roi.smooth_traces=9",
                 "--set", "roi.gains=power:2", "--set", "roi.refine=none")


def _acgpr(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The console script's entry point (``acgpr_cli.main:app``) in a new interpreter, on this tree."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", "import sys; from acgpr_cli.main import app; sys.exit(app())", *args],
                          capture_output=True, text=True, timeout=600, cwd=cwd, env=env)


# --- the shipped bank ------------------------------------------------------------------------

def test_gym_make_on_the_builtin_bank_passes_gymnasiums_check_env():
    env = gym.make(ENV_ID)
    check_env(env.unwrapped)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert all(s.split == "train" for s in env.unwrapped.sites)
    test = gym.make(ENV_ID, split="test", config={"max_steps": 7})
    assert test.unwrapped.config.max_steps == 7 and all(s.split in ("test", "val") for s in test.unwrapped.sites)
    # the bank's [survey] section: the stage's relative actions, not SurveyConfig's defaults
    assert test.unwrapped.config.relative_actions is load_site_bank().survey.relative_actions


def test_sb3_check_env_and_dqn_trains_on_the_builtin_bank():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(ENV_ID, config={"max_steps": 20})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "bscan looks like an image but is float32": it is meant so
        sb3_check_env(env.unwrapped)
    model = DQN("MultiInputPolicy", env, buffer_size=500, learning_starts=50, batch_size=16, train_freq=4,
                target_update_interval=100, seed=0, device="cpu", policy_kwargs={"net_arch": [32]})
    model.learn(total_timesteps=300)
    assert model.num_timesteps >= 300
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(int(action))


def test_gym_make_works_from_an_empty_directory_without_data(tmp_path):
    code = ("import gymnasium as gym, pipelines; env = gym.make('acgpr/Survey-v0'); obs, info = env.reset(seed=0); "
            "print(len(env.unwrapped.sites), obs['bscan'].shape)")
    env = {k: v for k, v in os.environ.items() if not k.startswith("ACGPR_")}
    env["PYTHONPATH"] = str(ROOT)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[0]) >= 1
    assert list(tmp_path.iterdir()) == []  # it wrote nothing there


def test_the_shipped_card_names_its_world_and_how_to_remake_it():
    bank = builtin_bank_path()
    facts = json.loads((bank / BANK_JSON).read_text())
    card = (bank / "card.md").read_text()
    h = facts["source"]["dataset_config_hash"]
    assert re.fullmatch(r"[0-9a-f]{64}", h) and h in card
    assert "acgpr make-site-bank" in facts["made_by"]["command"] and facts["made_by"]["command"] in card
    assert "## Remake" in card and f"acgpr run --preset {facts['source']['preset']}" in card


def test_the_shipped_bank_is_a_few_mb_and_in_the_wheel():
    bank = builtin_bank_path()
    sizes = {p.name: p.stat().st_size for p in bank.iterdir() if p.is_file()}
    assert set(BANK_FILES) | {BANK_JSON} <= set(sizes)
    assert sum(sizes.values()) <= MAX_BANK_BYTES, sizes
    assert max(sizes.values()) <= MAX_FILE_BYTES, sizes
    tomllib = pytest.importorskip("tomllib")
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["pipelines.survey"]
    for name in sizes:
        assert any(Path(name).match(Path(g).name) for g in globs if g.startswith("bank/")), name


def test_the_shipped_bank_is_of_its_presets_current_world():
    """Fails when the world the shipped bank was simulated in has changed: remake the bank (its card says how)."""
    from pipelines.config import resolve_config
    from pipelines.stages.generate import config_hash

    bank = load_site_bank()
    preset = bank.facts["source"]["preset"]
    now = config_hash(resolve_config(preset, [], []).generate)
    assert bank.config_hash == now, f"the {preset} world changed since the shipped bank was made; {bank.remake_hint}"


def test_a_requested_world_hash_is_checked():
    bank = load_site_bank()
    gym.make(ENV_ID, config_hash=bank.config_hash[:12])  # its own world: fine
    with pytest.raises(ArtefactError, match="requested 00000000.*remake the bank"):
        gym.make(ENV_ID, config_hash="0" * 12)
    with pytest.warns(UserWarning, match="requested 00000000"):
        gym.make(ENV_ID, bank="builtin", config_hash="0" * 12)


# --- making a bank from a run ----------------------------------------------------------------

@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """A smoke run with generate, build-roi and train-classifier done (no agents): DATA/s."""
    data = copy_smoke_run(tmp_path_factory.mktemp("bank"))
    r = run_cli("build-roi", "--preset", "smoke", "--run", "s", "--data-dir", str(data), "--no-progress", *ONE_POINT_ROI)
    assert r.returncode == 0, r.stderr
    r = run_cli("train-classifier", "--preset", "smoke", "--run", "s", "--data-dir", str(data), "--no-progress",
               "--set", "classifier.epochs=2", "--set", "classifier.learning_curve=")
    assert r.returncode == 0, r.stderr
    return data


@pytest.fixture(scope="module")
def made_bank(trained_run) -> Path:
    out = trained_run / "bank"
    r = _acgpr("make-site-bank", "--run", "s", "--data-dir", str(trained_run), "--out", str(out), "--scenes", "4")
    assert r.returncode == 0, r.stderr
    assert "site bank:" in r.stdout and "train: 4 scenes" in r.stdout and "of the val split" in r.stdout
    return out


def test_make_site_bank_packs_the_run(made_bank, trained_run):
    facts = json.loads((made_bank / BANK_JSON).read_text())
    manifest = json.loads((trained_run / "s" / "scenes" / "manifest.json").read_text())
    assert facts["source"]["dataset_config_hash"] == manifest["config_hash"]
    assert facts["splits"]["train"]["scenes"] == 4 and facts["splits"]["test"]["source_split"] == "val"
    assert sum(facts["splits"]["train"]["material"].values()) == 4
    assert len(facts["splits"]["train"]["material"]) == 3  # balanced: every material
    assert facts["source"]["survey_from"] == "scenes/manifest.json"  # no agent run to read it from
    assert "--scenes 4" in facts["made_by"]["command"] and facts["made_by"]["command"] in (made_bank / "card.md").read_text()
    with np.load(made_bank / "sites.npz", allow_pickle=False) as z:
        assert all(z[k].dtype == np.float16 for k in z.files if k.startswith("traces_"))


def test_the_banks_perception_is_the_runs(made_bank, trained_run):
    from pipelines.generate.dataset import Dataset
    from pipelines.stages.upstream import load_perception

    bank = load_site_bank(made_bank)
    ours, theirs = bank.perception(), load_perception(trained_run / "s")
    assert ours.crop_spec == theirs.crop_spec and ours.temperature == theirs.temperature
    n = 0
    for rec in Dataset(trained_run / "s").records(split="val"):
        a, b = ours.perceive(rec.bscan, rec.dt), theirs.perceive(rec.bscan, rec.dt)
        assert a.box == b.box and a.r_i == b.r_i and np.array_equal(a.probabilities, b.probabilities)
        n += a.classified
    assert n > 0
    # the bank's sites hold the run's traces: the test sites (every val scene) are the run's, axis for axis
    from pipelines.stages.upstream import make_survey_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_env = make_survey_env(trained_run / "s", "test", perception="untrained")
    bank_env = gym.make(ENV_ID, bank=str(made_bank), split="test", perception="untrained", config={}).unwrapped
    assert [s.scene_id for s in bank_env.sites] == [s.scene_id for s in run_env.sites]
    for x, y in zip(bank_env.sites, run_env.sites):
        assert np.array_equal(x.banks, y.banks) and x.axis_point == y.axis_point and x.material == y.material


def test_make_site_bank_user_errors(trained_run, tmp_path):
    r = run_cli("make-site-bank", "--run", "absent", "--data-dir", str(tmp_path))
    assert r.returncode == 2 and "acgpr generate --run absent" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "stuff").mkdir()
    (tmp_path / "stuff" / "notes.txt").write_text("mine")
    r = run_cli("make-site-bank", "--run", "s", "--data-dir", str(trained_run), "--out", str(tmp_path / "stuff"))
    assert r.returncode == 2 and "holds no site bank" in r.stderr


@pytest.mark.parametrize("damage, match", [
    ("missing:sites.npz", r"sites\.npz: missing from the site bank"),
    ("missing:bank.json", r"bank\.json: missing"),
    ("corrupt:sites.npz", r"sites\.npz: does not match bank\.json"),
    ("corrupt:classifier.npz", r"classifier\.npz: does not match bank\.json"),
    ("unvouched:sites.npz", r"sites\.npz: not a readable \.npz"),
    ("unvouched:classifier.npz", r"classifier\.npz: not a readable \.npz"),
    ("unvouched:roi.json", r"roi\.json: not a readable roi\.json"),
])
def test_bad_bank_files_are_refused_naming_the_file(made_bank, tmp_path, damage, match):
    """A missing file, one changed after the bank was made, and (with bank.json re-vouching for
    the damage) a corrupt npz or JSON: one ArtefactError naming the file and how to remake it."""
    from pipelines.artefacts import save_json, sha256_of

    kind, name = damage.split(":")
    bank = tmp_path / "b"
    shutil.copytree(made_bank, bank)
    if kind == "missing":
        (bank / name).unlink()
    else:
        data = (bank / name).read_bytes()
        (bank / name).write_bytes(data[: len(data) // 2])
        if kind == "unvouched":
            facts = json.loads((bank / BANK_JSON).read_text())
            facts["files"][name]["sha256"] = sha256_of(bank / name)
            save_json(bank / BANK_JSON, facts)
    with pytest.raises(ArtefactError, match=match) as err:
        load_site_bank(bank)
    assert "make-site-bank" in str(err.value)
    with pytest.raises(ArtefactError, match=match):
        gym.make(ENV_ID, bank=str(bank))


def test_a_bank_of_a_two_plane_classifier_keeps_its_planes(trained_run, tmp_path):
    """A classifier whose crops hold shape and amplitude planes, rows stored (the quick preset's):
    the bank's perceptor and observation have its planes, and its percepts are the run's."""
    import torch

    from pipelines.classifier.crops import CropSpec
    from pipelines.classifier.model import MaterialCNN
    from pipelines.generate.dataset import Dataset
    from pipelines.stages.site_bank import make_site_bank
    from pipelines.stages.upstream import load_perception

    run = tmp_path / "two"
    shutil.copytree(trained_run / "s", run)
    meta = json.loads((run / "classifier" / "classifier.json").read_text())
    spec = CropSpec(("shape", "amplitude"), "stored")
    meta["crop"].update(spec.meta())
    meta["model"].update(in_channels=2, input=[2, 64, 64])
    meta["temperature"] = 1.7
    (run / "classifier" / "classifier.json").write_text(json.dumps(meta))
    torch.manual_seed(3)
    torch.save(MaterialCNN(in_channels=2).state_dict(), run / "classifier" / "model.pt")
    make_site_bank(run, tmp_path / "bank", max_scenes=2)
    bank = load_site_bank(tmp_path / "bank")
    ours, theirs = bank.perception(), load_perception(run)
    assert ours.crop_spec == theirs.crop_spec == spec and ours.temperature == 1.7
    for rec in list(Dataset(run).records(split="train"))[:6]:
        a, b = ours.perceive(rec.bscan, rec.dt), theirs.perceive(rec.bscan, rec.dt)
        assert a.box == b.box and np.array_equal(a.probabilities, b.probabilities)
    env = bank.env("train")
    assert env.observation_space["bscan"].shape == (2, 64, 64) and len(env.sites) == 2
