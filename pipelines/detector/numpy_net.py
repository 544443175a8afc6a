"""The detector's forward pass in numpy, for inference without importing torch.

:func:`export_weights` folds every batch norm into its convolution (w' = w g / sqrt(v + e),
b' = beta - mean g / sqrt(v + e)) and returns plain float32 arrays keyed by layer name;
:func:`forward` runs :class:`pipelines.detector.network.CenterNet`'s graph on them: 3 x 3
convolutions as one matrix product over the image's 3 x 3 patches (im2col), nearest
upsampling by repetition. Same outputs as the torch model in eval mode, to float32 round-off.
"""

from __future__ import annotations

import numpy as np

__all__ = ["export_weights", "forward", "BLOCKS"]

#: (name, stride) of every conv-bn-relu block in forward order, as in CenterNet.
BLOCKS: tuple[tuple[str, int], ...] = (
    ("stem", 2), ("enc2.0", 2), ("enc2.1", 1), ("enc3.0", 2), ("enc3.1", 1), ("enc4.0", 2), ("enc4.1", 1),
    ("enc5.0", 2), ("enc5.1", 1), ("fuse", 1), ("head", 1))
LATERALS = ("lat5", "lat4", "lat3", "lat2")
#: Every output layer a model may have.
ALL_HEADS = ("heatmap", "size", "offset", "ltrb", "iou")


def heads_of(weights: dict) -> tuple[str, ...]:
    """The output layers a model's weights hold, in :data:`ALL_HEADS` order."""
    return tuple(h for h in ALL_HEADS if f"{h}.w" in weights)


def export_weights(state_dict: dict) -> dict[str, np.ndarray]:
    """float32 arrays ``<block>.w`` (cout, cin, 3, 3) / ``<block>.b`` (cout,) with batch norm
    folded in, and ``<conv>.w`` (cout, cin, 1, 1) / ``<conv>.b`` for the 1 x 1 layers, from a
    CenterNet ``state_dict`` (tensors or arrays)."""
    sd = {k: np.asarray(v.detach().cpu().numpy() if hasattr(v, "detach") else v, dtype=np.float64)
          for k, v in state_dict.items()}
    out = {}
    for name, _ in BLOCKS:
        pre = f"{name}." if name in ("stem", "fuse", "head") else f"{name}."
        w = sd[f"{pre}0.weight"]
        g, beta = sd[f"{pre}1.weight"], sd[f"{pre}1.bias"]
        mean, var = sd[f"{pre}1.running_mean"], sd[f"{pre}1.running_var"]
        scale = g / np.sqrt(var + 1e-5)
        out[f"{name}.w"] = (w * scale[:, None, None, None]).astype(np.float32)
        out[f"{name}.b"] = (beta - mean * scale).astype(np.float32)
    for name in LATERALS + tuple(h for h in ALL_HEADS if f"{h}.weight" in sd):
        out[f"{name}.w"] = sd[f"{name}.weight"].astype(np.float32)
        out[f"{name}.b"] = sd[f"{name}.bias"].astype(np.float32)
    return out


def _conv3(x: np.ndarray, w: np.ndarray, b: np.ndarray, stride: int) -> np.ndarray:
    """3 x 3 convolution, padding 1: x (C, H, W) -> (cout, ceil(H / s), ceil(W / s))."""
    c, h, wd = x.shape
    p = np.pad(x, ((0, 0), (1, 1), (1, 1)))
    ho, wo = (h - 1) // stride + 1, (wd - 1) // stride + 1
    cols = np.empty((c, 3, 3, ho, wo), dtype=np.float32)
    for i in range(3):
        for j in range(3):
            cols[:, i, j] = p[:, i:i + stride * (ho - 1) + 1:stride, j:j + stride * (wo - 1) + 1:stride]
    out = w.reshape(w.shape[0], -1) @ cols.reshape(c * 9, ho * wo)
    out += b[:, None]
    return out.reshape(w.shape[0], ho, wo)


def _conv1(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    c, h, wd = x.shape
    return (w.reshape(w.shape[0], c) @ x.reshape(c, h * wd) + b[:, None]).reshape(w.shape[0], h, wd)


def _up2(x: np.ndarray) -> np.ndarray:
    return x.repeat(2, axis=1).repeat(2, axis=2)


def forward(weights: dict[str, np.ndarray], image: np.ndarray) -> dict[str, np.ndarray]:
    """Head outputs for one normalised image (H, W) or its planes (C, H, W) float32 (H, W multiples
    of 32; :func:`pipelines.detector.layout.input_planes`): ``heatmap`` logits (K, H/4, W/4) and
    the box head's layers (``size`` and ``offset`` (2, H/4, W/4), or ``ltrb`` (4, H/4, W/4) and with
    the IoU branch ``iou`` (1, H/4, W/4))."""
    x = np.asarray(image, dtype=np.float32)
    x = x[None] if x.ndim == 2 else x

    def block(name: str, t: np.ndarray, stride: int) -> np.ndarray:
        return np.maximum(_conv3(t, weights[f"{name}.w"], weights[f"{name}.b"], stride), 0.0)

    strides = dict(BLOCKS)
    s2 = block("stem", x, 2)
    s4 = block("enc2.1", block("enc2.0", s2, 2), 1)
    s8 = block("enc3.1", block("enc3.0", s4, 2), 1)
    s16 = block("enc4.1", block("enc4.0", s8, 2), 1)
    s32 = block("enc5.1", block("enc5.0", s16, 2), 1)
    del strides
    p = _conv1(s32, weights["lat5.w"], weights["lat5.b"])
    p = _up2(p) + _conv1(s16, weights["lat4.w"], weights["lat4.b"])
    p = _up2(p) + _conv1(s8, weights["lat3.w"], weights["lat3.b"])
    p = _up2(p) + _conv1(s4, weights["lat2.w"], weights["lat2.b"])
    h = block("head", block("fuse", p, 1), 1)
    return {name: _conv1(h, weights[f"{name}.w"], weights[f"{name}.b"]) for name in heads_of(weights)}
