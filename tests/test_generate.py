"""The ``acgpr generate`` stage: resampling, shards, resume, corruption, sharded runs, errors, show.

Corrupt or truncated shards: ``acgpr generate`` names them on stderr and simulates them
again (the data are a pure function of the config, so the redone shard has the recorded
hash again); readers (``load_shard``, ``acgpr show``) refuse them with an error naming the file.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli import run_cli, run_script
from conftest import smoke_dataset

from pipelines.artefacts import ArtefactError, sha256_of
from pipelines.config import ConfigError, preset
from pipelines.generate import resample, shards
from pipelines.stages import generate as stage
from pipelines.generate.resample import resample_traces, stored_times


def shard_hashes(scenes_dir: Path) -> dict[str, str]:
    return json.loads((scenes_dir / "manifest.json").read_text())["checksums"]["shards"]


def counts(scenes_dir: Path) -> dict:
    return json.loads((scenes_dir / "manifest.json").read_text())["counts"]


def generate_args(data_dir: Path, run: str, *extra: str) -> list[str]:
    return ["generate", "--preset", "smoke", "--run", run, "--data-dir", str(data_dir), "--no-progress", *extra]


@pytest.fixture(scope="module")
def reference() -> Path:
    """An uninterrupted smoke run (the session's, made by ``acgpr generate``; read-only): the
    dataset every other run must reproduce."""
    scenes_dir = smoke_dataset() / "scenes"
    for name in ("manifest.json", "scenes.csv", "card.md", "examples.png", "shards.json"):
        assert (scenes_dir / name).is_file(), name
    return scenes_dir


# --- resampling -----------------------------------------------------------------------------

def test_resample_keeps_a_sine_below_nyquist_and_suppresses_one_above():
    dt = 1e-12
    t = np.arange(10001) * dt                       # 10 ns at 1 ps
    n, window = 101, 10e-9                          # 100 ps: Nyquist 5 GHz
    t_new = stored_times(window, n)
    low = np.sin(2 * np.pi * 2e9 * t)
    high = np.sin(2 * np.pi * 7e9 * t)              # would alias to 3 GHz at full amplitude
    traces = np.stack([low, high])[:, None, :]      # (2, 1, samples): any leading shape
    out = resample_traces(traces, dt, n, window)
    assert out.shape == (2, 1, n) and out.dtype == np.float32
    inner = slice(10, -10)                          # away from the filter's end effects
    assert np.max(np.abs(out[0, 0, inner] - np.sin(2 * np.pi * 2e9 * t_new[inner]))) < 0.02
    assert np.sqrt(np.mean(out[1, 0, inner] ** 2)) < 0.01
    naive = high[np.round(t_new / dt).astype(int)]  # plain decimation does alias
    assert np.sqrt(np.mean(naive[inner] ** 2)) > 0.5


def test_resample_axis_and_times_past_the_record():
    dt = 2e-12
    x = np.cos(2 * np.pi * 1e9 * np.arange(2000) * dt)  # 4 ns recorded
    out = resample_traces(np.stack([x, x]).T, dt, 80, 8e-9, axis=0)
    assert out.shape == (80, 2)
    assert np.all(out[stored_times(8e-9, 80) > 4.01e-9] == 0)
    assert resample.stored_dt(8e-9, 80) == pytest.approx(1e-10)


def test_stored_axis_is_the_ground_truths_axis():
    from pipelines.scenes import sample_times

    cfg = preset("smoke").generate
    np.testing.assert_allclose(stored_times(cfg.time_window, cfg.n_samples), sample_times(cfg), rtol=1e-12)


# --- shard files ----------------------------------------------------------------------------

def test_shard_files_are_deterministic_atomic_and_loadable_without_pickles(tmp_path):
    arrays = {"traces": np.ones((1, 1, 2, 3), np.float16), "material": np.array(["metal"], dtype="<U5")}
    a = shards.write_npz(tmp_path / "a.npz", arrays)
    time.sleep(1.1)
    b = shards.write_npz(tmp_path / "b.npz", dict(reversed(list(arrays.items()))))
    assert sha256_of(a) == sha256_of(b)
    with np.load(a, allow_pickle=False) as z:
        assert z["material"][0] == "metal"
    assert not list(tmp_path.glob(".*.part"))
    with pytest.raises(ValueError):
        shards.write_npz(tmp_path / "c.npz", {"x": np.array([object()])})
    assert not (tmp_path / "c.npz").exists() and not list(tmp_path.glob(".*.part"))


def test_shard_selection_and_ranges():
    assert shards.shard_ranges(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert shards.select_shards(5, (1, 2)) + shards.select_shards(5, (2, 2)) == [0, 2, 4, 1, 3]
    assert shards.parse_shard("2/3") == (2, 3)
    for bad in ("0/2", "3/2", "x", "1/"):
        with pytest.raises(ConfigError):
            shards.parse_shard(bad)


def test_reference_dataset_layout(reference):
    cfg = preset("smoke").generate
    m = json.loads((reference / "manifest.json").read_text())
    n = cfg.scenes_per_material * len(cfg.materials)
    assert m["counts"]["scenes"] == n and m["counts"]["bscans"] == n * len(cfg.frequencies)
    assert m["counts"]["per_material"] == {k: cfg.scenes_per_material for k in sorted(cfg.materials)}
    assert len(m["cost"]["per_scene"]) == n and m["cost"]["paper_estimate"]["gpu_hours"] > 0
    assert m["config_hash"] == stage.config_hash(cfg) and m["versions"]["numpy"]
    data = shards.load_shard(reference / "shard-00000.npz")
    assert data["traces"].shape == (cfg.shard_size, len(cfg.frequencies), cfg.n_traces, cfg.n_samples)
    assert data["traces"].dtype == np.dtype(cfg.store_dtype)
    assert data["material"].dtype.kind == "U" and data["dt_native"].shape == (cfg.shard_size, 3)
    assert any(k.startswith("truth_") for k in data)
    assert all(np.all(np.isfinite(data[k].astype(float))) for k in data if k.startswith("truth_"))
    assert np.abs(data["traces"]).max() > 0
    rows = (reference / "scenes.csv").read_text().splitlines()
    assert len(rows) == n + 1 and "split" in rows[0] and "material" in rows[0]
    assert (reference / "examples.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- resume, corruption, sharded runs ---------------------------------------------------------

def test_interrupted_run_resumes_to_the_same_dataset(reference, tmp_path):
    proc = subprocess.Popen(["acgpr", *generate_args(tmp_path, "r")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    scenes_dir = tmp_path / "r" / "scenes"
    deadline = time.time() + 120
    try:
        while time.time() < deadline and proc.poll() is None:
            index = shards.read_index(scenes_dir) if (scenes_dir / "shards.json").exists() else None
            if index and index["shards"]:
                break
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    index = shards.read_index(scenes_dir)
    assert 1 <= len(index["shards"]) < index["n_shards"], "the run was not interrupted mid-way"
    assert not (scenes_dir / "manifest.json").exists()
    last = shards.shard_name(index["n_shards"] - 1)
    # what a kill mid-write leaves: a temporary file, and (worse) a shard file never recorded
    (scenes_dir / f".{last}.abc123.part").write_bytes(b"PK\x03\x04 half a shard")
    (scenes_dir / last).write_bytes(b"PK\x03\x04 not a complete shard")
    r = run_cli(*generate_args(tmp_path, "r"))
    assert r.returncode == 0, r.stderr
    assert "resuming" in r.stderr and last in r.stderr
    assert shard_hashes(scenes_dir) == shard_hashes(reference)
    assert counts(scenes_dir) == counts(reference)
    assert not list(scenes_dir.glob(".*.part"))
    assert shards.verify_shards(scenes_dir) == []


def test_corrupt_shards_are_named_and_redone(reference, tmp_path):
    scenes_dir = tmp_path / "c" / "scenes"
    shutil.copytree(reference, scenes_dir)
    r = run_cli(*generate_args(tmp_path, "c"))
    assert r.returncode == 0 and "nothing to do" in r.stderr, r.stderr
    victim = scenes_dir / "shard-00001.npz"
    size = victim.stat().st_size
    with open(victim, "r+b") as fh:
        fh.truncate(size // 2)
    with pytest.raises(ArtefactError, match="shard-00001.npz.*truncated"):
        shards.load_shard(victim)
    assert shards.verify_shards(scenes_dir)[0][0] == "shard-00001.npz"
    r = run_cli("show", str(scenes_dir), "--index", str(preset("smoke").generate.shard_size),
                "--out", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "shard-00001.npz" in r.stderr and "Traceback" not in r.stderr
    r = run_cli(*generate_args(tmp_path, "c"))
    assert r.returncode == 0, r.stderr
    assert "shard-00001.npz: truncated" in r.stderr and "simulating it again" in r.stderr
    assert shard_hashes(scenes_dir) == shard_hashes(reference)
    # same size, one byte flipped: the hash catches it
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    assert shards.verify_shards(scenes_dir) == [("shard-00001.npz", shards.shard_problem(
        scenes_dir, "shard-00001.npz", shards.read_index(scenes_dir)["shards"]["shard-00001.npz"]))]
    assert "corrupt" in shards.verify_shards(scenes_dir)[0][1]


def test_shard_jobs_into_one_run_dir_make_the_same_dataset(reference, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    jobs = [subprocess.Popen(["acgpr", *generate_args(tmp_path, "s", "--shard", k)], env=env, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE) for k in ("1/2", "2/2")]
    outs = [j.communicate(timeout=180) for j in jobs]
    assert all(j.returncode == 0 for j in jobs), outs
    scenes_dir = tmp_path / "s" / "scenes"
    assert shard_hashes(scenes_dir) == shard_hashes(reference)
    assert counts(scenes_dir) == counts(reference)


def test_one_shard_job_alone_leaves_the_dataset_incomplete(reference, tmp_path):
    scenes_dir = tmp_path / "h" / "scenes"
    shutil.copytree(reference, scenes_dir)
    index = shards.read_index(scenes_dir)
    for name in [n for n in index["shards"] if int(n[6:11]) % 2 == 1]:  # drop job 2/2's shards
        (scenes_dir / name).unlink()
    r = run_cli(*generate_args(tmp_path, "h", "--shard", "1/2"))
    assert r.returncode == 0, r.stderr
    assert "still to do: shard-00001.npz" in r.stderr
    assert not (scenes_dir / "manifest.json").exists()


# --- errors -----------------------------------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["--preset", "nope"], "unknown preset 'nope'"),
    (["--set", "generate.no_such_field=1"], "unknown field 'no_such_field'"),
    (["--set", "generate.depth=0.1,50"], "depth"),
    (["--set", "generate.diameter=-0.1,0.2"], "diameter"),
    (["--set", "generate.store_dtype=int8"], "generate.store_dtype must be one of float16, float32 (got 'int8')"),
    (["--set", "generate.n_traces=0"], "generate.n_traces must be at least 1 (got 0)"),
    # the other sections' checks run where they are declared, at --set time, for every command
    (["--set", "walls.split=0.5,0.2,0.2"], "walls.split: must be three fractions >= 0 that sum to 1"),
    (["--set", "detector.crop_width=100"], "detector.crop_width must be a multiple of 32, at least 64 (got 100)"),
    (["--set", "detector.real_fractions=0.5,1"], "detector.real_fractions must lie in (0, 1) (got 1.0)"),
    (["--set", "roi.alphas=0"], "roi.alphas: entropy orders must be > 0 (got 0.0)"),
    (["--shard", "3/2"], "--shard"),
    (["--executor", "slurm"], "unknown executor"),
])
def test_config_errors_are_one_line_with_exit_code_2(tmp_path, args, message):
    r = run_cli("generate", "--run", "e", "--data-dir", str(tmp_path), "--no-progress",
                *(["--preset", "smoke"] if "--preset" not in args else []), *args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.stderr
    assert not list(tmp_path.rglob("shard-*.npz"))


def test_toml_overrides_are_checked_like_set(tmp_path):
    toml = tmp_path / "over.toml"
    toml.write_text("[generate]\nseed = 3\nno_such = 1\n")
    r = run_cli(*generate_args(tmp_path, "t", "--config", str(toml)))
    assert r.returncode == 2 and r.stderr.startswith("error: unknown field 'no_such'"), r.stderr


def test_unwritable_output_directory(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    r = run_cli(*generate_args(blocker / "sub", "e"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "a_file" in lines[0], r.stderr


def test_another_config_in_the_run_dir_is_refused(reference, tmp_path):
    scenes_dir = tmp_path / "o" / "scenes"
    shutil.copytree(reference, scenes_dir)
    r = run_cli(*generate_args(tmp_path, "o", "--set", "generate.seed=7"))
    assert r.returncode == 2 and "another config" in r.stderr and "--force" in r.stderr
    assert shard_hashes(scenes_dir) == shard_hashes(reference)


def test_full_disk_keeps_complete_shards(reference, tmp_path, monkeypatch):
    """ENOSPC while a shard is written: a one-line error naming it, exit 2, the temporary file
    removed, every shard already complete intact, and a later run completes the dataset."""
    import typer
    from typer.testing import CliRunner

    from acgpr_cli.generate import generate

    app = typer.Typer()  # the command in process (a one-command app), so fsync can be patched
    app.command()(generate)

    scenes_dir = tmp_path / "d" / "scenes"
    shutil.copytree(reference, scenes_dir)
    (scenes_dir / "shard-00001.npz").unlink()       # one shard to write again

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(shards.os, "fsync", full)   # fails after the data went to the temp file
    r = CliRunner().invoke(app, generate_args(tmp_path, "d")[1:])
    monkeypatch.undo()
    assert r.exit_code == 2, r.output
    assert "shard-00001.npz" in r.output and "disk is full" in r.output and "Traceback" not in r.output
    assert not list(scenes_dir.glob(".*.part"))
    assert [n for n, _ in shards.verify_shards(scenes_dir)] == ["shard-00001.npz"]
    assert not (scenes_dir / "manifest.json").exists()
    for name in ("shard-00000.npz", "shard-00002.npz"):
        assert sha256_of(scenes_dir / name) == shard_hashes(reference)[name]
        shards.load_shard(scenes_dir / name)
    summary = stage.run_generate(preset("smoke"), tmp_path / "d", progress=False)
    assert summary.complete and summary.computed == [1]
    assert shard_hashes(scenes_dir) == shard_hashes(reference)


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="checks the error without a GPU")
def test_cuda_without_a_gpu_is_a_clear_error(tmp_path):
    r = run_cli(*generate_args(tmp_path, "g", "--device", "cuda"))
    assert r.returncode == 2 and r.stderr.startswith("error: ") and "CUDA" in r.stderr, r.stderr


def test_ray_missing_names_the_extra(monkeypatch):
    from pipelines.generate import executors

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match=r'pip install "acgpr\[ray\]"'):
        list(executors.run_tasks(len, [[1]], executor="ray"))


# --- show -------------------------------------------------------------------------------------

def test_show_writes_a_png(reference, tmp_path):
    out = tmp_path / "scene.png"
    r = run_cli("show", str(reference), "--index", "5", "--freq", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    r = run_cli("show", str(reference / "shard-00000.npz"), "--index", "1", "--out", str(tmp_path / "b.png"))
    assert r.returncode == 0 and (tmp_path / "b.png").is_file(), r.stderr
    r = run_cli("show", str(reference / "shard-00000.npz"), "--index", "999", "--out", str(tmp_path / "c.png"))
    assert r.returncode == 2 and "not in this shard" in r.stderr


# --- executors --------------------------------------------------------------------------------

def test_local_pool_with_two_workers_makes_the_same_dataset(reference, tmp_path):
    r = run_cli(*generate_args(tmp_path, "w", "--workers", "2"))
    assert r.returncode == 0, r.stderr
    assert shard_hashes(tmp_path / "w" / "scenes") == shard_hashes(reference)


@pytest.mark.slow
def test_ray_executor_makes_the_same_dataset(reference, tmp_path):
    pytest.importorskip("ray")
    r = run_script(*generate_args(tmp_path, "y", "--executor", "ray", "--workers", "2"))
    assert r.returncode == 0, r.stderr
    assert shard_hashes(tmp_path / "y" / "scenes") == shard_hashes(reference)


def test_coerce_types_and_errors():
    from pipelines.config import ConfigError, GenerateConfig, apply_overrides, preset
    from pipelines.config.overrides import _coerce

    assert _coerce("yes", True, "k") is True and _coerce("0", True, "k") is False
    assert _coerce("3", 1, "k") == 3 and _coerce(4.0, 1, "k") == 4 and _coerce("2.5e-9", 1.0, "k") == 2.5e-9
    assert _coerce("1, 2,3", (0,), "k") == (1, 2, 3) and _coerce("(a, b)", ("",), "k") == ("a", "b")
    for value, template, needle in (("3.5", 1, "expected an integer"), ("x", 1.0, "k"), ("maybe", True, "true or false"),
                                    ("inf", 1.0, "k"), ("1,2,3", (0.0, 0.0), "expected 2 values")):
        with pytest.raises(ConfigError, match=needle) as err:
            _coerce(value, template, "k", fixed_length=isinstance(template, tuple))
        assert str(err.value).count("k:") <= 1
    cfg = apply_overrides(preset("smoke"), {"generate.n_traces": "16", "roi.alphas": "0.5,1"})
    assert cfg.generate.n_traces == 16 and cfg.roi.alphas == (0.5, 1.0)
    assert isinstance(cfg.generate, GenerateConfig)
