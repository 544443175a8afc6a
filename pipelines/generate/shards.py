"""Shard layout of a generated dataset, its index (``shards.json``) and checked loading.

Scenes are split by scene index into fixed shards of ``shard_size`` scenes: shard ``k``
holds scenes ``[k * shard_size, min((k + 1) * shard_size, n_scenes))`` and is the file
``scenes/shard-{k:05d}.npz``. A shard holds, for its ``n`` scenes and ``F`` frequencies:

- ``traces``: (n, F, n_traces, n_samples) in ``store_dtype``, Ez resampled to the stored axis;
- every :class:`~pipelines.scenes.spec.SceneSpec` field of its world under its own name, shape
  (n,) (strings as fixed-width unicode, so ``allow_pickle=False`` loads them): the paper
  world's fields in every shard, the utilities world's (wall, fill level, cage) only there;
- ``truth_<field>``: every field of the scene module's RoI ground truth, shape (n, F, ...);
- ``dt_native``, ``iterations_native``, ``dx_native``, ``cells_native``, ``cell_updates``: (n, F),
  the engine's grid and cost of each B-scan; ``src_positions``, ``rx_positions``: (n, F, n_traces, 2);
- ``window_native`` (n, F), only under ``generate.window_rule = "pipe"``: the time each B-scan was
  simulated (s); its stored samples after that time are zero (pipelines.scenes.window);
- ``frequencies`` (F,), ``dt`` (stored sample interval), ``time_window``, ``scene_range`` (2,),
  ``shard_index``, ``config_hash``, ``format_version``.

Measured wall-clock costs are not in the shard (they differ from run to run, and a shard's
bytes must not): they are in ``shards.json`` and the manifest.

Files are written deterministically (fixed zip timestamps, no compression, sorted members)
and atomically (temporary ``.shard-*.part`` file, fsync, rename), so equal content gives an
equal sha256 and no reader ever sees half a shard. Each completed shard's sha256 and size are
recorded in ``shards.json`` (atomic replace under a file lock, so ``--shard K/N`` processes
can share a run directory); a shard on disk that is missing from the index, or whose size
or hash differ from it, is not complete.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..artefacts import ArtefactError, load_npz, save_json, sha256_of
from ..config import ConfigError
from ..scenes.spec import PAPER_FIELDS, UTILITY_FIELDS

FORMAT_VERSION = 2
INDEX_NAME = "shards.json"
LOCK_NAME = ".shards.lock"
SHARD_RE = re.compile(r"^shard-(\d{5,})\.npz$")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

#: Scene fields every shard holds; :data:`OPTIONAL_SPEC_FIELDS` are read where a shard has them.
SPEC_FIELDS: tuple[str, ...] = PAPER_FIELDS
OPTIONAL_SPEC_FIELDS: tuple[str, ...] = UTILITY_FIELDS
SHARD_KEYS: tuple[str, ...] = ("traces", "frequencies", "dt", "time_window", "scene_range",
                               "shard_index", "config_hash", "format_version", "dt_native",
                               "cell_updates") + SPEC_FIELDS


def shard_name(k: int) -> str:
    return f"shard-{k:05d}.npz"


def shard_ranges(n_scenes: int, shard_size: int) -> list[tuple[int, int]]:
    """Scene index ranges ``[lo, hi)`` of the shards."""
    if shard_size < 1:
        raise ConfigError(f"generate.shard_size must be at least 1 (got {shard_size})")
    return [(lo, min(lo + shard_size, n_scenes)) for lo in range(0, n_scenes, shard_size)]


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"K/N"`` (1-based) -> (K, N); None stays None; ConfigError otherwise."""
    if text is None or text == "":
        return None
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if not m or not 1 <= int(m.group(1)) <= int(m.group(2)):
        raise ConfigError(f"--shard must be K/N with 1 <= K <= N (got '{text}')")
    return int(m.group(1)), int(m.group(2))


def select_shards(n_shards: int, shard: tuple[int, int] | None) -> list[int]:
    """The shards job ``K`` of ``N`` does: every N-th, starting at K - 1 (all when None)."""
    if shard is None:
        return list(range(n_shards))
    k, n = shard
    return [s for s in range(n_shards) if s % n == k - 1]


# --- deterministic, atomic writes -----------------------------------------------------------

def write_npz(path: str | Path, arrays: dict[str, Any]) -> Path:
    """Write ``arrays`` as an uncompressed .npz whose bytes depend only on the arrays
    (fixed member timestamps, sorted members), atomically: temp file, fsync, rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as fh:
            with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
                for name in sorted(arrays):
                    info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                    info.compress_type = zipfile.ZIP_STORED
                    info.external_attr = 0o644 << 16
                    with zf.open(info, "w", force_zip64=True) as member:
                        np.lib.format.write_array(member, np.asarray(arrays[name]), allow_pickle=False)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def remove_partial_files(scenes_dir: Path, shard_indices: list[int]) -> list[Path]:
    """Delete leftover temporary files of these shards (from an interrupted write)."""
    removed = []
    for k in shard_indices:
        for p in scenes_dir.glob(f".{shard_name(k)}.*.part"):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


# --- the index ------------------------------------------------------------------------------

@contextlib.contextmanager
def index_lock(scenes_dir: Path) -> Iterator[None]:
    """An exclusive lock on the run's index (processes of one run directory share it)."""
    scenes_dir.mkdir(parents=True, exist_ok=True)
    with open(scenes_dir / LOCK_NAME, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def read_index(scenes_dir: Path) -> dict | None:
    """The parsed ``shards.json``, or None when there is none; ArtefactError when unreadable."""
    path = Path(scenes_dir) / INDEX_NAME
    if not path.exists():
        return None
    try:
        index = json.loads(path.read_text())
        if not isinstance(index, dict) or not isinstance(index.get("shards"), dict):
            raise ValueError("no 'shards' table")
    except (ValueError, UnicodeDecodeError) as exc:
        raise ArtefactError(f"{path}: not a valid shard index ({exc}); rerun with --force") from None
    return index


def new_index(config_hash: str, n_scenes: int, shard_size: int, n_shards: int) -> dict:
    return {"format": FORMAT_VERSION, "config_hash": config_hash, "n_scenes": n_scenes,
            "shard_size": shard_size, "n_shards": n_shards, "shards": {}}


def init_index(scenes_dir: Path, config_hash: str, n_scenes: int, shard_size: int,
               n_shards: int, reset: bool = False) -> dict:
    """Create ``shards.json`` unless a matching one exists (``reset`` replaces it)."""
    with index_lock(scenes_dir):
        index = None if reset else read_index(scenes_dir)
        if index is None:
            index = new_index(config_hash, n_scenes, shard_size, n_shards)
            save_json(Path(scenes_dir) / INDEX_NAME, index)
        return index


def record_shard(scenes_dir: Path, name: str, record: dict | None) -> dict:
    """Set (or with None remove) one shard's record in ``shards.json``, atomically."""
    with index_lock(scenes_dir):
        index = read_index(scenes_dir)
        if index is None:
            raise ArtefactError(f"{Path(scenes_dir) / INDEX_NAME}: the shard index vanished during the run")
        if record is None:
            index["shards"].pop(name, None)
        else:
            index["shards"][name] = record
        save_json(Path(scenes_dir) / INDEX_NAME, index)
        return index


def shard_problem(scenes_dir: Path, name: str, record: dict | None, full: bool = True) -> str | None:
    """Why shard ``name`` is not complete and intact, or None when it is (``full=False``
    checks presence and size only, not the sha256)."""
    path = Path(scenes_dir) / name
    if not path.exists():
        return "missing" if record else None
    if record is None:
        return "not recorded as complete in shards.json (an interrupted run?)"
    size = path.stat().st_size
    if size != record.get("bytes"):
        return f"truncated or overwritten ({size} bytes, {record.get('bytes')} recorded)"
    if full and sha256_of(path) != record.get("sha256"):
        return "corrupt (its sha256 differs from the one recorded in shards.json)"
    return None


def verify_shards(scenes_dir: str | Path, full: bool = True) -> list[tuple[str, str]]:
    """(name, problem) for every shard of a run directory that is not complete and intact
    (``full=False``: recorded, present and of the recorded size; no hashing)."""
    scenes_dir = Path(scenes_dir)
    index = read_index(scenes_dir)
    if index is None:
        raise ArtefactError(f"{scenes_dir / INDEX_NAME}: no such file (not a generated scenes directory?)")
    bad = []
    for k in range(int(index["n_shards"])):
        name = shard_name(k)
        rec = index["shards"].get(name)
        problem = shard_problem(scenes_dir, name, rec, full) if rec else "missing"
        if problem:
            bad.append((name, problem))
    return bad


# --- reading --------------------------------------------------------------------------------

def load_shard(path: str | Path, verify: bool = True) -> dict[str, np.ndarray]:
    """Load one shard without pickles, checking it against ``shards.json`` beside it (when
    ``verify`` and the index exists) and checking its shapes; ArtefactError names the file."""
    path = Path(path)
    if verify and path.exists():
        index = read_index(path.parent)
        if index is not None:
            problem = shard_problem(path.parent, path.name, index["shards"].get(path.name))
            if problem:
                raise ArtefactError(f"{path}: {problem}")
    data = load_npz(path, required=("traces", "scene_id", "config_hash", "format_version"))
    if "family" in data and str(data["family"]) == "wall":
        return _check_wall_shard(path, data)
    missing = [k for k in SHARD_KEYS if k not in data]
    if missing:
        raise ArtefactError(f"{path}: not a complete acgpr shard (missing {', '.join(missing[:5])})")
    traces = data["traces"]
    n = int(data["scene_id"].shape[0]) if data["scene_id"].ndim == 1 else -1
    if traces.ndim != 4 or n != traces.shape[0] or traces.shape[1] != data["frequencies"].shape[0]:
        raise ArtefactError(f"{path}: inconsistent shard (traces {traces.shape}, "
                            f"{data['scene_id'].shape} scene ids, {data['frequencies'].shape} frequencies)")
    if traces.dtype not in (np.float16, np.float32):
        raise ArtefactError(f"{path}: traces have dtype {traces.dtype} (expected float16 or float32)")
    for key in SPEC_FIELDS + tuple(k for k in OPTIONAL_SPEC_FIELDS if k in data):
        if data[key].shape != (n,):
            raise ArtefactError(f"{path}: '{key}' has shape {data[key].shape}, expected ({n},)")
    return data


def _check_wall_shard(path: Path, data: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Shapes of a wall-family shard (pipelines.generate.walls)."""
    from pipelines.scenes.walls import SCALAR_FIELDS

    needed = ("n_traces", "n_boxes", "box_label", "box_x0", "box_x1", "box_t0", "box_t1", "dt") + SCALAR_FIELDS
    missing = [k for k in needed if k not in data]
    if missing:
        raise ArtefactError(f"{path}: not a complete wall shard (missing {', '.join(missing[:5])})")
    n = int(data["scene_id"].shape[0]) if data["scene_id"].ndim == 1 else -1
    tr = data["traces"]
    if tr.ndim != 3 or tr.shape[0] != n or data["box_label"].shape[0] != n:
        raise ArtefactError(f"{path}: inconsistent wall shard (traces {tr.shape}, {data['scene_id'].shape} scene ids)")
    if np.any(data["n_traces"] > tr.shape[1]) or np.any(data["n_boxes"] > data["box_label"].shape[1]):
        raise ArtefactError(f"{path}: wall shard counts exceed its arrays")
    return data


def find_scene(source: str | Path, scene_id: int) -> tuple[Path, dict[str, np.ndarray], int]:
    """The shard holding ``scene_id`` (in a scenes directory or a given shard file), its
    arrays and the scene's position in it."""
    source = Path(source)
    if source.is_dir():
        index = read_index(source)
        if index is None:
            raise ArtefactError(f"{source}: no {INDEX_NAME} (not a generated scenes directory?)")
        n = int(index["n_scenes"])
        if not 0 <= scene_id < n:
            raise ArtefactError(f"{source}: scene index {scene_id} out of range (0 to {n - 1})")
        path = source / shard_name(scene_id // int(index["shard_size"]))
    else:
        path = source
    data = load_shard(path)
    hits = np.flatnonzero(data["scene_id"] == scene_id)
    if hits.size == 0:
        lo, hi = (int(v) for v in data["scene_range"])
        raise ArtefactError(f"{path}: scene {scene_id} is not in this shard (it holds {lo} to {hi - 1})")
    return path, data, int(hits[0])


def shard_names_on_disk(scenes_dir: Path) -> list[str]:
    return sorted(p.name for p in Path(scenes_dir).iterdir() if SHARD_RE.match(p.name))
