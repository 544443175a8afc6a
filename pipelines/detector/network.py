"""The learned B-scan detector: a compact CenterNet (objects as points) in PyTorch.

Input (B, C, H, W) float: an 8-bit B-scan image's planes (:func:`.layout.input_planes`: C = 1,
or 2 with the background-removed plane); H and W multiples of :data:`.layout.STRIDE_MAX` (pad
with :func:`.train.pad_to_stride`). Output at stride :data:`STRIDE` = 4: ``heatmap`` logits
(B, n_classes, H/4, W/4) of box centres, and the box by one of two heads (``box_head``):

- ``"centre"`` (CenterNet): ``size`` (B, 2, H/4, W/4) = log of the box width and height in output
  cells and ``offset`` (B, 2, ...) the sub-cell position of the centre, both learnt at the
  centre cell only;
- ``"dense"`` (TTFNet / FCOS style): ``ltrb`` (B, 4, H/4, W/4) = log of the distances in output
  cells from the cell's centre to the box's left, top, right and bottom sides, learnt over a
  Gaussian area round the centre with a GIoU loss (:mod:`.dense`);
- ``"dense_iou"``: the dense head and ``iou`` (B, 1, H/4, W/4), the logit of the IoU of the cell's
  own box with the box it learns (an IoU-aware score: decoding ranks a box by its centre
  probability and how well it is expected to fit, :func:`.targets.decode`).

Decoding and the training targets are numpy (:mod:`.targets`, :mod:`.dense`).

Architecture (every block conv 3x3 + batch norm + ReLU, no downloaded weights): a strided
encoder 16-32-64-96-128 channels at strides 2-32, a top-down path that upsamples (nearest)
and adds 1x1 lateral projections of strides 16, 8 and 4 into ``width`` channels, one 3x3
block, and three 1x1 heads behind a shared 3x3 block. About 0.6 M parameters; the receptive
field (> 200 px) spans a rebar hyperbola's legs.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from .layout import BOX_HEADS, HEAD_CHANNELS, STRIDE, STRIDE_MAX, normalise_image

ENCODER = (16, 32, 64, 96, 128)

__all__ = ["CenterNet", "BOX_HEADS", "STRIDE", "STRIDE_MAX", "normalise_image"]


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class CenterNet(nn.Module):
    """See the module docstring. ``n_classes``: 2 (steel, pipe); ``width``: decoder channels;
    ``box_head``: "centre", "dense" or "dense_iou"; ``in_channels``: input planes; ``capacity``: multiplier of
    the encoder's channels (1 = 16-32-64-96-128)."""

    def __init__(self, n_classes: int = 2, width: int = 48, box_head: str = "centre", in_channels: int = 1,
                 capacity: float = 1.0):
        super().__init__()
        if box_head not in BOX_HEADS:
            raise ValueError(f"box_head must be one of {', '.join(BOX_HEADS)} (got {box_head!r})")
        c = tuple(int(round(k * capacity)) for k in ENCODER)
        self.n_classes, self.width, self.box_head = n_classes, width, box_head
        self.stem = _block(in_channels, c[0], 2)
        self.enc2 = nn.Sequential(_block(c[0], c[1], 2), _block(c[1], c[1]))
        self.enc3 = nn.Sequential(_block(c[1], c[2], 2), _block(c[2], c[2]))
        self.enc4 = nn.Sequential(_block(c[2], c[3], 2), _block(c[3], c[3]))
        self.enc5 = nn.Sequential(_block(c[3], c[4], 2), _block(c[4], c[4]))
        self.lat5 = nn.Conv2d(c[4], width, 1)
        self.lat4 = nn.Conv2d(c[3], width, 1)
        self.lat3 = nn.Conv2d(c[2], width, 1)
        self.lat2 = nn.Conv2d(c[1], width, 1)
        self.fuse = _block(width, width)
        self.head = _block(width, width)
        self.heatmap = nn.Conv2d(width, n_classes, 1)
        for name in BOX_HEADS[box_head]:
            setattr(self, name, nn.Conv2d(width, HEAD_CHANNELS[name], 1))
        nn.init.constant_(self.heatmap.bias, -2.19)  # prior 0.1, CenterNet's focal-loss start

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        s2 = self.stem(x)
        s4 = self.enc2(s2)
        s8 = self.enc3(s4)
        s16 = self.enc4(s8)
        s32 = self.enc5(s16)
        p = self.lat5(s32)
        p = F.interpolate(p, scale_factor=2, mode="nearest") + self.lat4(s16)
        p = F.interpolate(p, scale_factor=2, mode="nearest") + self.lat3(s8)
        p = F.interpolate(p, scale_factor=2, mode="nearest") + self.lat2(s4)
        h = self.head(self.fuse(p))
        heads = BOX_HEADS[self.box_head]
        return {"heatmap": self.heatmap(h), **{name: getattr(self, name)(h) for name in heads}}
