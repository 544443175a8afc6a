"""A trained detector model file as the starting point of a fine-tuning (issue #31 item 1: a user
fine-tunes the shipped model on labels of their own radar; docs/design.md section 11).

A model file (:mod:`.model_file`) holds each 3 x 3 block with its batch norm folded into the
convolution (``w`` (cout, cin, 3, 3), ``b`` (cout,)), so the batch statistics it was trained with
are gone. :func:`model_from_file` rebuilds the torch :class:`~.network.CenterNet` the file came
from with every batch norm replaced by a :class:`FrozenNorm`: the folded bias as a learnt shift,
no rescaling, no batch statistics. The rebuilt network computes what the file's numpy inference
computes, and it keeps doing so in training mode; fine-tuning then moves the convolutions and the
shifts only (frozen normalisation, as detectors fine-tuned on small batches usually keep it).
Exporting it (:func:`~.numpy_net.export_weights`) gives back the file's weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pipelines.artefacts import ArtefactError

from .model_file import DetectorModel
from .network import ENCODER, CenterNet

__all__ = ["FrozenNorm", "Architecture", "architecture_of", "model_from_file"]

#: the batch norm's epsilon in :mod:`.numpy_net`'s folding; a frozen norm's variance is 1 - EPS so
#: that the folding's scale g / sqrt(var + EPS) is exactly 1
EPS = 1e-5


class FrozenNorm(nn.Module):
    """A per-channel shift in place of a batch norm: y = x + bias. Its buffers carry the names a
    batch norm's state has (``weight`` = 1, ``running_mean`` = 0, ``running_var`` = 1 - EPS) so
    that :func:`~.numpy_net.export_weights` folds it as it folds a batch norm."""

    def __init__(self, bias: np.ndarray):
        super().__init__()
        n = len(bias)
        self.bias = nn.Parameter(torch.as_tensor(np.asarray(bias, dtype=np.float32)))
        self.register_buffer("weight", torch.ones(n))
        self.register_buffer("running_mean", torch.zeros(n))
        self.register_buffer("running_var", torch.full((n,), 1.0 - EPS))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.bias.view(1, -1, 1, 1)


@dataclass(frozen=True)
class Architecture:
    """What shapes a :class:`~.network.CenterNet`, as read from a model file: ``box_head``,
    ``background_plane`` (two input planes), ``capacity`` (encoder channels / 16-32-64-96-128),
    ``width`` (decoder channels), ``n_classes``."""

    box_head: str
    background_plane: bool
    capacity: float
    width: int
    n_classes: int


def architecture_of(model: DetectorModel) -> Architecture:
    """The network shape of a loaded model file (its meta and its weights' shapes)."""
    stem = model.weights["stem.w"]
    return Architecture(box_head=str(model.meta.get("box_head", "centre")), background_plane=stem.shape[1] == 2,
                        capacity=round(stem.shape[0] / ENCODER[0], 4), width=int(model.weights["fuse.w"].shape[0]),
                        n_classes=int(model.weights["heatmap.w"].shape[0]))


def model_from_file(model: DetectorModel) -> CenterNet:
    """The torch CenterNet of a loaded model file, batch norms frozen (module doc)."""
    arch = architecture_of(model)
    net = CenterNet(arch.n_classes, width=arch.width, box_head=arch.box_head,
                    in_channels=2 if arch.background_plane else 1, capacity=arch.capacity)
    w = model.weights
    with torch.no_grad():
        for name, module in list(net.named_modules()):
            if isinstance(module, nn.Sequential) and len(module) == 3 and isinstance(module[1], nn.BatchNorm2d):
                if module[0].weight.shape != w[f"{name}.w"].shape:
                    raise ArtefactError(f"{model.path}: block {name} has weights {w[f'{name}.w'].shape}, the network "
                                     f"{tuple(module[0].weight.shape)}")
                module[0].weight.copy_(torch.from_numpy(w[f"{name}.w"]))
                module[1] = FrozenNorm(w[f"{name}.b"])
            elif isinstance(module, nn.Conv2d) and module.kernel_size == (1, 1):
                module.weight.copy_(torch.from_numpy(w[f"{name}.w"]))
                module.bias.copy_(torch.from_numpy(w[f"{name}.b"]))
    return net
