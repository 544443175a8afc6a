"""The dataset library: simulated GPR scenes as npz shards (the stage is
:mod:`pipelines.stages.generate`).

:mod:`.shards` (file layout, index, checked loading), :mod:`.dataset` (a generated dataset,
read), :mod:`.resample` (anti-aliased resampling), :mod:`.executors` (local processes or Ray),
:mod:`.card` (scenes.csv, dataset card, figures) and :mod:`.walls` (the wall family's shards).
"""

from .resample import resample_traces, stored_dt, stored_times
from .shards import find_scene, load_shard, verify_shards

__all__ = ["find_scene", "load_shard", "resample_traces", "stored_dt", "stored_times", "verify_shards"]
