"""Stage 1, ``acgpr generate``: a dataset of simulated GPR scenes as npz shards.

See :mod:`pipelines.generate.stage` (the stage), :mod:`.shards` (file layout, index,
checked loading), :mod:`.resample` (anti-aliased resampling), :mod:`.executors` (local
processes or Ray) and :mod:`.card` (scenes.csv, dataset card, figures).
"""

from .resample import resample_traces, stored_dt, stored_times
from .shards import find_scene, load_shard, verify_shards
from .stage import GenerateSummary, config_hash, format_summary, run_generate

__all__ = ["GenerateSummary", "config_hash", "find_scene", "format_summary", "load_shard",
           "resample_traces", "run_generate", "stored_dt", "stored_times", "verify_shards"]
