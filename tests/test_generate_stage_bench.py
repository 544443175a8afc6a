"""benchmarks/generate_stage.py: the generate stage of the working tree against a git revision's,
command line to command line. Its paper-world overrides must give the quick scale's paper world
exactly (the dataclass defaults), and a run must time both sides on the same shard."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "generate_stage.py"


def _script_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("generate_stage", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_paper_world_overrides_give_the_dataclass_defaults(tmp_path):
    """The quick preset with the script's TOML is the paper world at the quick scale: every
    generate field the dataclass default, the dataset's config hash that of GenerateConfig()."""
    from pipelines.config import GenerateConfig, resolve_config
    from pipelines.stages.generate import config_hash

    toml = tmp_path / "paper.toml"
    toml.write_text(_script_module().paper_world_toml())
    gcfg = resolve_config("quick", [toml]).generate
    assert gcfg == GenerateConfig()
    assert config_hash(gcfg) == config_hash(GenerateConfig()) != config_hash(resolve_config("quick").generate)
    assert _script_module().shard_count([toml]) == 19  # 300 scenes in shards of 16


def test_a_run_against_head_times_both_sides_to_the_same_bytes():
    if subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    out = subprocess.run([sys.executable, str(SCRIPT), "--against", "HEAD", "--shards", "1", "--start", "19",
                          "--rounds", "1"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines() if line.strip().startswith("0 ")]
    assert sorted(r[2] for r in rows) == ["base", "here"] and all(float(r[3]) > 0 for r in rows), out.stdout
    assert "here is" in out.stdout and "none (the same bytes)" in out.stdout
    worktrees = subprocess.run(["git", "-C", str(ROOT), "worktree", "list"], capture_output=True, text=True).stdout
    assert "acgpr-stage-" not in worktrees  # the temporary checkout is gone


def test_bad_arguments_get_one_error_line():
    for args in (["--against", "HEAD", "--rounds", "0"], ["--against", "HEAD", "--shards", "2", "--start", "19"]):
        out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, cwd=ROOT)
        assert out.returncode != 0 and "error:" in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_kernels_script_takes_the_same_paper_world():
    """benchmarks/kernels.py --world paper times the scenes generate_stage.py's paper world makes
    (GenerateConfig()'s: 32 traces, the paper's materials); its own world is the preset's."""
    import importlib.util

    from pipelines.config import GenerateConfig, resolve_config

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        spec = importlib.util.spec_from_file_location("kernels", ROOT / "benchmarks" / "kernels.py")
        kernels = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(kernels)
        assert kernels.generate_config("quick", "paper") == GenerateConfig()
        assert kernels.generate_config("quick") == resolve_config("quick").generate
        with pytest.raises(SystemExit, match="--world paper"):
            kernels.generate_config("smoke", "paper")
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
