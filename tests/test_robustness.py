"""Small robustness faults of issue #15: config wording, numbers in configs, npz files left open,
and the physics entry points' own range checks."""

from __future__ import annotations

import gc
import math
import warnings

import numpy as np
import pytest

from pipelines.artefacts import ArtefactError, load_npz
from pipelines.config import ConfigError, apply_overrides, load_overrides, parse_sets, preset, resolve_config
from pipelines.physics import fractal, peplinski
from pipelines.physics.model import ModelError


def config_error(sets: list[str]) -> str:
    with pytest.raises(ConfigError) as info:
        apply_overrides(preset("quick"), parse_sets(sets))
    return str(info.value)


@pytest.mark.parametrize("item, expected", [
    ("generate.n_traces=abc", "generate.n_traces: expected an integer, got 'abc'"),
    ("n_traces=2.5", "n_traces: expected an integer, got '2.5'"),
    ("generate.n_traces=1e400", "generate.n_traces: expected an integer, got '1e400'"),
    ("agent.threads=inf", "agent.threads: expected an integer, got 'inf'"),
    ("roi.alphas=1,nan", "roi.alphas: expected a finite number, got 'nan'"),
    ("generate.time_window=-inf", "generate.time_window: expected a finite number, got '-inf'"),
    ("classifier.augment=maybe", "classifier.augment: expected true or false, got 'maybe'"),
    ("generate.frequencies=1e8,2e8", "generate.frequencies: expected 3 values, got 2"),
    ("survey.speeds=-1", "survey.speeds: survey speeds must be positive"),
])
def test_set_errors_name_their_key_once(item, expected):
    msg = config_error([item])
    assert msg.startswith(expected), msg
    key = item.partition("=")[0]
    assert msg.count(key + ":") == 1 and "a int" not in msg and "a float" not in msg, msg


def test_integers_keep_their_precision_and_accept_exponents():
    cfg = apply_overrides(preset("quick"), {"agent.seed": 2**62 + 1, "generate.n_traces": "1e2"})
    assert cfg.agent.seed == 2**62 + 1 and cfg.generate.n_traces == 100
    cfg = apply_overrides(preset("quick"), parse_sets(["agent.seed=12345678901234567891"]))
    assert cfg.agent.seed == 12345678901234567891


@pytest.mark.parametrize("value, words", [
    ("[1, 2]", "generate.store_dtype: expected a string, got [1, 2]"),
    ("{a = 1}", "generate.n_traces: expected an integer, got {'a': 1}"),
    ("true", "generate.n_traces: expected an integer, got True"),
    ("1" + "0" * 400, "generate.time_window: expected a finite number"),
    ("2024-01-01", "generate.time_window: expected a finite number"),
    ("3", "classifier.augment: expected true or false, got 3"),
])
def test_config_file_values_are_type_checked_naming_the_file(tmp_path, value, words):
    key = words.split(":")[0]
    section, _, name = key.partition(".")
    p = tmp_path / "c.toml"
    p.write_text(f"[{section}]\n{name} = {value}\n")
    with pytest.raises(ConfigError) as info:
        load_overrides(p)
    msg = str(info.value)
    assert msg.startswith(words) and msg.endswith(f" (in {p})"), msg


def test_unreadable_config_files_are_config_errors(tmp_path):
    (tmp_path / "bin.toml").write_bytes(b"[generate]\nn_traces = \xff\xfe\n")
    with pytest.raises(ConfigError, match=r"bin\.toml: not a UTF-8 text file"):
        load_overrides(tmp_path / "bin.toml")
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(ConfigError, match=r"dir\.toml: is a directory"):
        resolve_config("quick", [tmp_path / "dir.toml"])
    with pytest.raises(ConfigError, match="no such config file"):
        load_overrides(tmp_path / "absent.toml")


def test_embedded_algorithm_configs_are_set_by_path_and_validated_where_declared(tmp_path):
    cfg = apply_overrides(preset("quick"), parse_sets(["agent.dqn.epsilon.end=0.1", "agent.dqn.n_step=2",
                                                       "agent.qlearning.learning_rate=0.3"]))
    assert (cfg.agent.dqn.epsilon.end, cfg.agent.dqn.n_step, cfg.agent.qlearning.learning_rate) == (0.1, 2, 0.3)
    assert cfg.agent.qlearning.epsilon == preset("quick").agent.qlearning.epsilon  # one field, one place
    p = tmp_path / "agent.toml"
    p.write_text("[agent]\ntotal_steps = 500\n[agent.dqn]\nbatch_size = 16\n[agent.dqn.epsilon]\nkind = 'linear'\n")
    cfg = resolve_config("quick", [p])
    assert (cfg.agent.total_steps, cfg.agent.dqn.batch_size, cfg.agent.dqn.epsilon.kind) == (500, 16, "linear")
    for item, words in (("agent.dqn.epsilon.kind=sometimes", "EpsilonSchedule.kind = 'sometimes': choose one of"),
                        ("agent.dqn.gamma=1.5", "DQNConfig.gamma = 1.5: must be in [0, 1]"),
                        ("agent.dqn=paper", "'agent.dqn' is a table of fields"),
                        ("agent.seed.x=1", "is a value, not a table"),
                        ("agent.dqn.seed=4", "set by the stage from agent.seed"),
                        ("agent.learning_rate=0.1", "did you mean agent.dqn.learning_rate?"),
                        ("agent.epsilon_end=0.1", "moved to agent.dqn.epsilon.end and agent.qlearning.epsilon.end")):
        msg = config_error([item])
        assert words in msg and msg.count(item.partition("=")[0]) >= 1, (item, msg)
    p.write_text("[agent.dqn.epsilon]\nend = 7\n")
    with pytest.raises(ConfigError, match="must be in"):
        resolve_config("quick", [p])


def _leaks(fn) -> list[str]:
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        try:
            fn()
        except (ArtefactError, ConfigError):
            pass
        gc.collect()
    return [str(w.message) for w in seen if issubclass(w.category, ResourceWarning)]


def test_a_corrupt_npz_is_closed_on_every_error_path(tmp_path):
    from pipelines.readers.bscan import load_bscan

    good = tmp_path / "good.npz"
    np.savez(good, traces=np.zeros((3, 8), np.float32), dt=np.float64(1e-9))
    data = good.read_bytes()
    truncated = tmp_path / "cut.npz"
    truncated.write_bytes(data[:-40])
    npy = tmp_path / "array.npz"  # a single .npy saved under an .npz name
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(4))
    for p in (truncated, npy):
        with pytest.raises(ArtefactError, match="not a readable .npz file"):
            load_npz(p)
        assert _leaks(lambda: load_npz(p)) == []
        assert _leaks(lambda: load_bscan(p)) == []
    assert load_npz(good, required=("traces",))["traces"].shape == (3, 8)


def test_physics_entry_points_check_their_ranges():
    with pytest.raises(ModelError, match=r"sand_density must lie in \(0, 30\] g/cm3"):
        peplinski.peplinski_at(0.5, 0.5, 2.0, 1e308, 0.1)  # was OverflowError (34) in the mixing law
    with pytest.raises(ModelError, match=r"bulk_density must lie in \(0, 30\]"):
        peplinski.peplinski_materials("s", 0.5, 0.5, 40.0, 50.0, 0.01, 0.2, 4)
    with pytest.raises(ModelError, match=r"number of materials n must be an integer in \[1, 10,000\]"):
        peplinski.water_fraction_bins(0.01, 0.2, 10**9)
    with pytest.raises(ModelError, match="number of materials"):
        peplinski.water_fraction_bins(0.01, 0.2, math.inf)
    with pytest.raises(ModelError, match=r"field of 100,000 x 100,000 cells is too large"):
        fractal.fractal_field((100_000, 100_000), 1.5, (1.0, 1.0), 1)  # was numpy's ValueError
    with pytest.raises(ModelError, match=r"dimension must lie in \[0, 10\]"):
        fractal.fractal_field((8, 8), 11.0, (1.0, 1.0), 1)
    with pytest.raises(ModelError, match=r"weighting 1 must lie in \[0, 1e\+06\]"):
        fractal.fractal_field((8, 8), 1.5, (1.0, 1e9), 1)
    with pytest.raises(ModelError, match="seed must be an integer >= 0"):
        fractal.fractal_field((8, 8), 1.5, (1.0, 1.0), -1)
    with pytest.raises(ModelError, match="number of bins"):
        fractal.bin_field(np.zeros(4), math.inf)
    with pytest.raises(ModelError, match=r"length_cells must be an integer in \[2, "):
        fractal.fractal_surface(2**40, 1.5, 1.0, 1)
    assert fractal.fractal_field((8, 6), 10.0, (1e6, 0.0), 2**64 - 1).shape == (8, 6)
