"""Build and load the roofline micro-benchmark (roofline.c) the way the FDTD kernel is built:
the same flags (:data:`pipelines.physics.native.FLAGS`), compiled once into the cache
directory and loaded with ctypes (:mod:`pipelines.native_build`)."""

from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path

from pipelines.native_build import load_library

from . import FLAGS

SOURCE = Path(__file__).with_name("roofline.c")


@lru_cache(maxsize=1)
def load_roofline() -> ctypes.CDLL | None:
    """The library with ``acgpr_roof_stream``, ``acgpr_roof_peak`` and
    ``acgpr_roof_peak_flops_per_iter`` (argument types set), or None when it cannot be built."""
    lib = load_library(SOURCE, FLAGS)
    if lib is None:
        return None
    i, lg, f, d = ctypes.c_int, ctypes.c_long, ctypes.c_float, ctypes.c_double
    lib.acgpr_roof_stream.argtypes = [lg, i, i, i, f, ctypes.POINTER(d)]
    lib.acgpr_roof_stream.restype = i
    lib.acgpr_roof_peak.argtypes = [lg, i, i, f, f, ctypes.POINTER(f)]
    lib.acgpr_roof_peak.restype = d
    lib.acgpr_roof_peak_flops_per_iter.argtypes = [i]
    lib.acgpr_roof_peak_flops_per_iter.restype = i
    return lib
