"""Read a generated B-scan dataset (``data/<run>/scenes``) lazily, shard by shard.

Downstream stages (build-roi, train-classifier, the survey environment) use this module only;
it checks that the dataset is complete (its manifest exists and vouches for every shard) and
names the stage to run when it is not.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from pipelines.layout import MANIFEST, SCENES_DIR
from pipelines.artefacts import ArtefactError



@dataclass
class BScanRecord:
    """One stored B-scan of one scene at one antenna frequency.

    bscan: float32 (n_traces, n_samples), Ez after resampling; dt: stored sample period (s);
    scene: the SceneSpec fields (str/float/int); truth: the ground-truth arrays for this
    frequency (keys without the ``truth_`` prefix), see ``pipelines.scenes.truth``.
    """

    scene: dict
    freq_index: int
    frequency: float
    bscan: np.ndarray
    dt: float
    truth: dict


class Dataset:
    """A complete generated dataset; ``run_dir`` is ``data/<run>``."""

    def __init__(self, run_dir: str | Path):
        self.run_dir = Path(run_dir)
        self.scenes_dir = self.run_dir / SCENES_DIR
        path = self.scenes_dir / MANIFEST
        if not path.exists():
            raise ArtefactError(f"{self.scenes_dir}: no complete dataset (no {MANIFEST}); run "
                                f"`acgpr generate --run {self.run_dir.name}` first")
        try:
            self.manifest = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ArtefactError(f"{path}: unreadable manifest ({exc})") from exc
        self.manifest_sha256 = hashlib.sha256(path.read_bytes()).hexdigest()
        self.config = self.manifest["config"]
        self.config_hash = self.manifest["config_hash"]
        self.shards = sorted(self.manifest.get("checksums", {}).get("shards", {}))
        if not self.shards:
            raise ArtefactError(f"{path}: the manifest lists no shards")

    @property
    def frequencies(self) -> list[float]:
        return [float(f) for f in self.config["generate"]["frequencies"]]

    def iter_shards(self) -> Iterator[dict[str, np.ndarray]]:
        from pipelines.generate.shards import load_shard

        for name in self.shards:
            yield load_shard(self.scenes_dir / name)

    def records(self, split: str | None = None, freq_index: int | None = None) -> Iterator[BScanRecord]:
        """Every B-scan (optionally of one split and one frequency), shard by shard."""
        from pipelines.generate.shards import OPTIONAL_SPEC_FIELDS, SPEC_FIELDS

        for data in self.iter_shards():
            dt = float(data["dt"])
            truth_keys = [k for k in data if k.startswith("truth_")]
            spec_keys = SPEC_FIELDS + tuple(k for k in OPTIONAL_SPEC_FIELDS if k in data)
            for pos in range(data["scene_id"].shape[0]):
                if split is not None and str(data["split"][pos]) != split:
                    continue
                scene = {k: data[k][pos].item() for k in spec_keys}
                for k in range(data["traces"].shape[1]):
                    if freq_index is not None and k != freq_index:
                        continue
                    yield BScanRecord(scene, k, float(data["frequencies"][k]),
                                      data["traces"][pos, k].astype(np.float32), dt,
                                      {t[6:]: data[t][pos, k] for t in truth_keys})

    def count(self, split: str | None = None) -> int:
        """Number of scenes (of a split)."""
        counts = self.manifest["counts"]
        if split is None:
            return int(counts["scenes"])
        return int(counts.get("per_split", {}).get(split, 0))


def with_dataset_config(cfg, run_dir: str | Path):
    """``cfg`` (a PipelineConfig) with its ``generate`` (and ``walls``) sections replaced by the
    ones the dataset in ``run_dir/scenes`` was generated with, read from its manifest: the
    stages after ``generate`` need no repeated ``--set generate.*``; a dataset recorded before
    the ``scenes`` table existed is the paper world's, whatever the default world is now.
    Unchanged when there is no manifest (the stage then names the command that makes it)."""
    from dataclasses import fields, replace

    from pipelines.config import apply_overrides

    path = Path(run_dir) / SCENES_DIR / MANIFEST
    if not path.exists():
        return cfg
    try:
        recorded = json.loads(path.read_text()).get("config", {})
    except (OSError, ValueError) as exc:
        raise ArtefactError(f"{path}: unreadable manifest ({exc})") from exc
    overrides = {}
    for section in ("generate", "walls"):
        known = {f.name for f in fields(getattr(cfg, section))}
        overrides.update(_flat({k: v for k, v in (recorded.get(section) or {}).items() if k in known}, f"{section}."))
    if recorded.get("generate") and "scenes" not in recorded["generate"]:
        overrides["generate.scenes.materials"] = "paper"  # recorded before the [scenes] table: the paper world
    return apply_overrides(replace(cfg), overrides) if overrides else cfg


def _flat(values: dict, prefix: str) -> dict:
    """Recorded config values as override keys: an embedded table (``generate.scenes``) by its
    fields (``generate.scenes.materials``)."""
    out = {}
    for k, v in values.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out

