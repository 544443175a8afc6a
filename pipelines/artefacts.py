"""Artefact I/O shared by every stage: atomic writes and safe loads with clear errors."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


class ArtefactError(RuntimeError):
    """An artefact that is missing, unreadable, corrupt or from an incompatible run."""


def _atomic_target(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would hide shared artefacts from others
    return Path(tmp)


def save_npz(path: str | Path, compress: bool = False, **arrays: Any) -> Path:
    """Write arrays to ``path`` (.npz; ``compress``: deflated) atomically: a reader never sees a
    half-written file."""
    path = Path(path)
    tmp = _atomic_target(path)
    try:
        with open(tmp, "wb") as fh:
            (np.savez_compressed if compress else np.savez)(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def save_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    path = Path(path)
    tmp = _atomic_target(path)
    try:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=_jsonable) + "\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def save_png(fig: Any, path: str | Path, **savefig_kwargs: Any) -> Path:
    """Write a matplotlib figure as PNG atomically (temporary file + rename); creates the parent."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        fig.savefig(tmp, format="png", **savefig_kwargs)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _jsonable(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def load_npz(path: str | Path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Load an .npz without pickles; raises ArtefactError naming the file when it is
    missing, truncated or lacks one of ``required``."""
    path = Path(path)
    if not path.exists():
        raise ArtefactError(f"{path}: no such file")
    try:
        # our own handle, closed on every path: np.load(path) leaks its file (a ResourceWarning)
        # when the zip directory of a corrupt file cannot be read
        with open(path, "rb") as fh:
            data = np.load(fh, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise ValueError("it holds a single .npy array, not an .npz archive")
            with data:
                out = {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile/ValueError/OSError on corrupt input
        raise ArtefactError(f"{path}: not a readable .npz file ({exc})") from exc
    missing = [k for k in required if k not in out]
    if missing:
        raise ArtefactError(f"{path}: missing array(s) {', '.join(missing)}")
    return out


def sha256_of(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def config_hash(obj: Any) -> str:
    """Stable hex sha256 of a JSON-ready config (dicts with sorted keys, compact separators)."""
    import hashlib

    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_jsonable)
    return hashlib.sha256(text.encode()).hexdigest()


def package_versions() -> dict[str, str]:
    """Versions of the packages that decide a stage's numbers."""
    import importlib.metadata as md
    import platform

    out = {"python": platform.python_version()}
    for name in ("acgpr", "numpy", "scipy", "torch", "opencv-python-headless", "gymnasium"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            pass
    return out


MANIFEST_NAME = "manifest.json"


def write_stage_manifest(stage_dir: str | Path, stage: str, config: dict, inputs: dict[str, str],
                         outputs: list[str], **extra: Any) -> Path:
    """Record a finished stage: its resolved config and hash, the sha256 of every input
    artefact it read (``inputs``: name -> sha256), the sha256 of its ``outputs`` (file names in
    ``stage_dir``), package versions and any ``extra`` (timings, counts, metrics)."""
    stage_dir = Path(stage_dir)
    manifest = {"stage": stage, "config": config, "config_hash": config_hash(config),
                "inputs": inputs, "outputs": {name: sha256_of(stage_dir / name) for name in outputs},
                "versions": package_versions(), **extra}
    return save_json(stage_dir / MANIFEST_NAME, manifest)


def stage_is_current(stage_dir: str | Path, config: dict, inputs: dict[str, str]) -> bool:
    """True when ``stage_dir`` holds a manifest for the same config and inputs whose outputs
    are all present with their recorded hashes (then the stage can be skipped)."""
    path = Path(stage_dir) / MANIFEST_NAME
    if not path.exists():
        return False
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    if m.get("config_hash") != config_hash(config) or m.get("inputs") != inputs:
        return False
    for name, digest in m.get("outputs", {}).items():
        f = Path(stage_dir) / name
        if not f.exists() or sha256_of(f) != digest:
            return False
    return True


def read_stage_manifest(stage_dir: str | Path, stage: str, run_hint: str) -> dict:
    """The manifest of an upstream stage, or ArtefactError telling which command makes it."""
    path = Path(stage_dir) / MANIFEST_NAME
    if not path.exists():
        raise ArtefactError(f"{stage_dir}: stage '{stage}' has not been run (no {MANIFEST_NAME}); "
                            f"run `acgpr {stage} {run_hint}` first")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ArtefactError(f"{path}: unreadable manifest ({exc})") from exc
