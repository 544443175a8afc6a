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
    return Path(tmp)


def save_npz(path: str | Path, **arrays: Any) -> Path:
    """Write arrays to ``path`` (.npz) atomically: a reader never sees a half-written file."""
    path = Path(path)
    tmp = _atomic_target(path)
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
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
        with np.load(path, allow_pickle=False) as data:
            out = {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile/ValueError/OSError on corrupt input
        raise ArtefactError(f"{path}: not a readable .npz file ({exc})") from exc
    missing = [k for k in required if k not in out]
    if missing:
        raise ArtefactError(f"{path}: missing array(s) {', '.join(missing)}")
    return out
