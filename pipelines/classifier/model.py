"""The paper's Table II CNN for 64 x 64 grayscale RoI crops.

Conv2D(32, k3, s2, same) -> LeakyReLU -> MaxPool(2) -> Dropout(0.3) -> Conv2D(64, k3, s2,
same) -> LeakyReLU -> MaxPool(2) -> Flatten (4 x 4 x 64 = 1024, the paper's output shape) ->
Dense(256) -> LeakyReLU -> Dense(n_classes). The Dense(256) layer follows docs/design.md section 6; the LeakyReLU
after it is ours (two stacked linear layers would collapse into one). The network returns
logits; softmax gives the class probabilities.
"""

from __future__ import annotations

import torch
from torch import nn


class MaterialCNN(nn.Module):
    """Input (batch, in_channels, 64, 64) float in [0, 1]; output logits (batch, n_classes).

    in_channels: input planes (1 = the paper's grayscale crop; the planes a crop can hold are
    :data:`pipelines.classifier.crops.CROP_PLANES`, chosen by ``classifier.channels``). A 5-D input
    (batch, 1, in_channels, 64, 64), what ``crop[None, None]`` of a (in_channels, 64, 64) crop
    gives, is accepted and read as (batch, in_channels, 64, 64), so callers written for
    one-plane (64, 64) crops keep working with multi-plane ones.
    """

    def __init__(self, n_classes: int = 3, dropout: float = 0.3, hidden: int = 256, in_channels: int = 1):
        super().__init__()
        self.n_classes = int(n_classes)
        self.in_channels = int(in_channels)
        self.features = nn.Sequential(
            nn.Conv2d(self.in_channels, 32, kernel_size=3, stride=2, padding=1),  # "same" for stride 2: 64 -> 32
            nn.LeakyReLU(0.01),
            nn.MaxPool2d(2),  # 16
            nn.Dropout(dropout),
            nn.Conv2d(32, 64, kernel_size=3, stride=2, padding=1),  # 8
            nn.LeakyReLU(0.01),
            nn.MaxPool2d(2),  # 4
            nn.Flatten(),  # 1024
        )
        self.head = nn.Sequential(nn.Linear(4 * 4 * 64, hidden), nn.LeakyReLU(0.01), nn.Linear(hidden, n_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 5 and x.shape[1] == 1:
            x = x[:, 0]
        elif x.dim() == 3:
            x = x[:, None]
        return self.head(self.features(x))

    @torch.no_grad()
    def probabilities(self, x: torch.Tensor) -> torch.Tensor:
        """Class probabilities (batch, n_classes) in eval mode."""
        was = self.training
        self.eval()
        p = torch.softmax(self(x), dim=1)
        self.train(was)
        return p
