"""Fuzz cases for acgpr's readers, run and classified (used by tests/test_fuzz.py and
scripts/fuzz_report.py).

Each case is a mutation (:mod:`tests.fuzz.mutate`) of a seed input, fed to the reader the
CLI uses for it. Kinds: ``in`` and ``toml`` (model files: ``read_model`` and the pre-run
checks), ``config`` (``--set`` lists and TOML config files), ``bscan`` (``acgpr detect``'s
``load_bscan``: simulate / gprMax .npz, PNG, JPEG), ``field`` (``read_field_file``: SEG-Y
and field .npz) and ``detect`` (the detector's ``read_for_detector`` on all of those); the
last two only where their packages exist. The outcome of a case is one of

* ``ok``: read without error (for models: also the pre-run checks, and for small ones the
  compilation to update coefficients and traces);
* ``error``: one of the project's errors (ModelError, ConfigError, ArtefactError, their
  subclasses) with a one-line message that names the file (and, as the reader gives them,
  the line, table or key); for ``--set`` lists, one of the keys given;
* ``bad message``: a project error whose message is not one line or does not name its input;
* ``traceback``: any other exception, or a ResourceWarning (a file left open).

Model cases never run the time loop: they stop at :func:`pipelines.physics.simulate.preflight`
(the resource estimate, with :data:`FUZZ_MEMORY` as the memory limit, so that mutated sizes are
refused rather than allocated) and compile only models of at most :data:`MAX_COMPILED_CELLS`.
"""

from __future__ import annotations

import contextlib
import gc
import os
import random
import sys
import time
import tomllib
import traceback
import warnings
from collections import Counter
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path

from . import mutate

ROOT = Path(__file__).resolve().parents[2]
SEEDS = Path(__file__).with_name("seeds")
#: The memory limit of every model case (reader and pre-run checks).
FUZZ_MEMORY = 256 << 20
#: Models up to this many cells are also compiled (coefficients, traces) in a case.
MAX_COMPILED_CELLS = 40_000
OUTCOMES = ("ok", "error", "bad message", "traceback")


@dataclass
class Tally:
    """Counts per outcome of one kind of case, and the failures (index, outcome, detail)."""

    kind: str
    seed: int
    counts: Counter = field(default_factory=Counter)
    failures: list[tuple[int, str, str]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def add(self, index: int, outcome: str, detail: str = "") -> None:
        self.counts[outcome] += 1
        if outcome in ("bad message", "traceback"):
            self.failures.append((index, outcome, detail))

    def line(self) -> str:
        parts = ", ".join(f"{k} {self.counts.get(k, 0)}" for k in OUTCOMES)
        return f"{self.kind:7s} seed {self.seed}: {self.total} cases: {parts} ({self.seconds:.1f} s)"


def _project_errors():
    from pipelines.artefacts import ArtefactError
    from pipelines.config import ConfigError
    from pipelines.physics.model import ModelError

    return (ModelError, ConfigError, ArtefactError)


def _tb(exc: BaseException) -> str:
    return "".join(traceback.format_exception_only(type(exc), exc)).strip() + " at " + \
        "; ".join(f"{Path(f.filename).name}:{f.lineno}" for f in traceback.extract_tb(exc.__traceback__)[-3:])


# --------------------------------------------------------------------------- seeds


def in_seeds() -> list[tuple[str, str]]:
    """(name, text) of the .in seeds: the example, the gprMax references, tests/fuzz/seeds.
    The name is the seed's path, so that the files a seed names (:data:`SIDECARS`) resolve."""
    paths = [ROOT / "examples" / "cylinder_Bscan_2D.in", *sorted((ROOT / "tests" / "data").glob("*.in")),
             *sorted(SEEDS.glob("*.in"))]
    return [(str(p), p.read_text()) for p in paths]


def toml_seeds() -> list[tuple[str, str]]:
    """(name, text) of the TOML model seeds in tests/fuzz/seeds."""
    return [(p.name, p.read_text()) for p in sorted(SEEDS.glob("*.toml"))]


# --------------------------------------------------------------------------- models


def run_model_case(path: Path, n_traces: int = 1) -> tuple[str, str]:
    """Read a model file and run the pre-run checks (and, if small, compile it)."""
    from pipelines.physics.compiled import compile_model, trace_set
    from pipelines.physics.model_io import read_model
    from pipelines.physics.simulate import preflight

    errors = _project_errors()
    stage = "read"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = read_model(path, max_memory=FUZZ_MEMORY)
            stage = "preflight"
            if not m.classic:  # the extended solver's model (issue #33): compile, place trace 1
                return _extended_case(m)
            est = preflight([m], n_traces, "native", max_memory=FUZZ_MEMORY)
            if est.cells <= MAX_COMPILED_CELLS:
                stage = "compile"
                trace_set([compile_model(m)], n_traces)
    except errors as exc:
        msg = str(exc)
        if "\n" in msg or not msg.strip():
            return "bad message", f"{stage}: not one line: {msg!r}"
        if stage == "read" and str(path) not in msg:
            return "bad message", f"{stage}: does not name the file: {msg!r}"
        return "error", msg
    except Exception as exc:  # noqa: BLE001 - the point of the exercise
        return "traceback", f"{stage}: {_tb(exc)}"
    return "ok", ""


def _extended_case(m) -> tuple[str, str]:
    """A model beyond the batched engines: the resource check, then (if small) its
    compilation and its first trace's sources, receivers and waveforms (no time loop)."""
    from pipelines.physics import resources
    from pipelines.physics.solver_extended import compile_extended, prepare_trace

    est = resources.estimate_resources([m], 1, "torch", 2 << 30, device="cpu")
    resources.check_resources(est, FUZZ_MEMORY, "the model")
    if est.cells <= MAX_COMPILED_CELLS:
        prepare_trace(compile_extended(m), 0)
    return "ok", ""


#: Files the .in seeds name (#excitation_file, #study): copied beside every case, and
#: mutated in some cases, so that their readers are fuzzed too.
SIDECARS = ("fuzz_pulses.txt", "fuzz_study.csv")


def _write_sidecars(workdir: Path, seed: int, i: int) -> None:
    rng = random.Random(f"sidecars-{seed}-{i}")  # apart from the case's own stream
    for name in SIDECARS:
        text = (SEEDS / name).read_text(encoding="utf-8")
        if rng.random() < 0.3:
            text = mutate.mutate_text(text, rng)
        (workdir / name).write_text(text, encoding="utf-8", errors="surrogatepass")


def model_cases(kind: str, seed: int, n: int, workdir: Path) -> Tally:
    """``n`` mutated models of ``kind`` "in" (gprMax) or "toml", each written and read."""
    seeds = in_seeds() if kind == "in" else toml_seeds()
    suffix = ".in" if kind == "in" else ".toml"
    tally = Tally(kind, seed)
    start = time.perf_counter()
    for i in range(n):
        rng = mutate.case_rng(seed, kind, i)
        _, text = rng.choice(seeds)
        path = workdir / f"{kind}-{i}{suffix}"
        if kind == "in":
            _write_sidecars(workdir, seed, i)
        if rng.random() < 0.05:
            path.write_bytes(mutate.mutate_bytes(text.encode(), rng))
        else:
            text = mutate.mutate_text(text, rng) if kind == "in" else mutate.mutate_toml(text, rng, tomllib.loads)
            path.write_text(text, encoding="utf-8", errors="surrogatepass")
        outcome, detail = run_model_case(path, rng.choice((1, 1, 2, 7)))
        tally.add(i, outcome, detail)
        path.unlink()
    tally.seconds = time.perf_counter() - start
    return tally


# --------------------------------------------------------------------------- configs


def config_keys() -> list[str]:
    """Every ``section.field`` of the pipeline config (and ``section.table.field`` of the
    configs embedded in a section, the table's own name too), and the bare generate fields."""
    from pipelines.config import PipelineConfig

    def walk(obj, prefix: str) -> list[str]:
        out = []
        for g in fields(obj):
            out.append(f"{prefix}.{g.name}")
            if is_dataclass(getattr(obj, g.name)):
                out += walk(getattr(obj, g.name), f"{prefix}.{g.name}")
        return out

    cfg = PipelineConfig()
    keys = []
    for f in fields(cfg):
        section = getattr(cfg, f.name)
        if is_dataclass(section):
            keys += walk(section, f.name)
            if f.name == "generate":
                keys += [g.name for g in fields(section)]
    return keys


def config_cases(seed: int, n: int, workdir: Path) -> Tally:
    """``n`` configs: half ``--set`` lists, half TOML config files (some byte-mutated)."""
    from pipelines.config import apply_overrides, load_overrides, parse_sets, preset

    errors = _project_errors()
    keys = config_keys()
    tally = Tally("config", seed)
    start = time.perf_counter()
    for i in range(n):
        rng = mutate.case_rng(seed, "config", i)
        base = preset(rng.choice(("smoke", "quick", "paper")))
        path = None
        if i % 2 == 0:
            items = mutate.config_sets(keys, rng)
            names = [it.partition("=")[0].strip() for it in items]
            names += [k.rpartition(".")[2] for k in names]  # "unknown field 'f' of [s]" names the field
        else:
            doc: dict = {}
            for _ in range(rng.randint(1, 4)):
                *tables, name = rng.choice(keys).split(".")
                value = mutate.config_value(rng) if rng.random() < 0.5 else mutate.special_value(rng)
                at = doc
                for t in tables:  # [agent.dqn.epsilon] tables as nested dicts
                    at = at.setdefault(t, {}) if isinstance(at.get(t, {}), dict) else at
                at[name] = value
            doc = mutate.mutate_document(doc, rng, max_ops=1) if rng.random() < 0.3 else doc
            data = mutate.dump_toml(doc).encode()
            if rng.random() < 0.15:
                data = mutate.mutate_bytes(data, rng)
            path = workdir / f"config-{i}.toml"
            path.write_bytes(data)
            names = [str(path)]
        try:
            overrides = parse_sets(items) if path is None else load_overrides(path)
            if path is not None:
                names += list(overrides) + [k.rpartition(".")[2] for k in overrides]
            apply_overrides(base, overrides)
        except errors as exc:
            msg = str(exc)
            if "\n" in msg or not msg.strip():
                tally.add(i, "bad message", f"not one line: {msg!r}")
            elif not any(k and k in msg for k in names) and "--set expects" not in msg:
                tally.add(i, "bad message", f"names none of {names}: {msg!r}")
            else:
                tally.add(i, "error", msg)
        except Exception as exc:  # noqa: BLE001
            tally.add(i, "traceback", f"{items if path is None else path.read_bytes()[:200]!r}: {_tb(exc)}")
        else:
            tally.add(i, "ok")
        if path is not None:
            path.unlink()
    tally.seconds = time.perf_counter() - start
    return tally


# --------------------------------------------------------------------------- B-scan files


def bscan_seeds(workdir: Path) -> list[tuple[str, bytes]]:
    """(suffix, bytes) of B-scan files ``acgpr detect`` reads: an ``acgpr simulate`` output,
    a gprMax-arrays .npz, a PNG and a JPEG image."""
    import cv2
    import numpy as np

    from pipelines.physics.output import write_result
    from pipelines.physics.simulate import SimulationResult

    rng = np.random.default_rng(0)
    traces = rng.standard_normal((6, 80)).astype(np.float32)
    sim = workdir / "seed-simulate.npz"
    write_result(sim, SimulationResult("seed", traces, traces * 0.1, traces * 0.2, 4.7e-12,
                                       np.zeros((6, 2)), np.ones((6, 2)), 100, 0.1))
    gpr = workdir / "seed-gprmax.npz"
    np.savez(gpr, Ez=traces.T.copy(), dt=np.float64(4.7e-12))
    img = (np.clip(traces.T * 40 + 128, 0, 255)).astype(np.uint8)
    out = [(".npz", sim.read_bytes()), (".npz", gpr.read_bytes()),
           (".png", cv2.imencode(".png", img)[1].tobytes()), (".jpg", cv2.imencode(".jpg", img)[1].tobytes())]
    sim.unlink()
    gpr.unlink()
    return out


@contextlib.contextmanager
def quiet_stderr():
    """Silence file descriptor 2 (libpng and libjpeg print their decode warnings there)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real stderr (captured): nothing to silence
        yield
        return
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def byte_cases(kind: str, seed: int, n: int, workdir: Path, seeds: list[tuple[str, bytes]], reader) -> Tally:
    """``n`` byte mutations of the ``seeds`` (suffix, bytes), each read with ``reader(path)``;
    a ResourceWarning (a file left open) counts as a traceback."""
    errors = _project_errors()
    tally = Tally(kind, seed)
    start = time.perf_counter()
    gc.collect()
    gc.freeze()  # the per-case collections below then walk only what the cases allocate
    try:
        for i in range(n):
            _byte_case(kind, i, seed, workdir, seeds, reader, errors, tally)
    finally:
        gc.unfreeze()
    tally.seconds = time.perf_counter() - start
    return tally


def _byte_case(kind: str, i: int, seed: int, workdir: Path, seeds: list[tuple[str, bytes]], reader, errors,
               tally: Tally) -> None:
    """Case ``i``: mutate one seed, read it, add the outcome to ``tally``."""
    rng = mutate.case_rng(seed, kind, i)
    suffix, data = rng.choice(seeds)
    path = workdir / f"{kind}-{i}{suffix}"
    path.write_bytes(mutate.mutate_bytes(data, rng))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        try:
            with quiet_stderr():
                reader(path)
        except errors as exc:
            msg = str(exc)
            if "\n" in msg or str(path) not in msg:
                outcome, detail = "bad message", f"{msg!r}"
            else:
                outcome, detail = "error", msg
        except Exception as exc:  # noqa: BLE001
            outcome, detail = "traceback", _tb(exc)
        else:
            outcome, detail = "ok", ""
        gc.collect()
    leaks = [str(w.message) for w in seen if issubclass(w.category, ResourceWarning)]
    if leaks:
        outcome, detail = "traceback", f"ResourceWarning: {leaks[0]}"
    tally.add(i, outcome, detail)
    path.unlink()


def bscan_cases(seed: int, n: int, workdir: Path) -> Tally:
    """``n`` byte mutations of B-scan files, read as ``acgpr detect`` reads them (load_bscan)."""
    from pipelines.readers.bscan import load_bscan

    return byte_cases("bscan", seed, n, workdir, bscan_seeds(workdir), load_bscan)


def formats_available() -> bool:
    """Whether the field-format readers (pipelines.formats, ``acgpr convert``) are there."""
    try:
        import pipelines.formats  # noqa: F401
    except ImportError:
        return False
    return True


def field_seeds(workdir: Path) -> list[tuple[str, bytes]]:
    """(suffix, bytes) of field files written by the project's own writers: SEG-Y in IEEE
    float, IBM float and int16 samples, and acgpr's field .npz."""
    import numpy as np

    from pipelines.formats import FieldBScan
    from pipelines.formats.npz import write_field_npz
    from pipelines.formats.segy import write_segy

    rng = np.random.default_rng(1)
    traces = np.rint(rng.integers(-2000, 2000, size=(10, 64)) / 8.0).astype(np.float32)
    out = []
    for code in (5, 1, 3):
        p = write_segy(workdir / f"seed-{code}.sgy", traces, 1.25e-10, trace_spacing=0.025, frequency=1.6e9,
                       time_zero=7.0, sample_format=code)
        out.append((".sgy", p.read_bytes()))
        p.unlink()
    b = FieldBScan(traces=traces, dt=1.25e-10, trace_spacing=0.025, spacing_unit="m", frequency=1.6e9,
                   time_zero=7.0, format="segy", path="seed.sgy", channel=0, metadata={"revision": "2.0"})
    p = write_field_npz(workdir / "seed-field.npz", b)
    out.append((".npz", p.read_bytes()))
    p.unlink()
    return out


def field_cases(seed: int, n: int, workdir: Path) -> Tally:
    """``n`` byte mutations of field GPR files, read as ``acgpr convert`` reads them."""
    from pipelines.formats import read_field_file

    return byte_cases("field", seed, n, workdir, field_seeds(workdir), read_field_file)


def detector_available() -> bool:
    """Whether the detector's input reader (pipelines.detector.inputs) is there."""
    try:
        from pipelines.detector.inputs import read_for_detector  # noqa: F401
    except ImportError:
        return False
    return formats_available()


def detector_cases(seed: int, n: int, workdir: Path) -> Tally:
    """``n`` byte mutations of images, B-scan and field files, read as the detector reads them."""
    from pipelines.detector.inputs import read_for_detector

    return byte_cases("detect", seed, n, workdir, bscan_seeds(workdir) + field_seeds(workdir), read_for_detector)


def run_all(seed: int, counts: dict[str, int], workdir: Path) -> list[Tally]:
    """Every kind of case, ``counts[kind]`` of each (kinds: in, toml, config, bscan, field,
    detect; field and detect only where pipelines.formats / pipelines.detector exist)."""
    workdir.mkdir(parents=True, exist_ok=True)
    out = []
    for kind, n in counts.items():
        if kind in ("in", "toml"):
            out.append(model_cases(kind, seed, n, workdir))
        elif kind == "config":
            out.append(config_cases(seed, n, workdir))
        elif kind == "bscan":
            out.append(bscan_cases(seed, n, workdir))
        elif kind == "field":
            if formats_available():
                out.append(field_cases(seed, n, workdir))
        elif kind == "detect":
            if detector_available():
                out.append(detector_cases(seed, n, workdir))
        else:
            raise ValueError(f"unknown case kind {kind!r} (in, toml, config, bscan, field, detect)")
    return out
