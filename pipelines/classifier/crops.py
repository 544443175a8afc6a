"""Cut an RoI out of a B-scan and turn it into the classifier's 64 x 64 grayscale input."""

from __future__ import annotations

import cv2
import numpy as np

CROP_SIZE = 64


def to_grayscale(bscan: np.ndarray) -> np.ndarray:
    """Map amplitudes to [0, 1] symmetrically about zero (0.5 = no signal), as a GPR display
    does: x / (2 max|x|) + 0.5. Keeps the polarity of reflections. float32, same shape."""
    x = np.asarray(bscan, dtype=np.float32)
    peak = float(np.abs(x).max())
    if peak == 0.0:
        return np.full_like(x, 0.5)
    return x / (2.0 * peak) + 0.5


def roi_crop(bscan: np.ndarray, box: tuple[int, int, int, int] | None, size: int = CROP_SIZE) -> np.ndarray:
    """The RoI ``box`` = (trace0, sample0, trace1, sample1) (exclusive ends) of ``bscan``
    (n_traces, n_samples), normalised with :func:`to_grayscale` and resized to (size, size)
    with time down the rows (image convention). ``box=None`` uses the whole B-scan."""
    x = np.asarray(bscan, dtype=np.float32)
    if box is not None:
        t0, s0, t1, s1 = (int(v) for v in box)
        if not (0 <= t0 < t1 <= x.shape[0] and 0 <= s0 < s1 <= x.shape[1]):
            raise ValueError(f"box {box} is outside the B-scan of shape {x.shape}")
        x = x[t0:t1, s0:s1]
    img = to_grayscale(x).T  # rows = time, columns = traces
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA).astype(np.float32)
