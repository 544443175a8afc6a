"""Read a B-scan from any file ``acgpr detect`` accepts, as the roi convention wants it:
float32 (n_traces, n_samples), traces along axis 0 and time along axis 1, plus its sample
interval dt (s; None where the file does not say) and the kind of source.

Sources (:func:`load_bscan` picks by content and suffix):

- ``"simulate"``: an ``acgpr simulate`` output .npz (``traces`` (n_traces, iterations), ``dt``);
- ``"shard"``: a generated dataset: a shard .npz or a scenes directory, with a scene index
  and a frequency index (:func:`pipelines.generate.shards.find_scene` checks the shard);
- ``"gprmax"``: a gprMax output file (.out/.h5/.hdf5, HDF5): ``rxs/rx1/Ez`` with the file's
  ``dt`` attribute; a single A-scan (Ez of shape (iterations,)) is one trace, a merged B-scan
  (gprMax's ``outputfiles_merge``: Ez of shape (iterations, n_traces)) is transposed to
  (n_traces, iterations). Needs h5py, the ``gprmax`` extra. An .npz of gprMax arrays
  (``Ez``, ``dt``, as in ``shared/reference/gprmax``) is read the same way;
- ``"image"``: a grayscale B-scan picture (PNG, JPG, BMP, TIFF; colour is converted to gray),
  rows = time and columns = traces, as P-GPR stores its B-scans. See :func:`image_to_bscan`
  for how gray levels become amplitudes. An image carries no time axis: dt is None.

Every problem with the file (missing, unreadable, corrupt, unsupported, wrong shape, NaN)
raises one :class:`~pipelines.artefacts.ArtefactError` that names it; a bad scene or
frequency index raises :class:`~pipelines.config.ConfigError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from pipelines.artefacts import ArtefactError, load_npz
from pipelines.vocabulary import IMAGE_SUFFIXES

from .picture import decode_image

__all__ = ["load_bscan", "image_to_bscan", "GPRMAX_SUFFIXES", "GPRMAX_EXTRA_HINT"]

GPRMAX_SUFFIXES = (".out", ".h5", ".hdf5")
GPRMAX_EXTRA_HINT = 'pip install "acgpr[gprmax]"'
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_ZIP_SIGNATURE = b"PK"

Kind = Literal["simulate", "shard", "gprmax", "image"]


def load_bscan(
    path: str | Path,
    index: int | None = None,
    freq: int | None = None,
    image_zero: Literal["global", "row"] = "global",
) -> tuple[np.ndarray, float | None, str]:
    """Read one B-scan from ``path``; returns (bscan float32 (n_traces, n_samples), dt in s or
    None, kind) with kind one of "simulate", "shard", "gprmax", "image" (module doc).

    index, freq: scene index (scene_id) and frequency index, for a generated dataset only
    (defaults: the shard's first scene, or scene 0 of a scenes directory, and the middle
    frequency, as ``acgpr show``). image_zero: how an image's gray levels are centred
    (:func:`image_to_bscan`). A gprMax A-scan comes back as one trace, shape (1, iterations).
    """
    path = Path(path)
    if not path.exists():
        raise ArtefactError(f"{path}: no such file")
    if path.is_dir():
        return _load_shard(path, index, freq)
    head = _head(path)
    suffix = path.suffix.lower()
    if suffix == ".npz" or head.startswith(_ZIP_SIGNATURE):
        if {"scene_id", "frequencies"} <= _npz_names(path):
            return _load_shard(path, index, freq)
        data = load_npz(path)
        _no_scene_options(path, index, freq)
        if "traces" in data:
            return _from_simulate(path, data), _dt(path, data), "simulate"
        if "Ez" in data:
            return _from_gprmax_arrays(path, np.asarray(data["Ez"]), None), _dt(path, data), "gprmax"
        raise ArtefactError(f"{path}: an .npz without 'traces' (acgpr simulate) or 'Ez' (gprMax), "
                            f"and not a dataset shard (it holds {', '.join(sorted(data)) or 'nothing'})")
    _no_scene_options(path, index, freq)
    if suffix in GPRMAX_SUFFIXES or head.startswith(_HDF5_SIGNATURE):
        return _load_gprmax(path)
    if suffix in IMAGE_SUFFIXES:
        return _load_image(path, image_zero), None, "image"
    raise ArtefactError(f"{path}: unsupported file type '{suffix or '(no suffix)'}' (expected an acgpr "
                        f"simulate or dataset .npz, a gprMax .out/.h5 file, or a B-scan image "
                        f"{'/'.join(s[1:] for s in IMAGE_SUFFIXES)})")


def _head(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(8)
    except OSError as exc:
        raise ArtefactError(f"{path}: cannot be read ({exc.strerror or exc})") from exc


def _npz_names(path: Path) -> set[str]:
    try:  # our own handle, closed on every path (np.load(path) leaks it on a corrupt zip)
        with open(path, "rb") as fh:
            z = np.load(fh, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ValueError("it holds a single .npy array, not an .npz archive")
            with z:
                return set(z.files)
    except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError on corrupt input
        raise ArtefactError(f"{path}: not a readable .npz file ({exc})") from exc


def _option_error(message: str) -> Exception:
    """A ConfigError (a bad --index / --freq), its settings layer imported only when one is raised:
    ``acgpr detect`` reads pictures through this module and has no other use for the settings."""
    from pipelines.config import ConfigError

    return ConfigError(message)


def _no_scene_options(path: Path, index: int | None, freq: int | None) -> None:
    if index is not None or freq is not None:
        raise _option_error(f"--index/--freq select a scene of a generated dataset; {path} is not a dataset "
                            f"shard or scenes directory")


def _dt(path: Path, data: dict) -> float:
    if "dt" not in data:
        raise ArtefactError(f"{path}: no 'dt' (sample interval) in the file")
    try:
        dt = float(np.asarray(data["dt"]).reshape(()))
    except (TypeError, ValueError) as exc:
        raise ArtefactError(f"{path}: 'dt' is not one number (shape {np.shape(data['dt'])})") from exc
    if not (np.isfinite(dt) and dt > 0):
        raise ArtefactError(f"{path}: 'dt' = {dt} is not a positive sample interval")
    return dt


def _checked(path: Path, b: np.ndarray, what: str) -> np.ndarray:
    if b.dtype.kind not in "fiu":
        raise ArtefactError(f"{path}: {what} has dtype {b.dtype}, expected real numbers")
    if b.ndim != 2 or b.shape[0] < 1 or b.shape[1] < 2:
        raise ArtefactError(f"{path}: {what} has shape {b.shape}, expected (n_traces, n_samples)")
    out = np.ascontiguousarray(b, dtype=np.float32)
    if not np.all(np.isfinite(out)):
        raise ArtefactError(f"{path}: {what} holds NaN or infinite values")
    return out


def _from_simulate(path: Path, data: dict) -> np.ndarray:
    t = np.asarray(data["traces"])
    if t.ndim == 1:  # one trace written as a flat array
        t = t[None, :]
    return _checked(path, t, "'traces'")


def _load_shard(path: Path, index: int | None, freq: int | None) -> tuple[np.ndarray, float, str]:
    from pipelines.generate.shards import find_scene, load_shard

    if index is None:
        index = 0 if path.is_dir() else int(load_shard(path)["scene_range"][0])
    try:
        shard, data, pos = find_scene(path, int(index))
    except ArtefactError as exc:
        if "out of range" in str(exc) or "is not in this shard" in str(exc):
            raise _option_error(f"--index {index}: {exc}") from None
        raise
    n_freq = int(data["traces"].shape[1])
    k = n_freq // 2 if freq is None else int(freq)
    if not 0 <= k < n_freq:
        raise _option_error(f"--freq {k} is out of range: {shard} has {n_freq} frequencies (0 to {n_freq - 1})")
    return _checked(shard, np.asarray(data["traces"][pos, k]), f"scene {index} traces"), _dt(shard, data), "shard"


def _from_gprmax_arrays(path: Path, ez: np.ndarray, iterations: int | None) -> np.ndarray:
    """gprMax's Ez: (iterations,) for an A-scan, (iterations, n_traces) for a merged B-scan."""
    ez = np.asarray(ez)
    if ez.ndim == 1:
        return _checked(path, ez[None, :], "Ez")
    if ez.ndim == 2:
        if iterations is not None and ez.shape[1] == iterations and ez.shape[0] != iterations:
            return _checked(path, ez, "Ez")  # already (n_traces, iterations)
        return _checked(path, ez.T, "Ez")
    raise ArtefactError(f"{path}: Ez has shape {ez.shape}, expected (iterations,) or (iterations, n_traces)")


def _load_gprmax(path: Path) -> tuple[np.ndarray, float, str]:
    try:
        import h5py
    except ImportError:
        raise ArtefactError(f"{path}: reading gprMax output files needs h5py, which is not installed; "
                            f"install the optional extra: {GPRMAX_EXTRA_HINT}") from None
    try:
        with h5py.File(path, "r") as f:
            rxs = f.get("rxs")
            if not isinstance(rxs, h5py.Group) or not len(rxs):
                raise ArtefactError(f"{path}: no receivers (group 'rxs') in the file: not a gprMax output file?")
            name = "rx1" if "rx1" in rxs else sorted(rxs)[0]
            rx = rxs[name]
            if not isinstance(rx, h5py.Group) or "Ez" not in rx:
                have = ", ".join(sorted(rx)) if isinstance(rx, h5py.Group) else "nothing"
                raise ArtefactError(f"{path}: receiver '{name}' has no Ez output (it has {have})")
            ez = np.asarray(rx["Ez"][()])
            attrs = {k: np.asarray(v) for k, v in f.attrs.items()}
    except ArtefactError:
        raise
    except Exception as exc:  # OSError (not HDF5, truncated), KeyError, ...
        raise ArtefactError(f"{path}: not a readable gprMax output file ({exc})") from exc
    iterations = int(attrs["Iterations"]) if "Iterations" in attrs and attrs["Iterations"].size == 1 else None
    return _from_gprmax_arrays(path, ez, iterations), _dt(path, attrs), "gprmax"


def _load_image(path: Path, zero: str) -> np.ndarray:
    import cv2

    img = decode_image(path)
    if img.ndim == 3:
        code = {3: cv2.COLOR_BGR2GRAY, 4: cv2.COLOR_BGRA2GRAY}.get(img.shape[2])
        img = cv2.cvtColor(img, code) if code is not None else img[..., 0]
    if img.ndim != 2 or min(img.shape) < 2:
        raise ArtefactError(f"{path}: image of shape {img.shape} is not a B-scan (need at least 2 x 2 pixels)")
    return _checked(path, image_to_bscan(img, zero), "the image")


def image_to_bscan(img: np.ndarray, zero: Literal["global", "row"] = "global") -> np.ndarray:
    """Gray levels (rows = time, columns = traces) -> amplitudes, float32 (n_traces, n_samples).

    The image's zero level is subtracted and the result divided by its largest |value|, so
    amplitudes are in [-1, 1] (an image of one gray level gives zeros).

    zero="global" (default): the zero level is the median gray of the whole image. Field
    software and P-GPR export a B-scan through one linear gray map for the whole picture
    (mid-gray = no signal), and most of a B-scan is near-zero background, so the global
    median estimates that map's zero without changing the data: the direct wave and flat
    layers stay, as they are in the simulated B-scans the detector and classifier were
    calibrated on, and the detector's own preprocessing (mean-trace background removal)
    treats them exactly as it does in simulation. zero="row" subtracts each row's (time
    sample's) median across traces instead: a robust background removal that deletes the
    direct wave and every flat band before the detector sees the image; it is offered for
    images whose gray map drifts with time (e.g. a display gain), but with the default
    preprocessing it removes the background twice.
    """
    g = np.asarray(img, dtype=np.float64)
    if g.ndim != 2:
        raise ValueError(f"an image B-scan must be 2-D (rows = time, columns = traces), got shape {g.shape}")
    if zero == "global":
        x = g - np.median(g)
    elif zero == "row":
        x = g - np.median(g, axis=1, keepdims=True)
    else:
        raise ValueError(f"image zero must be 'global' or 'row', got {zero!r}")
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak > 0:
        x = x / peak
    return np.ascontiguousarray(x.T, dtype=np.float32)
