"""The detector's model file: an .npz of float32 arrays (batch norm folded into the
convolutions, :func:`pipelines.detector.numpy_net.export_weights`) plus ``meta``, a JSON
string: ``format`` "acgpr-detector", ``version``, ``classes``, ``score_threshold`` (the
default operating point, chosen on P-GPR val), ``width`` (decoder channels), ``stride``,
``image_rows``, ``box_head`` ("centre" when absent, :mod:`.network`), ``background_plane``
(the input's second plane, False when absent) and the training summary. Loads with ``allow_pickle=False``; anything else
(another npz, a torch checkpoint, a truncated file) is refused with one sentence naming it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipelines.artefacts import ArtefactError, load_npz, save_npz

__all__ = ["DetectorModel", "save_detector", "load_detector", "shipped_model_path", "FORMAT", "VERSION"]

FORMAT = "acgpr-detector"
VERSION = 1
MODELS_DIR = Path(__file__).with_name("models")
SHIPPED = "pgpr_centernet.npz"


@dataclass(frozen=True)
class DetectorModel:
    """Weights (name -> float32 array) and the meta dict of the module doc; ``path`` read from."""

    weights: dict
    meta: dict
    path: Path | None = None

    @property
    def classes(self) -> tuple[str, ...]:
        return tuple(self.meta["classes"])

    @property
    def score_threshold(self) -> float:
        return float(self.meta["score_threshold"])


def shipped_model_path() -> Path:
    """The fine-tuned P-GPR model the package carries (its card beside it)."""
    return MODELS_DIR / SHIPPED


def save_detector(path: str | Path, weights: dict, meta: dict) -> Path:
    """Write a model file (atomic)."""
    meta = {"format": FORMAT, "version": VERSION, **meta}
    return save_npz(path, meta=np.str_(json.dumps(meta, sort_keys=True)),
                    **{f"w:{k}": np.asarray(v, dtype=np.float32) for k, v in weights.items()})


def load_detector(path: str | Path | None = None) -> DetectorModel:
    """Read a model file (default: the shipped one); ArtefactError naming the file otherwise."""
    from .layout import BOX_HEADS
    from .numpy_net import BLOCKS, LATERALS

    p = Path(path) if path is not None else shipped_model_path()
    if not p.is_file():
        raise ArtefactError(f"{p}: no such detector model file" + ("" if path is not None else
                            " (the package's shipped model is missing: reinstall acgpr)"))
    if p.suffix.lower() != ".npz":
        raise ArtefactError(f"{p}: not an acgpr detector model (expected an .npz written by acgpr train-detector)")
    data = load_npz(p)
    try:
        meta = json.loads(str(data["meta"]))
        ok = isinstance(meta, dict) and meta.get("format") == FORMAT
    except (KeyError, ValueError):
        ok = False
    if not ok:
        raise ArtefactError(f"{p}: not an acgpr detector model (no '{FORMAT}' meta); pass a file written by "
                            "acgpr train-detector")
    if meta.get("version") != VERSION:
        raise ArtefactError(f"{p}: detector model version {meta.get('version')}, this acgpr reads {VERSION}")
    weights = {k[2:]: v for k, v in data.items() if k.startswith("w:")}
    box_head = meta.get("box_head", "centre")
    if box_head not in BOX_HEADS:
        raise ArtefactError(f"{p}: unknown box head {box_head!r} (this acgpr reads {', '.join(BOX_HEADS)})")
    heads = ("heatmap",) + BOX_HEADS[box_head]
    need = [f"{n}.{s}" for n, _ in BLOCKS for s in "wb"] + [f"{n}.{s}" for n in LATERALS + heads for s in "wb"]
    missing = [k for k in need if k not in weights]
    if missing:
        raise ArtefactError(f"{p}: detector model lacks weights {', '.join(missing[:4])}")
    k = len(meta.get("classes", ()))
    if weights["heatmap.w"].shape[0] != k or k == 0:
        raise ArtefactError(f"{p}: the heatmap head has {weights['heatmap.w'].shape[0]} classes, the meta {k}")
    return DetectorModel(weights, meta, p)
