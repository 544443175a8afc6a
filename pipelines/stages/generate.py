"""The ``generate`` stage: sample scenes, simulate them, write shards, manifest and card.

``run_generate(cfg, run_dir)`` writes ``run_dir/scenes/``:

- ``shard-00000.npz`` ... (see :mod:`pipelines.generate.shards` for the layout);
- ``shards.json``: the index of completed shards (sha256, size, scene range, measured cost);
- ``scenes.csv``: one row per scene with every factor, its split and shard;
- ``manifest.json``: the resolved config and its hash, package versions, counts, checksums,
  cost per scene (engine seconds and cell updates), timings, and the paper-preset estimate;
- ``card.md`` and ``examples.png``: the dataset card.

Resume: shards recorded in ``shards.json`` whose file still has the recorded size and
sha256 are kept; missing ones, files not recorded (a run killed between writing and
recording) and corrupt or truncated ones (named in a message) are simulated again. The
data are a pure function of the config, so a resumed run ends with the same shard hashes
as an uninterrupted one. The manifest and card are written once every shard is complete
(by whichever ``--shard K/N`` job completes the set).
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import importlib
import json
import os
import platform
import sys
import time
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from pipelines.layout import CARD, EXAMPLES_PNG, MANIFEST, RunLayout, SCENES_CSV
from pipelines.artefacts import ArtefactError, save_json, sha256_of
from pipelines.artefacts import config_hash as artefact_hash
from pipelines.config import (ConfigError, GenerateConfig, PipelineConfig, WallConfig, config_dict, dataset_fields,
                              preset)
from pipelines.scenes.spec import SceneSpec, spec_fields
from pipelines.generate import shards
from pipelines.generate.executors import EXECUTORS, run_tasks
from pipelines.generate.resample import fade_out, resample_traces, stored_dt
from pipelines.scenes.noise import with_receiver_noise

#: Assumed sustained throughput of one modern GPU for the paper-preset estimate (cell updates/s).
ASSUMED_GPU_CELLS_PER_SECOND = 20e9


def _scenes():
    """The scene module (imported lazily; tests may replace this function)."""
    return importlib.import_module("pipelines.scenes")


# --- config -----------------------------------------------------------------------------------

def config_hash(gcfg: GenerateConfig | WallConfig) -> str:
    """sha256 of the generate section (or, for the wall family, of the walls section): the
    dataset is a pure function of it. The window fields drop out under the "fixed" window rule
    (:func:`pipelines.config.dataset_fields`), so datasets made before them keep their hash; the
    paper world's dataset does not depend on the ``scenes`` table (its utilities' ranges are
    unused), so that table is left out of its hash too: every paper-world dataset keeps the
    hash it had before either existed."""
    if not isinstance(gcfg, GenerateConfig):
        return artefact_hash(config_dict(gcfg))
    values = dataset_fields(gcfg)
    if not gcfg.scenes.utilities:
        values.pop("scenes", None)
    return artefact_hash(values)


def family_config(cfg: PipelineConfig) -> GenerateConfig | WallConfig:
    """The section the dataset is made from: ``generate`` (soil family) or ``walls``."""
    return cfg.walls if cfg.generate.family == "wall" else cfg.generate


# --- computing one shard (runs in a worker) -------------------------------------------------

@dataclass
class ShardTask:
    index: int
    lo: int
    hi: int
    specs: list[SceneSpec]
    cfg: GenerateConfig
    config_hash: str
    device: str = "cpu"
    max_memory: int | None = None  # bytes one worker's simulations may use (None: the engine's default)


@dataclass
class ShardResult:
    index: int
    arrays: dict[str, np.ndarray]
    seconds: list[float]          # measured engine seconds per scene (all frequencies)
    cell_updates: list[int]       # cells x iterations x traces per scene (all frequencies)


def _truth_dict(truth: Any) -> dict[str, np.ndarray]:
    if dataclasses.is_dataclass(truth):
        items = dataclasses.asdict(truth)
    elif isinstance(truth, dict):
        items = truth
    else:
        raise TypeError(f"ground truth of type {type(truth).__name__} is neither a dataclass nor a dict")
    return {k: np.asarray(v) for k, v in items.items()}


def simulate_scene(spec: SceneSpec, cfg: GenerateConfig, device: str = "cpu",
                   max_memory: int | None = None) -> dict[str, Any]:
    """Simulate one scene at every frequency; resampled traces, truth and costs."""
    from pipelines.physics.simulate import simulate_many

    sc = _scenes()
    models = sc.build_scene_models(spec, cfg)
    if len(models) != len(cfg.frequencies):
        raise RuntimeError(f"scene {spec.scene_id}: {len(models)} models for {len(cfg.frequencies)} frequencies")
    # the scene planner sizes the cells for the medium (see pipelines.scenes.grid); the engine's
    # generic check would also count thin water troughs and grass, so it is left to the planner
    results = simulate_many(models, cfg.n_traces, device=device, check_resolution=False, max_memory=max_memory)
    out: dict[str, Any] = {"traces": [], "truth": [], "dt_native": [], "iterations_native": [],
                           "dx_native": [], "cells_native": [], "cell_updates": [], "seconds": [],
                           "src_positions": [], "rx_positions": [], "window_native": []}
    for k, (f, model, r) in enumerate(zip(cfg.frequencies, models, results)):
        stored = resample_traces(_faded(r.traces, r.dt, model.time_window, f, cfg), r.dt, cfg.n_samples,
                                 cfg.time_window)
        out["traces"].append(with_receiver_noise(stored, stored_dt(cfg.time_window, cfg.n_samples), f,
                                                 cfg.scenes.floor_db, spec.seed, k))
        out["window_native"].append(float(model.time_window))
        out["truth"].append(_truth_dict(sc.ground_truth(spec, cfg, f)))
        out["dt_native"].append(r.dt)
        out["iterations_native"].append(r.iterations)
        out["dx_native"].append(float(model.cell[0]))
        out["cells_native"].append(int(r.cells))
        out["cell_updates"].append(int(r.cells) * int(r.traces.size))
        out["seconds"].append(float(r.seconds))
        out["src_positions"].append(np.asarray(r.src_positions, dtype=np.float64))
        out["rx_positions"].append(np.asarray(r.rx_positions, dtype=np.float64))
    return out


def _faded(traces: np.ndarray, dt: float, window: float, frequency: float, cfg: GenerateConfig) -> np.ndarray:
    """The engine's traces (sample i at i dt s) as stored before resampling: unchanged under the
    "fixed" window rule and wherever the simulated ``window`` reaches ``time_window`` (the record
    ends there, as it always did); otherwise faded to zero over the window's last
    ``window_taper_periods`` periods of ``frequency`` (pipelines.scenes.window)."""
    if cfg.window_rule == "fixed" or window >= cfg.time_window:
        return traces
    return fade_out(traces, dt, window, cfg.window_taper_periods / frequency)


def _to_store(traces: np.ndarray, dtype: str, first_scene: int) -> np.ndarray:
    if dtype == "float16":
        peak = float(np.max(np.abs(traces))) if traces.size else 0.0
        if not np.isfinite(peak):
            raise ArtefactError(f"scenes from {first_scene}: the simulation produced non-finite values")
        if peak > float(np.finfo(np.float16).max):
            raise ArtefactError(f"scenes from {first_scene}: |Ez| reaches {peak:.3g}, beyond float16; "
                                "set generate.store_dtype=float32")
    return traces.astype(dtype)


def spec_arrays(specs: list[SceneSpec], names: tuple[str, ...] = shards.SPEC_FIELDS) -> dict[str, np.ndarray]:
    """The SceneSpec fields ``names`` (the paper world's by default) as arrays (strings
    fixed-width unicode)."""
    out = {}
    for name in names:
        values = [getattr(s, name) for s in specs]
        if all(isinstance(v, str) for v in values):
            width = max([1] + [len(v) for v in values])
            out[name] = np.array(values, dtype=f"<U{width}")
        elif all(isinstance(v, (bool, np.bool_)) for v in values):
            out[name] = np.array(values, dtype=bool)
        elif all(isinstance(v, (int, np.integer)) for v in values):
            out[name] = np.array(values, dtype=np.int64)
        else:
            out[name] = np.array(values, dtype=np.float64)
    return out


def compute_shard(task: ShardTask, on_scene: Callable[[float], None] | None = None) -> ShardResult:
    """Simulate the scenes of one shard and assemble its arrays (deterministic)."""
    cfg = task.cfg
    if isinstance(cfg, WallConfig):
        return _compute_wall_shard(task, on_scene)
    per_scene = []
    for spec in task.specs:
        per_scene.append(simulate_scene(spec, cfg, task.device, task.max_memory))
        if on_scene is not None:
            on_scene(sum(per_scene[-1]["seconds"]))
    arrays: dict[str, np.ndarray] = {
        "traces": _to_store(np.stack([np.stack(s["traces"]) for s in per_scene]), cfg.store_dtype, task.lo),
        "frequencies": np.asarray(cfg.frequencies, dtype=np.float64),
        "dt": np.float64(stored_dt(cfg.time_window, cfg.n_samples)),
        "time_window": np.float64(cfg.time_window),
        "scene_range": np.array([task.lo, task.hi], dtype=np.int64),
        "shard_index": np.int64(task.index),
        "config_hash": np.str_(task.config_hash),
        "format_version": np.int64(shards.FORMAT_VERSION),
    }
    for key, dtype in (("dt_native", np.float64), ("iterations_native", np.int64), ("dx_native", np.float64),
                       ("cells_native", np.int64), ("cell_updates", np.int64),
                       ("src_positions", np.float64), ("rx_positions", np.float64)):
        arrays[key] = np.asarray([s[key] for s in per_scene], dtype=dtype)
    if cfg.window_rule != "fixed":
        arrays["window_native"] = np.asarray([s["window_native"] for s in per_scene], dtype=np.float64)
    arrays.update(spec_arrays(task.specs, spec_fields(cfg.scenes.materials)))
    truth_keys = list(per_scene[0]["truth"][0]) if per_scene else []
    for key in truth_keys:
        arrays[f"truth_{key}"] = np.asarray([[t[key] for t in s["truth"]] for s in per_scene])
    return ShardResult(task.index, arrays, [sum(s["seconds"]) for s in per_scene],
                       [sum(s["cell_updates"]) for s in per_scene])


def _compute_wall_shard(task: ShardTask, on_scene: Callable[[float], None] | None) -> ShardResult:
    from pipelines.generate import walls

    per_scene = []
    for spec in task.specs:
        per_scene.append(walls.simulate_wall(spec, task.cfg, task.device, task.max_memory))
        if on_scene is not None:
            on_scene(per_scene[-1]["seconds"])
    arrays = walls.wall_shard_arrays(task.specs, per_scene, task.cfg)
    arrays["traces"] = _to_store(arrays["traces"], task.cfg.store_dtype, task.lo)
    arrays.update({"family": np.str_("wall"), "scene_range": np.array([task.lo, task.hi], dtype=np.int64),
                   "shard_index": np.int64(task.index), "config_hash": np.str_(task.config_hash),
                   "format_version": np.int64(shards.FORMAT_VERSION)})
    return ShardResult(task.index, arrays, [s["seconds"] for s in per_scene], [s["cell_updates"] for s in per_scene])


# --- the stage --------------------------------------------------------------------------------

@dataclass
class GenerateSummary:
    """What a ``run_generate`` call did."""

    scenes_dir: Path
    n_scenes: int
    n_bscans: int
    n_shards: int
    selected: list[int]
    computed: list[int] = field(default_factory=list)
    kept: list[int] = field(default_factory=list)
    redone: dict[str, str] = field(default_factory=dict)    # shard name -> why it was redone
    complete: bool = False
    skipped: bool = False                                    # the complete dataset was current
    wall_seconds: float = 0.0
    seconds_per_scene: float | None = None
    cell_updates_per_scene: float | None = None
    cells_per_second: float | None = None
    paper_estimate: dict | None = None
    manifest: Path | None = None
    messages: list[str] = field(default_factory=list)


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in ("acgpr", "numpy", "scipy", "torch", "matplotlib", "tqdm"):
        try:
            from importlib.metadata import version

            out[name] = version(name)
        except Exception:
            out[name] = "not installed"
    return out


def _probe_writable(scenes_dir: Path) -> None:
    try:
        scenes_dir.mkdir(parents=True, exist_ok=True)
        probe = scenes_dir / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ArtefactError(f"cannot write to the output directory {scenes_dir}: "
                            f"{exc.strerror or exc}") from None


def _clear(scenes_dir: Path, shard_indices: list[int] | None) -> None:
    """Remove generated files (all, or only these shards' files plus the summary files)."""
    for name in (MANIFEST, CARD, EXAMPLES_PNG):
        (scenes_dir / name).unlink(missing_ok=True)
    if shard_indices is None:
        for name in shards.shard_names_on_disk(scenes_dir):
            (scenes_dir / name).unlink(missing_ok=True)
        for p in scenes_dir.glob(".shard-*.part"):
            p.unlink(missing_ok=True)
        (scenes_dir / shards.INDEX_NAME).unlink(missing_ok=True)
    else:
        for k in shard_indices:
            (scenes_dir / shards.shard_name(k)).unlink(missing_ok=True)
            shards.record_shard(scenes_dir, shards.shard_name(k), None)


def _write_shard(scenes_dir: Path, result: ShardResult, lo: int, hi: int) -> dict:
    name = shards.shard_name(result.index)
    path = scenes_dir / name
    try:
        shards.write_npz(path, result.arrays)
    except OSError as exc:
        what = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
        raise ArtefactError(f"{path}: could not write the shard ({what}); the shards already "
                            "complete are kept, free space and rerun to resume") from None
    record = {"sha256": sha256_of(path), "bytes": path.stat().st_size, "scenes": [lo, hi],
              "cost_seconds": [round(s, 6) for s in result.seconds], "cell_updates": result.cell_updates,
              "completed": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    try:
        shards.record_shard(scenes_dir, name, record)
    except OSError as exc:
        raise ArtefactError(f"{scenes_dir / shards.INDEX_NAME}: could not record {name} "
                            f"({exc.strerror or exc}); rerun to resume") from None
    return record


def _check_run_options(executor: str, workers: int, shard: tuple[int, int] | None, device: str) -> None:
    """Raise ConfigError for an unknown executor, fewer than one worker or a bad ``--shard K/N``;
    for a device other than the CPU, the backend's own error when it is not there."""
    if executor not in EXECUTORS:
        raise ConfigError(f"unknown executor '{executor}' (known: {', '.join(EXECUTORS)})")
    if workers < 1:
        raise ConfigError(f"--workers must be at least 1 (got {workers})")
    if shard is not None and not 1 <= shard[0] <= shard[1]:
        raise ConfigError(f"--shard must be K/N with 1 <= K <= N (got {shard[0]}/{shard[1]})")
    if device != "cpu":
        from pipelines.physics.simulate import resolve_backend

        resolve_backend(device, "auto")  # clear error when CUDA is not there


def _sample_specs(cfg: PipelineConfig, say: Callable[[str], None]) -> list[SceneSpec]:
    """The scenes of ``cfg``'s family (walls or soil scenes; for soil scenes a warning is said
    when the grid is coarse); ConfigError when there are none."""
    gcfg = cfg.generate
    wall = gcfg.family == "wall"
    if wall:
        from pipelines.scenes.walls import sample_walls

        specs = sample_walls(family_config(cfg))
    else:
        specs = list(_scenes().sample_scenes(gcfg))
    if not specs:
        raise ConfigError("the generate config yields no scenes")
    if not wall:
        _warn_resolution(specs, gcfg, say)
    return specs


def _open_index(scenes_dir: Path, h: str, n_scenes: int, fcfg: GenerateConfig | WallConfig, n_shards: int,
                shard: tuple[int, int] | None, selected: list[int], force: bool,
                say: Callable[[str], None]) -> dict:
    """The shard index of ``scenes_dir`` for config hash ``h``: a dataset of another config is
    refused (ConfigError) unless ``force``, which clears the dataset (or only the selected
    shards when ``--shard`` is given and the config is the same)."""
    index = shards.read_index(scenes_dir)
    reset = False
    if index is not None and index.get("config_hash") != h:
        if not force:
            raise ConfigError(f"{scenes_dir} holds a dataset of another config (hash {str(index.get('config_hash'))[:12]}, "
                              f"this one {h[:12]}): use --force to replace it, or another --run")
        reset = True
    if force:
        _clear(scenes_dir, None if (reset or shard is None) else selected)
        say(f"--force: cleared {'the dataset' if reset or shard is None else 'the selected shards'} in {scenes_dir}")
    return shards.init_index(scenes_dir, h, n_scenes, fcfg.shard_size, n_shards,
                             reset=reset or (force and shard is None))


def _shards_to_do(scenes_dir: Path, selected: list[int], index: dict, summary: GenerateSummary,
                  say: Callable[[str], None]) -> list[int]:
    """The selected shard indices to simulate: missing, unrecorded or bad ones (bad ones go into
    ``summary.redone`` with the reason and out of the index); good ones go into ``summary.kept``."""
    shards.remove_partial_files(scenes_dir, selected)
    todo = []
    for k in selected:
        name = shards.shard_name(k)
        rec = index["shards"].get(name)
        problem = shards.shard_problem(scenes_dir, name, rec)
        if rec is not None and problem is None:
            summary.kept.append(k)
            continue
        if problem is not None:
            summary.redone[name] = problem
            say(f"{scenes_dir / name}: {problem}; simulating it again")
            if rec is not None:
                shards.record_shard(scenes_dir, name, None)
        todo.append(k)
    return todo


def _other_shard_problems(scenes_dir: Path, todo: list[int], h: str, n_shards: int) -> list | None:
    """(shard name, problem) of every shard on disk when nothing is to do and the manifest is
    current (an empty list: the dataset is complete); None otherwise (nothing checked)."""
    manifest_path = scenes_dir / MANIFEST
    if not todo and manifest_path.exists() and _manifest_current(manifest_path, h, n_shards):
        return shards.verify_shards(scenes_dir)  # the shards of other --shard jobs too
    return None


def _withdraw_manifest(scenes_dir: Path, todo: list[int], others_bad: list | None, summary: GenerateSummary,
                       say: Callable[[str], None]) -> None:
    """Say the other jobs' bad shards; remove the manifest, card and examples of an incomplete
    dataset; say how many selected shards a resumed run keeps."""
    for name, problem in others_bad or []:
        say(f"{scenes_dir / name}: {problem} (the manifest is withdrawn until it is redone)")
    if todo or others_bad:  # the dataset is not complete: no manifest or card may claim it is
        for name in (MANIFEST, CARD, EXAMPLES_PNG):
            (scenes_dir / name).unlink(missing_ok=True)
    if summary.kept:
        say(f"resuming: {len(summary.kept)} of {len(summary.selected)} shard(s) already complete")


def _skipped(summary: GenerateSummary, t_start: float, say: Callable[[str], None]) -> GenerateSummary:
    """``summary`` of a dataset found complete and current (with its recorded costs and the
    seconds since ``t_start``, a ``time.perf_counter`` reading), said as nothing to do."""
    scenes_dir = summary.scenes_dir
    summary.complete = summary.skipped = True
    summary.manifest = scenes_dir / MANIFEST
    summary.wall_seconds = time.perf_counter() - t_start
    _fill_costs(summary, shards.read_index(scenes_dir))
    say(f"{scenes_dir}: dataset complete and current ({summary.n_scenes} scenes, {summary.n_bscans} B-scans); "
        "nothing to do (--force regenerates it)")
    return summary


def _shard_tasks(cfg: PipelineConfig, specs: list[SceneSpec], ranges: list, todo: list[int], h: str,
                 executor: str, workers: int, device: str, max_memory: int | None) -> list[ShardTask]:
    """One ShardTask per shard index in ``todo`` (scene ranges ``ranges``, config hash ``h``),
    each with its process's share of ``max_memory`` (bytes); for soil scenes
    :func:`check_scene_memory` first refuses a dataset whose largest scene does not fit."""
    wall = cfg.generate.family == "wall"
    procs = min(workers, len(todo)) if executor == "local" else 1
    worker_memory = (check_scene_memory(specs, cfg.generate, procs, device, max_memory) if todo and not wall
                     else (max_memory // procs if max_memory else None))
    fcfg = family_config(cfg)
    return [ShardTask(k, *ranges[k], specs[ranges[k][0]:ranges[k][1]], fcfg, h, device, worker_memory)
            for k in todo]


def _simulate_shards(tasks: list[ShardTask], scenes_dir: Path, n_selected_scenes: int, executor: str,
                     workers: int, device: str, progress: bool, summary: GenerateSummary) -> tuple[int, float]:
    """Simulate and write ``tasks``' shards (each index appended to ``summary.computed``) with a
    progress bar over the ``n_selected_scenes``; returns (cell updates, engine seconds) computed."""
    from tqdm import tqdm

    computed_cells = 0
    computed_seconds = 0.0
    n_todo_scenes = sum(t.hi - t.lo for t in tasks)
    bar = tqdm(total=n_selected_scenes, initial=n_selected_scenes - n_todo_scenes, unit="scene", desc="generate",
               disable=not progress, file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
    in_process = executor == "local" and (workers == 1 or len(tasks) <= 1)

    def on_scene(sec: float) -> None:
        bar.update(1)
        bar.set_postfix_str(f"{sec:.2f} s/scene")

    fn = (lambda t: compute_shard(t, on_scene)) if in_process else compute_shard
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("once")
            for task, result in run_tasks(fn, tasks, executor, workers, device):
                _write_shard(scenes_dir, result, task.lo, task.hi)
                summary.computed.append(task.index)
                computed_cells += sum(result.cell_updates)
                computed_seconds += sum(result.seconds)
                if not in_process:
                    bar.update(task.hi - task.lo)
                    bar.set_postfix_str(f"{sum(result.seconds) / max(1, task.hi - task.lo):.2f} s/scene")
    finally:
        bar.close()
    return computed_cells, computed_seconds


def _final_check(scenes_dir: Path, say: Callable[[str], None]) -> list:
    """(shard name, problem) of every missing or bad shard of the dataset: a cheap check that
    all are there, then, when they are, a full one (said) before the manifest vouches for them."""
    bad = shards.verify_shards(scenes_dir, full=False)  # cheap: are all shards there?
    if not bad:
        bad = shards.verify_shards(scenes_dir)  # once, before the manifest vouches for them
        for name, problem in bad:
            say(f"{scenes_dir / name}: {problem}; rerun to simulate it again")
    return bad


def run_generate(cfg: PipelineConfig, run_dir: str | Path, workers: int = 1, device: str = "cpu",
                 shard: tuple[int, int] | None = None, executor: str = "local", progress: bool = True,
                 force: bool = False, log: Callable[[str], None] | None = None,
                 max_memory: int | None = None) -> GenerateSummary:
    """Generate (or resume, or check) the dataset of ``cfg.generate`` under ``run_dir/scenes``.

    max_memory: bytes the simulations may use in all (None: half of the memory available);
    a config whose largest scene does not fit is refused before any is simulated
    (:func:`check_scene_memory`)."""
    t_start = time.perf_counter()
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    gcfg = cfg.generate
    _check_run_options(executor, workers, shard, device)
    messages: list[str] = []

    def say(msg: str) -> None:
        messages.append(msg)
        if log is not None:
            log(msg)

    wall = gcfg.family == "wall"
    fcfg = family_config(cfg)
    specs = _sample_specs(cfg, say)
    h = config_hash(fcfg)
    scenes_dir = RunLayout(run_dir).scenes
    _probe_writable(scenes_dir)
    ranges = shards.shard_ranges(len(specs), fcfg.shard_size)
    selected = shards.select_shards(len(ranges), shard)
    summary = GenerateSummary(scenes_dir, len(specs), len(specs) * (1 if wall else len(gcfg.frequencies)),
                              len(ranges), selected, messages=messages)
    index = _open_index(scenes_dir, h, len(specs), fcfg, len(ranges), shard, selected, force, say)
    todo = _shards_to_do(scenes_dir, selected, index, summary, say)

    others_bad = _other_shard_problems(scenes_dir, todo, h, len(ranges))
    if others_bad == []:
        return _skipped(summary, t_start, say)
    _withdraw_manifest(scenes_dir, todo, others_bad, summary, say)

    tasks = _shard_tasks(cfg, specs, ranges, todo, h, executor, workers, device, max_memory)
    n_sel_scenes = sum(ranges[k][1] - ranges[k][0] for k in selected)
    t_compute = time.perf_counter()
    computed_cells, computed_seconds = (_simulate_shards(tasks, scenes_dir, n_sel_scenes, executor, workers,
                                                         device, progress, summary) if tasks else (0, 0.0))
    compute_wall = time.perf_counter() - t_compute

    index = shards.read_index(scenes_dir)
    bad = _final_check(scenes_dir, say)
    summary.wall_seconds = time.perf_counter() - t_start
    throughput = computed_cells / compute_wall if computed_cells and compute_wall > 0 else None
    _fill_costs(summary, index, throughput)
    if bad:
        missing = [n for n, _ in bad]
        say(f"{len(ranges) - len(bad)} of {len(ranges)} shards complete; the manifest and card are written "
            f"when all are (still to do: {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''})")
        return summary

    summary.complete = True
    summary.paper_estimate = paper_estimate(summary.cells_per_second)
    summary.manifest = _finalise(cfg, scenes_dir, specs, ranges, index, h, summary,
                                 dict(started=started, workers=workers, device=device, executor=executor,
                                      shard=f"{shard[0]}/{shard[1]}" if shard else None,
                                      compute_wall_seconds=round(compute_wall, 3),
                                      computed_engine_seconds=round(computed_seconds, 3)))
    return summary


def check_scene_memory(specs: list[SceneSpec], gcfg: GenerateConfig, processes: int = 1, device: str = "cpu",
                       max_memory: int | None = None, max_sampled: int = 512) -> int | None:
    """Refuse (ConfigError, with the numbers) a dataset whose largest scene does not fit in memory.

    The largest scene is the one with the most cells at the highest frequency among up to
    ``max_sampled`` evenly spaced scenes (``scene_grid`` plans, nothing built); its B-scans at
    every frequency are estimated as one ``simulate_many`` call (pipelines.physics.resources,
    one Debye relaxation time, plus the 8 bytes per cell of a fractal soil's material map), times
    the ``processes`` simulating at once. Returns each process's share of ``max_memory`` (None
    when it was not given: each then uses the engine's default share of what is available)."""
    plan_fn = getattr(_scenes(), "scene_grid", None)
    if plan_fn is None or not specs:
        return max_memory
    from pipelines.physics import resources
    from pipelines.physics.simulate import resolve_backend

    f_top = max(gcfg.frequencies)
    sample = specs[::max(1, len(specs) // max_sampled)]
    cells, spec = max((plan_fn(s, gcfg, f_top).n_cells, i) for i, s in enumerate(sample))
    spec = sample[spec]
    plans = [plan_fn(spec, gcfg, f) for f in gcfg.frequencies]
    grids = [resources.GridSize(p.shape[0], p.shape[1], 1, p.pml_cells, p.iterations) for p in plans]
    est = resources.estimate_grids(grids, gcfg.n_traces, resolve_backend(device, "auto"), device=device)
    need = processes * (est.bytes + 8 * sum(g.cells for g in grids))
    limit, how = resources.memory_limit(max_memory)
    if limit is not None and need > limit:
        raise ConfigError(
            f"generate: scene {spec.scene_id}, the largest sampled ({cells:,} cells at {f_top / 1e6:g} MHz), "
            f"is too big for this machine: its {len(grids)} B-scans of {gcfg.n_traces} traces "
            f"({est.cell_updates:.3g} cell updates) need {est.describe()} in each of {processes} process(es), "
            f"{resources.format_bytes(need)} in all, may use {resources.format_bytes(limit)} ({how}; "
            "or fewer --workers, lower generate.frequencies)")
    return None if max_memory is None else max_memory // processes


def _warn_resolution(specs: list[SceneSpec], gcfg: GenerateConfig, say: Callable[[str], None]) -> None:
    plan_fn = getattr(_scenes(), "scene_grid", None)
    if plan_fn is None:
        return
    f = max(gcfg.frequencies)
    worst = min((getattr(plan_fn(s, gcfg, f), "cells_per_wavelength", 10.0), s.scene_id) for s in specs[:64])
    if worst[0] < 9.99:
        say(f"warning: scene {worst[1]} has {worst[0]:.1f} cells per wavelength at {f / 1e6:g} MHz "
            "(gprMax advises at least 10); expect numerical dispersion")


def _manifest_current(path: Path, h: str, n_shards: int) -> bool:
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return m.get("config_hash") == h and len(m.get("checksums", {}).get("shards", {})) == n_shards


def _fill_costs(summary: GenerateSummary, index: dict | None, throughput: float | None = None) -> None:
    if not index:
        return
    secs = [s for rec in index["shards"].values() for s in rec.get("cost_seconds", [])]
    cells = [c for rec in index["shards"].values() for c in rec.get("cell_updates", [])]
    if secs:
        summary.seconds_per_scene = float(np.mean(secs))
        summary.cell_updates_per_scene = float(np.mean(cells))
        summary.cells_per_second = throughput or (float(np.sum(cells)) / max(float(np.sum(secs)), 1e-9))


def _plan_cell_updates(plan: Any, n_traces: int) -> float:
    """Cell updates of one B-scan from a scene plan (cells x iterations x traces)."""
    for name in ("cell_updates", "cost", "cost_cells"):
        v = getattr(plan, name, None)
        if isinstance(v, (int, float, np.integer, np.floating)):
            return float(v)
    cells = getattr(plan, "cells", None)
    if cells is None:
        cells = plan.nx * plan.ny
    return float(cells) * float(plan.iterations) * n_traces


@functools.lru_cache(maxsize=4)
def _paper_cell_updates(max_scenes: int) -> tuple[int, int, float, int]:
    """(scenes, frequencies, mean cell updates per scene, scenes sampled) of the paper preset:
    a fixed property of that preset, worked out once per process (every sweep dataset's card
    quotes it)."""
    pcfg = preset("paper").generate
    sc = _scenes()
    specs = list(sc.sample_scenes(pcfg))
    step = max(1, len(specs) // max_scenes)
    sample = specs[::step]
    per_scene = [sum(_plan_cell_updates(sc.scene_grid(s, pcfg, f), pcfg.n_traces) for f in pcfg.frequencies)
                 for s in sample]
    return len(specs), len(pcfg.frequencies), float(np.mean(per_scene)), len(sample)


def paper_estimate(cells_per_second: float | None, max_scenes: int = 240) -> dict:
    """The paper preset's cost by the cost model (cells x iterations x traces of its grids,
    from ``scene_grid`` on an even subsample of its scenes), and its time on this machine's
    measured throughput and on a GPU at an assumed throughput."""
    n_scenes, n_freqs, per_scene, sampled = _paper_cell_updates(max_scenes)
    total = per_scene * n_scenes
    out = {"scenes": n_scenes, "bscans": n_scenes * n_freqs,
           "cell_updates": total, "cell_updates_per_scene": per_scene,
           "sampled_scenes": sampled,
           "assumed_gpu_cells_per_second": ASSUMED_GPU_CELLS_PER_SECOND,
           "gpu_hours": total / ASSUMED_GPU_CELLS_PER_SECOND / 3600}
    if cells_per_second:
        out["cpu_cells_per_second"] = cells_per_second
        out["cpu_hours"] = total / cells_per_second / 3600
    return out


def _finalise(cfg: PipelineConfig, scenes_dir: Path, specs: list[SceneSpec], ranges, index: dict, h: str,
              summary: GenerateSummary, run_info: dict) -> Path:
    from pipelines.generate import card, walls

    wall = cfg.generate.family == "wall"
    if wall:
        csv_path = walls.write_walls_csv(scenes_dir / SCENES_CSV, specs)
        counts = walls.wall_counts(specs, cfg.walls)
    else:
        csv_path = card.write_scenes_csv(scenes_dir / SCENES_CSV, specs, cfg.generate)
        counts = card.factor_counts(specs, cfg.generate)
    per_scene = []
    for k, (lo, hi) in enumerate(ranges):
        rec = index["shards"][shards.shard_name(k)]
        for i, sid in enumerate(range(lo, hi)):
            per_scene.append({"scene_id": sid, "seconds": rec["cost_seconds"][i],
                              "cell_updates": rec["cell_updates"][i]})
    secs = np.array([p["seconds"] for p in per_scene])
    cost = {"per_scene": per_scene, "mean_seconds": float(secs.mean()), "min_seconds": float(secs.min()),
            "max_seconds": float(secs.max()), "total_engine_seconds": float(secs.sum()),
            "mean_cell_updates": summary.cell_updates_per_scene,
            "cells_per_second": summary.cells_per_second,
            "note": "seconds: measured engine time per scene (all frequencies) in the run that made its shard; "
                    "cell_updates: cells x iterations x traces",
            "paper_estimate": summary.paper_estimate}
    manifest = {
        "stage": "generate", "format": shards.FORMAT_VERSION,
        "config": config_dict(cfg), "config_hash": h,
        "config_hash_of": "the generate section (the dataset depends on nothing else)",
        "versions": _versions(),
        "counts": ({"scenes": len(specs), "bscans": len(specs), "shards": len(ranges), "frequencies": 1,
                    "samples_per_trace": cfg.walls.n_samples, **counts} if wall else
                   {"scenes": len(specs), "bscans": len(specs) * len(cfg.generate.frequencies),
                    "shards": len(ranges), "frequencies": len(cfg.generate.frequencies),
                    "traces_per_bscan": cfg.generate.n_traces, "samples_per_trace": cfg.generate.n_samples,
                    **counts, "truth_boxes_inside_line": card.box_coverage(scenes_dir, len(ranges))}),
        "checksums": {"shards": {shards.shard_name(k): index["shards"][shards.shard_name(k)]["sha256"]
                                 for k in range(len(ranges))},
                      SCENES_CSV: sha256_of(csv_path)},
        "cost": cost,
        "timings": {**run_info, "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    "wall_seconds": round(summary.wall_seconds, 3)},
    }
    if wall:
        walls.write_wall_card(scenes_dir / CARD, cfg, specs, manifest)
        _plot_wall_examples(scenes_dir, scenes_dir / EXAMPLES_PNG)
    else:
        card.write_card(scenes_dir / CARD, cfg, specs, manifest)
        card.plot_examples(scenes_dir, specs, cfg.generate, scenes_dir / EXAMPLES_PNG)
    manifest["checksums"][CARD] = sha256_of(scenes_dir / CARD)
    path = save_json(scenes_dir / MANIFEST, manifest)
    return path


def format_summary(s: GenerateSummary) -> str:
    """The lines the CLI prints at the end of a run."""
    lines = []
    done = "complete" if s.complete else "incomplete"
    lines.append(f"{s.scenes_dir}: {s.n_scenes} scenes, {s.n_bscans} B-scans in {s.n_shards} shard(s), {done}; "
                 f"this run: {len(s.computed)} shard(s) simulated, {len(s.kept)} kept, {len(s.redone)} redone, "
                 f"{s.wall_seconds:.1f} s")
    if s.seconds_per_scene is not None:
        lines.append(f"cost per scene: {s.seconds_per_scene:.2f} s engine time, "
                     f"{s.cell_updates_per_scene:.3g} cell updates"
                     + (f" ({s.cells_per_second / 1e6:.0f} Mcells/s)" if s.cells_per_second else ""))
    p = s.paper_estimate
    if p:
        cpu = f"{p['cpu_hours']:.1f} h on this machine's CPU" if "cpu_hours" in p else "CPU time unknown"
        lines.append(f"paper preset estimate ({p['bscans']} B-scans, {p['cell_updates']:.3g} cell updates): {cpu}, "
                     f"{p['gpu_hours']:.1f} h on one GPU at an assumed "
                     f"{p['assumed_gpu_cells_per_second'] / 1e9:.0f} Gcells/s")
    if s.manifest:
        lines.append(f"manifest: {s.manifest}")
    return "\n".join(lines)


def _plot_wall_examples(scenes_dir: str | Path, out: str | Path, n: int = 4) -> Path:
    """A figure of ``n`` rendered wall lines with their label boxes (steel red, pipe green)."""
    from matplotlib.patches import Rectangle

    from pipelines.artefacts import save_png
    from pipelines.detector.render import render_record
    from pipelines.generate.walls import wall_records
    from pipelines.plotting import new_figure

    recs = wall_records(scenes_dir)[:n]
    fig = new_figure(10, 2.6 * max(1, len(recs)))
    axes = np.atleast_1d(fig.subplots(max(1, len(recs)), 1))
    for k, (ax, r) in enumerate(zip(axes, recs)):
        img, boxes, classes = render_record(r["traces"], r["spacing"], r["dt"], r["boxes_m"], r["classes"],
                                            np.random.default_rng(k))
        ax.imshow(img, cmap="gray", vmin=0, vmax=255, aspect="auto", interpolation="nearest")
        for b, c in zip(boxes, classes):
            ax.add_patch(Rectangle((b[0], b[1]), b[2] - b[0], b[3] - b[1], fill=False,
                                   color="tab:red" if c == 0 else "tab:green", lw=1))
        ax.set_title(f"wall scene {r['scene_id']} ({r['split']}): {len(boxes)} label boxes "
                     "(steel red, pipe green)", fontsize=8)
        ax.set_ylabel("row")
    axes[-1].set_xlabel("column")
    fig.tight_layout()
    return save_png(fig, out, dpi=100)
