"""Mutation fuzzing of every reader: no input ends in a traceback (issue #15).

The cases (tests/fuzz/cases.py) mutate seed inputs with the seeded mutators of
tests/fuzz/mutate.py and feed them to the readers the CLI uses: gprMax ``.in`` and TOML
model files (``read_model`` and the engine's pre-run checks, never the time loop), ``--set``
lists and TOML config files (``parse_sets`` / ``load_overrides`` / ``apply_overrides``), B-scan
files for ``acgpr detect`` (``pipelines.readers.bscan.load_bscan``: simulate and gprMax .npz,
PNG, JPEG) and, where pipelines.formats exists, field files for ``acgpr convert``
(``read_field_file``: SEG-Y in three sample formats and the field .npz, from its own writers)
and, where pipelines.detector exists, all of these through the detector's reader
(``pipelines.detector.inputs.read_for_detector``). Every exception must be ModelError, ConfigError or ArtefactError with a
one-line message naming its file (or key); a ResourceWarning counts as a failure.

The default run is short (a few hundred cases, seconds); ``-m slow`` runs the long one
(3,000 .in, 1,000 TOML, 1,000 configs, 1,000 B-scans, 1,000 field files, 1,000 detector
inputs) and prints the counts. The seed is
FUZZ_SEED (default 15); ``python scripts/fuzz_report.py`` prints the same counts.
"""

from __future__ import annotations

import os
import tomllib

import pytest

from fuzz import cases, mutate

SEED = int(os.environ.get("FUZZ_SEED", "15"))
SHORT = {"in": 150, "toml": 60, "config": 100, "bscan": 50, "field": 50, "detect": 40}
LONG = {"in": 3000, "toml": 1000, "config": 1000, "bscan": 1000, "field": 1000, "detect": 1000}


def _check(tallies, capsys=None, show=False):
    lines = [t.line() for t in tallies]
    if show and capsys is not None:
        with capsys.disabled():
            print()
            for line in lines:
                print(line)
    failures = [(t.kind, i, o, d) for t in tallies for i, o, d in t.failures]
    assert not failures, "\n".join(lines) + "\n" + "\n".join(
        f"{k} case {i} (seed {SEED}): {o}: {d[:500]}" for k, i, o, d in failures[:20])
    for t in tallies:  # the mutations must reach both outcomes, or they test nothing
        assert t.counts["ok"] > 0 and t.counts["error"] > 0, t.line()


@pytest.mark.parametrize("kind", sorted(SHORT))
def test_short_fuzz_run_has_no_traceback(tmp_path, kind):
    if kind == "field" and not cases.formats_available():
        pytest.skip("pipelines.formats (the field-format readers) is not there")
    if kind == "detect" and not cases.detector_available():
        pytest.skip("pipelines.detector (the detector's input reader) is not there")
    _check(cases.run_all(SEED, {kind: SHORT[kind]}, tmp_path))


@pytest.mark.slow
def test_long_fuzz_run_has_no_traceback(tmp_path, capsys):
    _check(cases.run_all(SEED, LONG, tmp_path), capsys, show=True)


# --------------------------------------------------------------------------- the mutators


def test_mutators_are_pure_and_seeded():
    text = cases.in_seeds()[0][1]
    a = mutate.mutate_text(text, mutate.case_rng(3, "in", 7))
    assert a == mutate.mutate_text(text, mutate.case_rng(3, "in", 7))
    assert a != text
    data = b"\x89PNG\r\n\x1a\n" + bytes(range(200))
    assert mutate.mutate_bytes(data, mutate.case_rng(1, "b", 2)) == mutate.mutate_bytes(data, mutate.case_rng(1, "b", 2))
    others = {mutate.mutate_text(text, mutate.case_rng(3, "in", k)) for k in range(20)}
    assert len(others) > 15


def test_dump_toml_round_trips_documents():
    doc = {"title": "a \"q\" \\ é", "x": 1.5, "n": -3, "nan": float("inf"), "flag": True, "arr": [1, 2.5],
           "table": {"k": "v", "inline": {"a": 1}},
           "material": [{"name": "m", "eps_r": 4.0}, {"name": "n", "debye": [[1.0, 2e-9]]}]}
    assert tomllib.loads(mutate.dump_toml(doc)) == doc
    for k in range(50):
        out = mutate.mutate_document(doc, mutate.case_rng(0, "doc", k))
        text = mutate.dump_toml(out)
        assert isinstance(text, str)
    assert doc["material"][0] == {"name": "m", "eps_r": 4.0}  # the input is not changed


def test_seeds_read_cleanly():
    from pipelines.physics.model_io import parse_gprmax, parse_toml

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, text in cases.in_seeds():
            assert parse_gprmax(text, name).sources, name
        for name, text in cases.toml_seeds():
            assert parse_toml(text, name).receivers, name
    assert len(cases.in_seeds()) >= 5 and len(cases.toml_seeds()) >= 3


def test_a_reader_that_leaves_a_file_open_counts_as_a_traceback(tmp_path):
    class Holder:
        pass

    def leaky(path):
        h = Holder()
        h.file, h.me = open(path, "rb"), h  # an open file kept alive by a reference cycle

    tally = cases.byte_cases("leak", 1, 3, tmp_path, [(".bin", b"abc" * 10)], leaky)
    assert tally.counts["traceback"] == 3 and "ResourceWarning: unclosed file" in tally.failures[0][2]
