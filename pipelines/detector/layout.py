"""Constants of the detector's input and output grids (torch-free, shared by the network, the
numpy forward pass and inference): output stride, padding multiple, image height, and the
input normalisation."""

from __future__ import annotations

import numpy as np

STRIDE = 4
STRIDE_MAX = 32
IMAGE_ROWS = 256
#: P-GPR's acquisition, the geometry the shipped model was trained on.
TRAINED_FREQUENCY = 1.6e9
TRAINED_WINDOW = 8e-9
TRAINED_COLUMN_SPACING = 0.0014
#: The row where P-GPR's direct wave lies (its strongest row, the median over its images: 28.5 and
#: 30 for train's two devices, 29 for val's), where a B-scan file's direct wave is brought.
TRAINED_DIRECT_WAVE_ROW = 29
#: The box heads' output layers, by the network's ``box_head`` (:mod:`.network`).
BOX_HEADS = {"centre": ("size", "offset"), "dense": ("ltrb",), "dense_iou": ("ltrb", "iou")}
#: Output channels of each box-head layer.
HEAD_CHANNELS = {"size": 2, "offset": 2, "ltrb": 4, "iou": 1}


def normalise_image(u8: np.ndarray) -> np.ndarray:
    """uint8 (or 0-255 float) image -> float32 centred on mid-gray, 64 gray levels per unit."""
    return (np.asarray(u8, dtype=np.float32) - 128.0) / 64.0


def input_planes(u8: np.ndarray, background_plane: bool = False) -> np.ndarray:
    """The network's input planes (C, rows, columns) float32 of one uint8 image (rows, columns):
    plane 0 :func:`normalise_image`; with ``background_plane`` a second plane, each row minus its
    median along the line (the flat reflections removed, hyperbolas kept), on the same scale."""
    x = normalise_image(u8)
    if not background_plane:
        return x[None]
    return np.stack([x, x - np.median(x, axis=1, keepdims=True)]).astype(np.float32)


def pad_planes(planes: np.ndarray, width: int) -> np.ndarray:
    """Planes (C, rows, columns) padded on the right to ``width`` columns: plane 0 with its median
    (the image's mid-gray), the background plane with 0."""
    c, h, w = planes.shape
    if w >= width:
        return planes
    out = np.zeros((c, h, width), dtype=np.float32)
    out[:, :, :w] = planes
    out[0, :, w:] = np.median(planes[0])
    return out
