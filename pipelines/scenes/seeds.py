"""Seeded random streams of a scene: one independent, reproducible stream per purpose.

Every random choice of a scene (pavement thicknesses, rough profile, troughs, grass, fractal
soil) comes from ``scene_rng(seed, purpose, ...)``: a numpy Generator seeded by
``SeedSequence([seed, crc32(purpose), *extra])``. Streams for different purposes are
independent, and a stream does not change when another module draws more or fewer numbers.
"""

from __future__ import annotations

import zlib

import numpy as np


def _word(tag: object) -> int:
    if isinstance(tag, (int, np.integer)) and not isinstance(tag, bool):
        if tag < 0:
            raise ValueError(f"seed words must be >= 0 (got {tag})")
        return int(tag)
    return zlib.crc32(str(tag).encode())


def scene_rng(seed: int, purpose: str, *extra: object) -> np.random.Generator:
    """A Generator for one purpose of the scene with ``seed`` (extra words refine it)."""
    return np.random.default_rng(np.random.SeedSequence([_word(seed), _word(purpose),
                                                         *(_word(e) for e in extra)]))


def scene_int_seed(seed: int, purpose: str, *extra: object) -> int:
    """A 31-bit integer seed (for functions that take an int seed) for one purpose."""
    return int(scene_rng(seed, purpose, *extra).integers(0, 2**31 - 1))
